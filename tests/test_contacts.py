"""Grasp geometry: contact frames, the grasp matrix G (eqs. 2.3-2.10, 2.17-2.19), G† and the
hand-object Jacobian H (eqs. 2.39-2.40), against formulas written out here with NumPy."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import graspjax
from helpers import central_fd, random_postures

frames_fn = jax.jit(graspjax.contact_frames)
gm = jax.jit(graspjax.grasp_matrix, static_argnames="contact")
pinv = jax.jit(graspjax.grasp.contacts.grasp_pinv)
hoj = jax.jit(graspjax.grasp.contacts.hand_object_jacobian)
jac = jax.jit(graspjax.hand_jacobian, static_argnames="contact")

RADIUS = 0.02  # cylinder of radius 2 cm, axis along world y (the thesis' object)

# tolerances, float64
_TOL_SAME = 1e-15  # exact values and the same arithmetic (skew products, stored blocks, batching)
_TOL_ORTHONORMAL = 1e-14  # frames: RᵀR = I, det R = 1; single wrenches
_TOL_ROUNDING = 1e-13  # products of a few matrices (G f against the summed wrench, batched H)
_TOL_FORMULA = 1e-12  # block formulas, G G† = I, the projection identity, normalized tangents
_TOL_FALLBACK = 1e-11  # the frame's fallback tangent 1e-12 off the reference axis
_FD_RTOL, _FD_ATOL = 1e-6, 1e-6  # G† derivatives against central differences
_FD_TOL = 1e-9  # d G / d com (linear) against central differences
_FD_FRAMES_RTOL, _FD_FRAMES_ATOL = 1e-6, 1e-8  # contact-frame derivatives against central differences
_RTOL_PINV = 1e-9  # G† against NumPy's SVD pseudo-inverse, relative to its largest entry
_RTOL_H = 1e-10  # H = (G†)ᵀ J against NumPy, relative to its largest entry
_RTOL_HHT, _ATOL_HHT = 1e-9, 1e-12  # H Hᵀ against NumPy (atol relative to its largest entry)
_CONDITION = 1e-3  # five cylinder contacts: smallest singular value of G at least this of the largest


def cylinder_contacts(rng, n=5, batch=()):
    """Random points on the side of the cylinder with inward normals, and a centre of mass."""
    th = rng.uniform(0, 2 * np.pi, batch + (n,))
    y = rng.uniform(-0.06, 0.06, batch + (n,))
    points = np.stack([RADIUS * np.cos(th), y, RADIUS * np.sin(th)], -1)
    normals = -np.stack([np.cos(th), np.zeros_like(th), np.sin(th)], -1)
    return points, normals


def np_skew(r):
    return np.array([[0, -r[2], r[1]], [r[2], 0, -r[0]], [-r[1], r[0], 0]])


def random_rotations(rng, n):
    Q, _ = np.linalg.qr(rng.normal(size=(n, 3, 3)))
    return Q * np.sign(np.linalg.det(Q))[:, None, None]


# --- frames ---------------------------------------------------------------------------------------


def test_skew_is_the_cross_product(rng):
    r, x = rng.normal(size=(2, 4, 3))
    np.testing.assert_allclose(graspjax.grasp.contacts.skew(r) @ x[..., None], np.cross(r, x)[..., None], atol=_TOL_SAME)
    np.testing.assert_array_equal(graspjax.grasp.contacts.skew(r[0]), np_skew(r[0]))


def test_contact_frames_are_right_handed_with_the_given_normal(rng):
    n = rng.normal(size=(3, 5, 3)) * rng.uniform(0.1, 10, (3, 5, 1))  # any length
    n_hat = n / np.linalg.norm(n, axis=-1, keepdims=True)
    for reference in (None, rng.normal(size=3), rng.normal(size=(3, 5, 3))):
        R = np.asarray(frames_fn(n, reference))
        np.testing.assert_allclose(np.swapaxes(R, -1, -2) @ R, np.broadcast_to(np.eye(3), R.shape), atol=_TOL_ORTHONORMAL)
        np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=_TOL_ORTHONORMAL)
        np.testing.assert_allclose(R[..., 0], n_hat, atol=_TOL_SAME)
        np.testing.assert_allclose(np.cross(R[..., 0], R[..., 1]), R[..., 2], atol=_TOL_SAME)
        ref = np.array([0.0, 1.0, 0.0]) if reference is None else reference
        ref = np.broadcast_to(ref, n.shape)
        proj = ref - np.sum(ref * n_hat, -1, keepdims=True) * n_hat  # projection on the tangent plane
        np.testing.assert_allclose(R[..., 1], proj / np.linalg.norm(proj, axis=-1, keepdims=True), atol=_TOL_FORMULA)


def test_cylinder_frames_have_the_axis_as_tangent(rng):
    _, normals = cylinder_contacts(rng, 7)
    R = np.asarray(frames_fn(normals))
    np.testing.assert_allclose(R[:, :, 1], np.tile([0.0, 1.0, 0.0], (7, 1)), atol=_TOL_SAME)


def test_frame_fallback_where_the_normal_is_along_the_reference():
    for sign in (1.0, -1.0):
        n = np.array([[0.0, sign, 0.0], [1e-12, sign, 0.0]])  # end caps of the y-cylinder
        R = np.asarray(frames_fn(n))
        assert np.all(np.isfinite(R))
        np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=_TOL_FORMULA)
        np.testing.assert_allclose(R[:, :, 1], [[1.0, 0.0, 0.0]] * 2, atol=_TOL_FALLBACK)  # world x projected
    g = jax.jacfwd(lambda n_: graspjax.contact_frames(n_))(jnp.array([[0.0, 1.0, 0.0]]))
    assert bool(jnp.all(jnp.isfinite(g)))


def test_contact_frames_are_smooth(rng):
    n = rng.normal(size=(2, 3))
    J = np.asarray(jax.jacfwd(lambda x: graspjax.contact_frames(x.reshape(2, 3)))(jnp.asarray(n.ravel())))
    fd = central_fd(lambda x: frames_fn(x.reshape(2, 3)), n.ravel())
    np.testing.assert_allclose(J, fd, atol=_FD_FRAMES_ATOL, rtol=_FD_FRAMES_RTOL)


# --- grasp matrix ---------------------------------------------------------------------------------


def test_grasp_matrix_of_five_cylinder_contacts_has_rank_6(rng):
    points, normals = cylinder_contacts(rng)
    G = np.asarray(gm(points, normals, np.zeros(3)))
    assert G.shape == (6, 15)
    s = np.linalg.svd(G, compute_uv=False)
    assert s[-1] > _CONDITION * s[0]


def test_GtG_matches_its_block_formula(rng):
    """(GᵀG)_ij = R_iᵀR_j + R_iᵀ S_iᵀ S_j R_j with S_i = S(c_i - cm)."""
    points, normals, com = rng.normal(size=(5, 3)), rng.normal(size=(5, 3)), rng.normal(size=3)
    G = np.asarray(gm(points, normals, com))
    R = np.asarray(frames_fn(normals))
    S = [np_skew(c - com) for c in points]
    blocks = [[R[i].T @ R[j] + R[i].T @ S[i].T @ S[j] @ R[j] for j in range(5)] for i in range(5)]
    np.testing.assert_allclose(G.T @ G, np.block(blocks), atol=_TOL_FORMULA)


def test_wrenches_of_known_forces(rng):
    com = np.array([0.01, -0.02, 0.03])
    # Two opposite normal forces at antipodal points: zero net wrench (squeezing).
    points = np.array([[0.03, 0.0, 0.0], [-0.03, 0.0, 0.0]]) + com
    normals = np.array([[-1.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    f = np.array([2.0, 0.0, 0.0, 2.0, 0.0, 0.0])
    np.testing.assert_allclose(gm(points, normals, com) @ f, np.zeros(6), atol=_TOL_SAME)
    # A single force: (R f, (c - cm) × R f).
    c, n, f1 = rng.normal(size=(3, 3))
    R = np.asarray(frames_fn(n[None]))[0]
    g = np.asarray(gm(c[None], n[None], com) @ f1)
    np.testing.assert_allclose(g, np.concatenate([R @ f1, np.cross(c - com, R @ f1)]), atol=_TOL_ORTHONORMAL)


def test_G_times_f_by_hand_for_all_contact_models(rng):
    points, normals, com = rng.normal(size=(4, 3)), rng.normal(size=(4, 3)), rng.normal(size=3)
    R = np.asarray(frames_fn(normals))
    for contact, m in (("hard", 3), ("soft", 4), ("frictionless", 1)):
        f = rng.normal(size=4 * m)
        G = np.asarray(gm(points, normals, com, contact))
        assert G.shape == (6, 4 * m)
        force, moment = np.zeros(3), np.zeros(3)
        for i in range(4):
            fi = f[m * i : m * (i + 1)]
            f_world = R[i][:, :3] @ np.pad(fi[:3], (0, 3 - min(m, 3)))
            force += f_world
            moment += np.cross(points[i] - com, f_world)
            if m == 4:
                moment += fi[3] * R[i][:, 0]  # the soft finger's moment about n̂
        np.testing.assert_allclose(G @ f, np.concatenate([force, moment]), atol=_TOL_ROUNDING)


def test_explicit_frames_replace_the_normals(rng):
    points, com = rng.normal(size=(3, 3)), rng.normal(size=3)
    R = random_rotations(rng, 3)
    G = np.asarray(gm(points, None, com, frames=R))
    np.testing.assert_allclose(G, gm(points, R[:, :, 0], com, frames=R), atol=0)
    np.testing.assert_allclose(G[:3, :3], R[0], atol=_TOL_SAME)
    np.testing.assert_allclose(G[3:, 3:6], np_skew(points[1] - com) @ R[1], atol=_TOL_SAME)


def test_grasp_matrix_batches_like_a_loop(rng):
    points, normals = cylinder_contacts(rng, 5, batch=(3,))
    com = rng.normal(size=(3, 3)) * 0.01
    G_batch = np.asarray(gm(points, normals, com))
    G_vmap = np.asarray(jax.vmap(graspjax.grasp_matrix)(points, normals, com))
    G_loop = np.stack([graspjax.grasp_matrix(p, n, c) for p, n, c in zip(points, normals, com)])
    np.testing.assert_allclose(G_batch, G_loop, atol=_TOL_SAME)
    np.testing.assert_allclose(G_vmap, G_loop, atol=_TOL_SAME)
    # One centre of mass shared by a batch of grasps.
    np.testing.assert_allclose(gm(points, normals, com[0]), np.stack([gm(p, n, com[0]) for p, n in zip(points, normals)]))


# --- G† and H ---------------------------------------------------------------------------------------


def hand_grasp(hand, rng):
    q, wrist = random_postures(hand, rng, 1, margin=0.1)
    q, wrist = q[0], wrist[0]
    points = np.asarray(graspjax.fingertip_positions(hand, q, wrist))
    normals = rng.normal(size=(5, 3))
    return q, wrist, points, normals, points.mean(axis=0)


def test_pinv_and_hand_object_jacobian_match_numpy(hand, rng):
    q, wrist, points, normals, com = hand_grasp(hand, rng)
    R = frames_fn(normals)
    G = np.asarray(gm(points, normals, com))
    J = np.asarray(jac(hand, q, wrist, R, points))
    G_pinv = np.asarray(pinv(G))
    np.testing.assert_allclose(G @ G_pinv, np.eye(6), atol=_TOL_FORMULA)
    np.testing.assert_allclose(G_pinv, np.linalg.pinv(G), atol=_RTOL_PINV * np.abs(G_pinv).max())
    H = np.asarray(hoj(G, J))
    H_ref = np.linalg.pinv(G).T @ J
    np.testing.assert_allclose(H, H_ref, atol=_RTOL_H * np.abs(H_ref).max())
    np.testing.assert_allclose(H @ H.T, H_ref @ H_ref.T, rtol=_RTOL_HHT, atol=_ATOL_HHT * np.abs(H_ref @ H_ref.T).max())
    # The object twist ν = H q̇ produces the contact velocities of the rigid grasp: Gᵀν is the
    # projection of J q̇ on range(Gᵀ) (eqs. 2.37-2.41).
    qdot = rng.normal(size=15)
    x = J @ qdot
    np.testing.assert_allclose(G.T @ (H @ qdot), G.T @ np.linalg.solve(G @ G.T, G @ x), atol=_TOL_FORMULA)


def test_hand_object_jacobian_batches_like_a_loop(hand, rng):
    grasps = [hand_grasp(hand, rng) for _ in range(3)]
    G = np.stack([gm(p, n, c) for _, _, p, n, c in grasps])
    J = np.stack([jac(hand, q, w, frames_fn(n), p) for q, w, p, n, _ in grasps])
    loop = np.stack([graspjax.grasp.contacts.hand_object_jacobian(g, j) for g, j in zip(G, J)])
    np.testing.assert_allclose(hoj(G, J), loop, atol=_TOL_ROUNDING)
    np.testing.assert_allclose(jax.vmap(graspjax.grasp.contacts.hand_object_jacobian)(G, J), loop, atol=_TOL_ROUNDING)
    np.testing.assert_allclose(pinv(G), np.stack([graspjax.grasp.contacts.grasp_pinv(g) for g in G]), atol=_TOL_ROUNDING)


# --- bad input ------------------------------------------------------------------------------------


def test_bad_input_raises_naming_the_field(rng):
    points, normals = cylinder_contacts(rng)
    com = np.zeros(3)
    with pytest.raises(ValueError, match="contact"):
        graspjax.grasp_matrix(points, normals, com, "sticky")
    with pytest.raises(ValueError, match="points"):
        graspjax.grasp_matrix(points[:, :2], normals, com)
    with pytest.raises(ValueError, match="normals"):
        graspjax.grasp_matrix(points, normals[:4], com)
    with pytest.raises(ValueError, match="com"):
        graspjax.grasp_matrix(points, normals, np.zeros(2))
    bad = points.copy()
    bad[2, 1] = np.nan
    with pytest.raises(ValueError, match="points"):
        graspjax.grasp_matrix(bad, normals, com)
    with pytest.raises(ValueError, match="normals"):
        graspjax.contact_frames(np.zeros((2, 3)))
    with pytest.raises(ValueError, match="reference"):
        graspjax.contact_frames(normals, np.zeros(3))
    with pytest.raises(ValueError, match="normals"):
        graspjax.grasp_matrix(points, None, com)
    with pytest.raises(ValueError, match="frames"):
        graspjax.grasp_matrix(points, None, com, frames=2 * random_rotations(rng, 5))
    with pytest.raises(ValueError, match="frames"):
        graspjax.grasp_matrix(points, None, com, frames=random_rotations(rng, 4))
    G = graspjax.grasp_matrix(points, normals, com)
    with pytest.raises(ValueError, match=r"^G:"):
        graspjax.grasp.contacts.grasp_pinv(G[:, :5])
    with pytest.raises(ValueError, match=r"^J:"):
        graspjax.grasp.contacts.hand_object_jacobian(G, np.ones((12, 15)))


def test_pinv_and_grasp_matrix_derivatives_match_finite_differences(rng):
    """d G†/d points and d G/d com against central differences (float64), forward and reverse."""
    phi = rng.uniform(-np.pi, np.pi, 5)
    h = rng.uniform(-0.05, 0.05, 5)
    points = np.stack([0.02 * np.cos(phi), h, -0.02 * np.sin(phi)], -1)
    normals = -np.stack([np.cos(phi), np.zeros(5), -np.sin(phi)], -1)
    com = np.array([0.001, -0.002, 0.003])
    pinv = lambda x: graspjax.grasp.contacts.grasp_pinv(graspjax.grasp_matrix(x.reshape(5, 3), normals, com)).reshape(-1)  # noqa: E731
    np.testing.assert_allclose(jax.jacfwd(pinv)(points.reshape(-1)), central_fd(pinv, points.reshape(-1)), rtol=_FD_RTOL, atol=_FD_ATOL)
    np.testing.assert_allclose(jax.jacrev(pinv)(points.reshape(-1)), central_fd(pinv, points.reshape(-1)), rtol=_FD_RTOL, atol=_FD_ATOL)
    of_com = lambda c: graspjax.grasp_matrix(points, normals, c).reshape(-1)  # noqa: E731
    np.testing.assert_allclose(jax.jacfwd(of_com)(com), central_fd(of_com, com), atol=_FD_TOL)


def test_rank_deficient_grasp_gives_nan_not_garbage():
    points = np.tile([[0.02, 0.0, 0.0]], (5, 1))  # five contacts at one point: rank G = 3
    normals = np.tile([[-1.0, 0.0, 0.0]], (5, 1))
    G = graspjax.grasp_matrix(points, normals, np.zeros(3))
    assert np.linalg.matrix_rank(np.asarray(G)) == 3
    assert bool(jnp.all(jnp.isnan(graspjax.grasp.contacts.grasp_pinv(G))))
    assert bool(jnp.all(jnp.isnan(graspjax.grasp.contacts.hand_object_jacobian(G, np.eye(15)))))
