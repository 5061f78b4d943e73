"""Kinematics: IK∘FK, reachability flags, the hand Jacobian (eq. 2.12) vs autodiff and FD,
jit == vmap == loop, bad input. FK against MuJoCo's own kinematics is in test_mjcf.py."""
import itertools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import graspjax
from helpers import central_fd, random_postures

fk = jax.jit(graspjax.fingertip_positions)
ik = jax.jit(graspjax.inverse_kinematics)
frames_fn = jax.jit(graspjax.model.kinematics.link_frames)
jac = jax.jit(graspjax.hand_jacobian, static_argnames="contact")

# tolerances, float64 unless named
_IK_TOL_RAD = 1e-9  # IK(FK(q)) = q
_IK_POSITION_TOL_M = 1e-12  # IK's own position error where the target is reachable
_UNREACHABLE_M = 1e-3  # an unreachable target is missed by at least this
_FD_RTOL, _FD_ATOL = 1e-5, 1e-5  # IK Jacobian against central differences (step 1e-7)
_FD_STEP_IK = 1e-7
_FD_TOL = 1e-8  # FK Jacobians (link frames) against central differences, and J_IK J_FK = I
_FD_TOL_CONTACT = 1e-9  # contact-frame Jacobian rows against central differences
_TOL_AUTODIFF = 1e-13  # hand_jacobian against autodiff of FK, rotated into contact frames
_TOL_FORMULA = 1e-12  # closed-form rows (the soft contact's spin row)
_TOL_SAME = 1e-15  # the same arithmetic: jit, vmap, batching, defaults, stored constants
_TOL_ORTHONORMAL = 1e-14  # rotations: RᵀR = I, det R = 1, the DH link lengths
_IK_TOL_F32_RAD = 1e-4  # float32 IK at the joint limits


def test_ik_of_fk_is_identity_over_the_joint_box(hand, rng):
    q, wrist = random_postures(hand, rng, 4096)
    sol = ik(hand, fk(hand, q, wrist), wrist)
    np.testing.assert_allclose(sol.q, q, atol=_IK_TOL_RAD, rtol=0)
    assert bool(jnp.all(sol.reachable)) and bool(jnp.all(sol.within_limits))
    assert float(jnp.max(sol.position_error)) < _IK_POSITION_TOL_M


def test_ik_of_fk_at_the_corners_of_the_joint_box(hand):
    lo, hi = np.asarray(hand.q_min[:3]), np.asarray(hand.q_max[:3])
    corners = np.array(list(itertools.product(*zip(lo, hi))))  # 8 corners of one finger's box
    q = np.tile(corners, 5)
    wrist = np.array([0.1, -0.05, 0.3, 0.2, -0.4, 1.0])
    sol = ik(hand, fk(hand, q, wrist), wrist)
    np.testing.assert_allclose(sol.q, q, atol=_IK_TOL_RAD, rtol=0)
    assert bool(jnp.all(sol.within_limits))


def test_unreachable_targets_are_flagged_not_nan(hand):
    wrist = np.zeros(6)
    base = np.asarray(hand.T_wrist_base)[:, :3, 3]
    far = base + np.array([0.0, 0.0, 1.0])  # 1 m away: beyond the 0.105 m reach
    at_base = base.copy()  # the base origin itself: closer than the folded finger can reach
    for targets in (far, at_base):
        sol = ik(hand, targets, wrist)
        assert bool(jnp.all(jnp.isfinite(sol.q)))
        assert not bool(jnp.any(sol.reachable)) and not bool(jnp.any(sol.within_limits))
        assert float(jnp.min(sol.position_error)) > _UNREACHABLE_M


def test_reachable_but_outside_the_joint_limits(hand):
    q = np.tile([0.4, 0.3, 0.3], 5)  # q0 = 23° > 15°
    q[4:6] = [-0.2, 0.3]  # index q1 = -11.5° < 5° (index is fingers 1: entries 3..5)
    sol = ik(hand, fk(hand, q, np.zeros(6)), np.zeros(6))
    assert bool(jnp.all(sol.reachable))
    assert not bool(jnp.any(sol.within_limits))
    np.testing.assert_allclose(sol.q, q, atol=_IK_TOL_RAD)


def test_ik_gradient_matches_finite_differences(hand, rng):
    q, wrist = random_postures(hand, rng, 1, margin=0.1)
    p = np.asarray(fk(hand, q[0], wrist[0]))

    def f(x):
        return ik(hand, x.reshape(5, 3), wrist[0]).q

    J_ad = jax.jacfwd(f)(jnp.asarray(p.reshape(-1)))
    J_fd = central_fd(f, p.reshape(-1), eps=_FD_STEP_IK)
    np.testing.assert_allclose(J_ad, J_fd, rtol=_FD_RTOL, atol=_FD_ATOL)
    # and it inverts the FK Jacobian of each finger
    J_fk = jax.jacfwd(lambda qq: fk(hand, qq, wrist[0]).reshape(-1))(q[0])
    np.testing.assert_allclose(J_ad @ J_fk, np.eye(15), atol=_FD_TOL)


def _world_to_contact_rows(R, J_world):
    """Rotate the world-frame rows (3 per contact) of a tip Jacobian into contact frames."""
    blocks = [R[i].T @ J_world[3 * i : 3 * i + 3] for i in range(5)]
    return np.concatenate(blocks, axis=0)


def test_hand_jacobian_equals_autodiff_and_finite_differences_of_fk(hand, rng):
    q, wrist = random_postures(hand, rng, 3)
    for k in range(3):
        R = np.asarray(graspjax.model.kinematics.rotation_xyz_fixed(rng.normal(size=(5, 3))))
        J = np.asarray(jac(hand, q[k], wrist[k], R))
        assert J.shape == (15, 15)
        J_ad = np.asarray(jax.jacfwd(lambda qq: fk(hand, qq, wrist[k]).reshape(-1))(q[k]))
        J_fd = central_fd(lambda qq: fk(hand, qq, wrist[k]).reshape(-1), q[k])
        np.testing.assert_allclose(J, _world_to_contact_rows(R, J_ad), atol=_TOL_AUTODIFF)
        np.testing.assert_allclose(J, _world_to_contact_rows(R, J_fd), atol=_FD_TOL_CONTACT)
        # block diagonal: contact i moves only with finger i's joints
        mask = np.kron(np.eye(5), np.ones((3, 3)))
        assert np.all(J[mask == 0] == 0)


def test_hand_jacobian_at_offset_contact_points_and_other_contact_models(hand, rng):
    """Contact points attached to the distal link (e.g. on a spherical fingertip) and the soft
    and frictionless rows, against autodiff of the rigidly attached point and frame."""
    q, wrist = random_postures(hand, rng, 1)
    q, wrist = q[0], wrist[0]
    R = np.asarray(graspjax.model.kinematics.rotation_xyz_fixed(rng.normal(size=(5, 3))))
    T_tip = np.asarray(graspjax.model.kinematics.fingertip_frames(hand, q, wrist))
    offset_local = rng.normal(size=(5, 3)) * 0.01  # points fixed in {E}
    c = np.einsum("fij,fj->fi", T_tip[:, :3, :3], offset_local) + T_tip[:, :3, 3]

    def attached_points(qq):
        T = graspjax.model.kinematics.fingertip_frames(hand, qq, wrist)
        return (jnp.einsum("fij,fj->fi", T[:, :3, :3], offset_local) + T[:, :3, 3]).reshape(-1)

    J_ad = np.asarray(jax.jacfwd(attached_points)(q))
    J_hard = np.asarray(jac(hand, q, wrist, R, c))
    np.testing.assert_allclose(J_hard, _world_to_contact_rows(R, J_ad), atol=_TOL_AUTODIFF)

    # angular velocity of the distal link: ω = Σ ẑ_j q̇_j, read off d(R_tip)/dq
    dR = np.asarray(jax.jacfwd(lambda qq: graspjax.model.kinematics.fingertip_frames(hand, qq, wrist)[:, :3, :3])(q))  # (5,3,3,15)
    omega = np.zeros((5, 3, 15))
    for f in range(5):
        for j in range(15):
            W = dR[f, :, :, j] @ T_tip[f, :3, :3].T  # skew(ω_j)
            omega[f, :, j] = [W[2, 1], W[0, 2], W[1, 0]]
    J_soft = np.asarray(jac(hand, q, wrist, R, c, contact="soft"))
    J_fric = np.asarray(jac(hand, q, wrist, R, c, contact="frictionless"))
    assert J_soft.shape == (20, 15) and J_fric.shape == (5, 15)
    for f in range(5):
        np.testing.assert_allclose(J_soft[4 * f : 4 * f + 3], J_hard[3 * f : 3 * f + 3], atol=_TOL_SAME)
        np.testing.assert_allclose(J_soft[4 * f + 3], R[f][:, 0] @ omega[f], atol=_TOL_FORMULA)
        np.testing.assert_allclose(J_fric[f], J_hard[3 * f], atol=_TOL_SAME)


def test_default_contact_point_uses_the_fingertip_radius(rng):
    h = graspjax.dlr_hit2(fingertip_radius=0.01)
    q, wrist = random_postures(h, rng, 1)
    R = np.asarray(graspjax.model.kinematics.rotation_xyz_fixed(rng.normal(size=(5, 3))))
    c = np.asarray(fk(h, q[0], wrist[0])) + 0.01 * R[:, :, 0]
    np.testing.assert_allclose(jac(h, q[0], wrist[0], R), jac(h, q[0], wrist[0], R, c), atol=_TOL_SAME)


def test_jit_vmap_and_loop_agree(hand, rng):
    q, wrist = random_postures(hand, rng, 6)
    R = np.asarray(graspjax.model.kinematics.rotation_xyz_fixed(rng.normal(size=(6, 5, 3))))
    eager_p = [graspjax.fingertip_positions(hand, q[i], wrist[i]) for i in range(6)]
    vmap_p = jax.vmap(graspjax.fingertip_positions, in_axes=(None, 0, 0))(hand, q, wrist)
    np.testing.assert_allclose(vmap_p, np.stack(eager_p), atol=_TOL_SAME)
    np.testing.assert_allclose(fk(hand, q, wrist), np.stack(eager_p), atol=_TOL_SAME)  # leading-axis batching
    # broadcasting of leading axes: (2, 3) postures against one wrist
    np.testing.assert_allclose(fk(hand, q.reshape(2, 3, 15), wrist[0]).shape, (2, 3, 5, 3))

    eager_J = np.stack([graspjax.hand_jacobian(hand, q[i], wrist[i], R[i]) for i in range(6)])
    np.testing.assert_allclose(jac(hand, q, wrist, R), eager_J, atol=_TOL_SAME)
    np.testing.assert_allclose(jax.vmap(jac, in_axes=(None, 0, 0, 0))(hand, q, wrist, R), eager_J, atol=_TOL_SAME)

    p = np.stack(eager_p)
    eager_q = np.stack([graspjax.inverse_kinematics(hand, p[i], wrist[i]).q for i in range(6)])
    np.testing.assert_allclose(ik(hand, p, wrist).q, eager_q, atol=_TOL_SAME)
    np.testing.assert_allclose(jax.vmap(ik, in_axes=(None, 0, 0))(hand, p, wrist).q, eager_q, atol=_TOL_SAME)


def test_link_frames_are_rigid_transforms_and_chain_by_dh(hand, rng):
    q, wrist = random_postures(hand, rng, 2)
    T = np.asarray(frames_fn(hand, q, wrist))
    assert T.shape == (2, 5, 6, 4, 4)
    R = T[..., :3, :3]
    np.testing.assert_allclose(np.einsum("...ji,...jk->...ik", R, R), np.broadcast_to(np.eye(3), R.shape), atol=_TOL_ORTHONORMAL)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=_TOL_ORTHONORMAL)
    # the distal link is a3 = 25 mm, the tip offset 25 mm, the proximal 55 mm
    d = np.linalg.norm(np.diff(T[..., :3, 3], axis=-2), axis=-1)
    np.testing.assert_allclose(d[..., 1:], np.broadcast_to([0.0, 0.055, 0.025, 0.025], d[..., 1:].shape), atol=_TOL_ORTHONORMAL)


def test_wrist_transform_is_xyz_fixed_angles():
    a, b, g = 0.3, -0.7, 1.9

    def R_axis(axis, t):
        K = np.zeros((3, 3))
        K[[2, 0, 1], [1, 2, 0]] = axis
        K -= K.T
        return np.eye(3) + np.sin(t) * K + (1 - np.cos(t)) * K @ K

    # fixed angles X-Y-Z: rotate about world x by α, then world y by β, then world z by γ
    R_ref = R_axis([0, 0, 1], g) @ R_axis([0, 1, 0], b) @ R_axis([1, 0, 0], a)
    T = np.asarray(graspjax.model.kinematics.wrist_transform(np.array([1.0, 2.0, 3.0, a, b, g])))
    np.testing.assert_allclose(T[:3, :3], R_ref, atol=_TOL_SAME)
    np.testing.assert_allclose(T[:3, 3], [1, 2, 3])


@pytest.mark.parametrize(
    "call, field",
    [
        (lambda h: graspjax.fingertip_positions(h, np.zeros(14), np.zeros(6)), "q: expected shape"),
        (lambda h: graspjax.fingertip_positions(h, np.zeros(15), np.zeros(7)), "wrist: expected shape"),
        (lambda h: graspjax.fingertip_positions(h, np.full(15, np.nan), np.zeros(6)), "q: contains NaN"),
        (lambda h: graspjax.inverse_kinematics(h, np.zeros((4, 3)), np.zeros(6)), "p_world_tip"),
        (lambda h: graspjax.inverse_kinematics(h, np.full((5, 3), np.inf), np.zeros(6)), "p_world_tip"),
        (lambda h: graspjax.hand_jacobian(h, np.zeros(15), np.zeros(6), np.zeros((5, 3))), "R_world_contact"),
        (lambda h: graspjax.hand_jacobian(h, np.zeros(15), np.zeros(6), np.zeros((5, 3, 3)), contact="sticky"), "contact"),
        (lambda h: graspjax.fingertip_positions(h, ["a"] * 15, np.zeros(6)), "q: expected a numeric"),
    ],
)
def test_bad_input_raises_value_error_naming_the_field(hand, call, field):
    with pytest.raises(ValueError, match=field):
        call(hand)


def test_link_frame_orientations_match_finite_differences(hand, rng):
    """d(link frames)/dq by autodiff equals central finite differences (rotations included)."""
    q, wrist = random_postures(hand, rng, 1)
    f = lambda qq: np.asarray(frames_fn(hand, qq, wrist[0]))[..., :3, :].reshape(-1)  # noqa: E731
    J_ad = np.asarray(jax.jacfwd(lambda qq: graspjax.model.kinematics.link_frames(hand, qq, wrist[0])[..., :3, :].reshape(-1))(q[0]))
    np.testing.assert_allclose(J_ad, central_fd(f, q[0]), atol=_FD_TOL)


def test_float32_ik_at_the_limits(rng):
    h32 = graspjax.dlr_hit2(dtype=jnp.float32)
    lo, hi = np.asarray(h32.q_min[:3]), np.asarray(h32.q_max[:3])
    q = np.tile(np.array(list(itertools.product(*zip(lo, hi)))), 5).astype(np.float32)
    wrist = jnp.asarray([0.1, -0.05, 0.3, 0.2, -0.4, 1.0], jnp.float32)
    sol = graspjax.inverse_kinematics(h32, graspjax.fingertip_positions(h32, q, wrist), wrist)
    assert sol.q.dtype == jnp.float32
    assert bool(jnp.all(sol.within_limits))
    np.testing.assert_allclose(sol.q, q, atol=_IK_TOL_F32_RAD)


def test_hand_jacobian_rejects_frames_that_are_not_rotations(hand):
    with pytest.raises(ValueError, match="R_world_contact: not proper rotations"):
        graspjax.hand_jacobian(hand, hand.q_mid, np.zeros(6), 3 * np.broadcast_to(np.eye(3), (5, 3, 3)))
    with pytest.raises(ValueError, match="angles"):
        graspjax.model.kinematics.rotation_xyz_fixed([0.1, 0.2])
    np.testing.assert_allclose(graspjax.model.kinematics.rotation_xyz_fixed([0.0, 0.0, 0.0]), np.eye(3))
