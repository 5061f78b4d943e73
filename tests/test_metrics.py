"""Quality metrics (thesis §2.3-2.4): F, M, Q, α, β, C against direct NumPy formulas and their
gradients against central differences; the Ferrari-Canny ε against a case solved on paper and
against linear programs (scipy.optimize.linprog, independent of Qhull)."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.optimize import linprog

import graspjax
from helpers import central_fd, random_postures

fnorm = jax.jit(graspjax.force_norm, static_argnames="contact")
manip = jax.jit(graspjax.manipulability)
log_manip = jax.jit(graspjax.grasp.metrics.log_manipulability)
qdist = jax.jit(graspjax.grasp.metrics.joint_limit_distance)
ratios = jax.jit(graspjax.grasp.metrics.transmission_ratios)
compat = jax.jit(graspjax.task_compatibility)
wrenches = jax.jit(graspjax.grasp.metrics.primitive_wrenches, static_argnames="k")

# tolerances, float64 (relative unless named ATOL)
_RTOL_SUM = 1e-14  # sums of squares recomputed in NumPy (F, Q)
_RTOL_FD = 1e-8  # gradients against central differences
_ATOL_FD_SCALED = 2e-6  # metric Jacobians (each row divided by its largest entry) against central differences
_ATOL_FD_WRENCH = 1e-7  # primitive-wrench Jacobian against central differences
_RTOL_DET = 1e-10  # M by QR against sqrt(det J Jᵀ), the task ratios β and C against NumPy
_RTOL_LOG = 1e-12  # log M, the ratios α against NumPy; exact polytopes' ε
_RANK_DEFICIENT = 1e-10  # M of a rank-deficient J relative to its rows' norms
_RTOL_SAME = 1e-13  # jit, vmap and the loop over the batch
_RTOL_EPS = 1e-10  # ε of the cube grasp against its value on paper
_RTOL_LP = 1e-8  # the ray's exit from the hull by linear programming
_ATOL_WRENCH = 1e-14  # primitive wrenches against their formula
_CLOSURE_EPS = 1e-9  # ε above which a grasp is force closure (graspjax.is_force_closure)
_DECIDED_EPS = 1e-6  # |ε| above which Qhull and the LP must agree
_RTOL_EXIT = 1e-9  # every ray leaves the hull at ε or beyond (LP rounding)

# Task of thesis ch. 6: torque and angular velocity about +y, plus a second direction each.
FORCE_DIRS = np.array([[0, 0, 0, 0, 1.0, 0], [1.0, 0.5, 0, 0, 0, 0.02]])
FORCE_W, FORCE_S = np.array([1.0, 0.5]), np.array([1.0, -1.0])
VEL_DIRS = np.array([[0, 0, 0, 0, 2.0, 0], [0.01, 0, 0.03, 1.0, 0, 0]])
VEL_W, VEL_S = np.array([2.0, 0.3]), np.array([1.0, -1.0])


def np_ratios(H, eta):
    eta = eta / np.linalg.norm(eta, axis=-1, keepdims=True)
    A = H @ H.T
    alpha = np.array([(e @ A @ e) ** -0.5 for e in eta])
    beta = np.array([(e @ np.linalg.inv(A) @ e) ** -0.5 for e in eta])
    return alpha, beta


def np_compat(H):
    alpha, _ = np_ratios(H, FORCE_DIRS)
    _, beta = np_ratios(H, VEL_DIRS)
    return np.sum(FORCE_W * alpha ** (2 * FORCE_S)) + np.sum(VEL_W * beta ** (2 * VEL_S))


def compat_task(H):
    return graspjax.task_compatibility(H, FORCE_DIRS, FORCE_W, FORCE_S, VEL_DIRS, VEL_W, VEL_S)


# --- F, M, Q ---------------------------------------------------------------------------------------


def test_force_norm_matches_its_formula(rng):
    f = rng.normal(size=(2, 20))
    for contact, m in (("hard", 3), ("soft", 4), ("frictionless", 1)):
        fn = f[:, : 5 * m].reshape(2, 5, m)[..., 0]
        np.testing.assert_allclose(fnorm(f[:, : 5 * m], contact), np.sqrt(np.sum(fn**2, -1)), rtol=_RTOL_SUM)
    g = jax.grad(graspjax.force_norm)(jnp.zeros(15))
    np.testing.assert_array_equal(g, np.zeros(15))  # safe norm: finite at f = 0
    x = rng.normal(size=15)
    np.testing.assert_allclose(jax.grad(graspjax.force_norm)(x), central_fd(fnorm, x), rtol=_RTOL_FD)


def test_manipulability_matches_sqrt_det(rng):
    for shape in ((15, 15), (6, 15), (2, 5, 15)):
        J = rng.normal(size=shape)
        ref = np.sqrt(np.linalg.det(J @ np.swapaxes(J, -1, -2)))
        np.testing.assert_allclose(manip(J), ref, rtol=_RTOL_DET)
        np.testing.assert_allclose(log_manip(J), np.log(ref), rtol=_RTOL_LOG)
    assert float(manip(rng.normal(size=(20, 15)))) == 0.0  # soft-finger rows: J Jᵀ singular
    # Rank-deficient wide J: J Jᵀ is singular up to rounding (its computed determinant may
    # be negative); M must be ~0, never NaN.
    J = rng.normal(size=(6, 5)) @ rng.normal(size=(5, 15))
    M = float(manip(J))
    assert np.isfinite(M) and M < _RANK_DEFICIENT * np.sqrt(np.linalg.det(np.diag(np.sum(J * J, -1))))
    assert not np.isnan(float(log_manip(J)))


def test_joint_limit_distance_matches_its_formula(hand, rng):
    q_min, q_max = np.asarray(hand.q_min), np.asarray(hand.q_max)
    q = rng.uniform(q_min - 0.2, q_max + 0.2, size=(3, 15))
    ref = np.sum(((q - 0.5 * (q_min + q_max)) / (q_max - q_min)) ** 2, axis=-1)
    np.testing.assert_allclose(qdist(q, hand.q_min, hand.q_max), ref, rtol=_RTOL_SUM)
    assert float(qdist(hand.q_mid, hand.q_min, hand.q_max)) == 0.0
    np.testing.assert_allclose(qdist(hand.q_max, hand.q_min, hand.q_max), 15 / 4, rtol=_RTOL_SUM)


def test_transmission_ratios_and_compatibility_match_numpy(rng):
    H = rng.normal(size=(6, 15)) * 0.05
    eta = rng.normal(size=(4, 6)) * 3  # not unit: normalized internally
    alpha, beta = ratios(H, eta)
    a_ref, b_ref = np_ratios(H, eta)
    np.testing.assert_allclose(alpha, a_ref, rtol=_RTOL_LOG)
    np.testing.assert_allclose(beta, b_ref, rtol=_RTOL_DET)
    np.testing.assert_allclose(compat(H, FORCE_DIRS, FORCE_W, FORCE_S, VEL_DIRS, VEL_W, VEL_S), np_compat(H), rtol=_RTOL_DET)
    # Along an eigenvector of H Hᵀ with eigenvalue σ²: α = 1/σ, β = σ (the ellipsoids' axes).
    s2, V = np.linalg.eigh(H @ H.T)
    alpha, beta = ratios(H, V.T)
    np.testing.assert_allclose(alpha, s2**-0.5, rtol=_RTOL_DET)
    np.testing.assert_allclose(beta, s2**0.5, rtol=_RTOL_DET)
    # Either group may be empty.
    empty, none = np.zeros((0, 6)), np.zeros(0)
    a_ref, _ = np_ratios(H, FORCE_DIRS)
    np.testing.assert_allclose(
        compat(H, FORCE_DIRS, FORCE_W, FORCE_S, empty, none, none), np.sum(FORCE_W * a_ref ** (2 * FORCE_S)), rtol=_RTOL_LOG
    )
    _, b_ref = np_ratios(H, VEL_DIRS)
    np.testing.assert_allclose(
        compat(H, empty, none, none, VEL_DIRS, VEL_W, VEL_S), np.sum(VEL_W * b_ref ** (2 * VEL_S)), rtol=_RTOL_DET
    )


def test_jit_vmap_and_loop_agree(rng):
    H = rng.normal(size=(3, 6, 15))
    J = rng.normal(size=(3, 15, 15))
    loop_c = np.array([compat_task(h) for h in H])
    np.testing.assert_allclose(jax.jit(compat_task)(H), loop_c, rtol=_RTOL_SAME)
    np.testing.assert_allclose(jax.vmap(compat_task)(H), loop_c, rtol=_RTOL_SAME)
    loop_a = np.stack([graspjax.grasp.metrics.transmission_ratios(h, VEL_DIRS)[1] for h in H])
    np.testing.assert_allclose(ratios(H, VEL_DIRS)[1], loop_a, rtol=_RTOL_SAME)
    np.testing.assert_allclose(jax.vmap(graspjax.grasp.metrics.transmission_ratios, (0, None))(H, VEL_DIRS)[1], loop_a, rtol=_RTOL_SAME)
    loop_m = np.array([graspjax.manipulability(j) for j in J])
    np.testing.assert_allclose(manip(J), loop_m, rtol=_RTOL_SAME)
    np.testing.assert_allclose(jax.vmap(graspjax.manipulability)(J), loop_m, rtol=_RTOL_SAME)


# --- gradients through the hand --------------------------------------------------------------------


def _metric_vector(hand, q, wrist, p_world_contact, R_world_contact, com):
    """(1e20 M, log M, Q, α_1, α_2, β_1, β_2, C) of one hand grasp."""
    G = graspjax.grasp_matrix(p_world_contact, None, com, frames=R_world_contact)
    J = graspjax.hand_jacobian(hand, q, wrist, R_world_contact, p_world_contact)
    H = graspjax.grasp.contacts.hand_object_jacobian(G, J)
    alpha, _ = graspjax.grasp.metrics.transmission_ratios(H, FORCE_DIRS)
    _, beta = graspjax.grasp.metrics.transmission_ratios(H, VEL_DIRS)
    scalars = [
        1e20 * graspjax.manipulability(J),  # M ~ 1e-20 m^15 for the DLR hand
        graspjax.grasp.metrics.log_manipulability(J),
        graspjax.grasp.metrics.joint_limit_distance(q, np.asarray(hand.q_min), np.asarray(hand.q_max)),
    ]
    return jnp.concatenate([jnp.stack(scalars), alpha, beta, compat_task(H)[None]])


@pytest.fixture(scope="module")
def hand_grasp(hand):
    rng = np.random.default_rng(7)
    q, wrist = random_postures(hand, rng, 1, margin=0.1)
    normals = rng.normal(size=(5, 3))
    return q[0], wrist[0], np.asarray(graspjax.contact_frames(normals))


def _assert_jacobian_close(J_ad, J_fd):
    scale = np.abs(J_fd).max(axis=-1, keepdims=True)  # per metric
    np.testing.assert_allclose(J_ad / scale, J_fd / scale, atol=_ATOL_FD_SCALED)


def test_metric_gradients_wrt_joint_angles(hand, hand_grasp):
    """q moves the fingertips (so the contact points, G and J) and the joints."""
    q, wrist, R = hand_grasp

    def of_q(q_):
        p = graspjax.fingertip_positions(hand, q_, wrist)
        return _metric_vector(hand, q_, wrist, p, R, jnp.mean(p, axis=0))

    value = jax.jit(of_q)
    assert np.all(np.isfinite(value(q)))
    fd = central_fd(value, q)
    _assert_jacobian_close(np.asarray(jax.jit(jax.jacfwd(of_q))(q)), fd)
    _assert_jacobian_close(np.asarray(jax.jit(jax.jacrev(of_q))(q)), fd)


def test_metric_gradients_wrt_contact_points(hand, hand_grasp):
    q, wrist, R = hand_grasp
    p0 = np.asarray(graspjax.fingertip_positions(hand, q, wrist))
    com = p0.mean(axis=0) + 0.005

    def of_p(p_flat):
        return _metric_vector(hand, q, wrist, p_flat.reshape(5, 3), R, com)[3:]  # α, β, C

    fd = central_fd(jax.jit(of_p), p0.ravel(), eps=1e-7)
    _assert_jacobian_close(np.asarray(jax.jit(jax.jacrev(of_p))(jnp.asarray(p0.ravel()))), fd)


# --- ε: the hull routine on point sets with known insphere -------------------------------------------


def test_hull_epsilon_of_known_polytopes():
    """Cross-polytope conv{±e_k} ⊂ R^6: facets s·x = 1, s ∈ {±1}^6, at distance 1/√6; shifted by
    c its facets are s·(x - c) = 1, the origin at signed distance (1 + s·c)/√6, least for
    s = -sign(c): (1 - |c|_1)/√6. The cube [-1, 1]^6 has insphere radius 1."""
    E = np.eye(6)
    cross = np.concatenate([E, -E])
    np.testing.assert_allclose(graspjax.grasp.metrics.wrench_hull_epsilon(cross), 1 / np.sqrt(6), rtol=_RTOL_LOG)
    for shift in (0.5, 2.0):
        c = shift * E[2]
        np.testing.assert_allclose(graspjax.grasp.metrics.wrench_hull_epsilon(cross + c), (1 - shift) / np.sqrt(6), rtol=_RTOL_LOG)
    cube = np.array(np.meshgrid(*[[-1.0, 1.0]] * 6)).reshape(6, -1).T
    np.testing.assert_allclose(graspjax.grasp.metrics.wrench_hull_epsilon(cube), 1.0, rtol=_RTOL_LOG)
    flat = cross.copy()
    flat[:, 5] = 0.0  # in a hyperplane: no 6-ball fits
    assert graspjax.grasp.metrics.wrench_hull_epsilon(flat) == 0.0
    assert graspjax.grasp.metrics.wrench_hull_epsilon(cross[:6]) == 0.0  # 6 points: a simplex at best, flat here
    out = graspjax.grasp.metrics.wrench_hull_epsilon(np.stack([cross, cross + 2 * E[0], flat]))
    assert out.shape == (3,)


# --- ε of grasps --------------------------------------------------------------------------------------

CUBE_HALF = 0.03


def cube_grasp(offset=np.zeros(3)):
    """Six contacts at the face centres σ a e_i of a cube centred at the cm, normals inward."""
    E = np.eye(3)
    points = np.concatenate([CUBE_HALF * E, -CUBE_HALF * E]) + offset
    normals = np.concatenate([-E, E])
    # Tangent axes along the other two world axes (t̂ = e_{i+1}, ô = n̂ × t̂).
    t = np.roll(E, -1, axis=0)
    t = np.concatenate([t, t])
    frames = np.stack([normals, t, np.cross(normals, t)], axis=-1)
    return points, normals, frames, offset


@pytest.mark.parametrize("mu,scale", [(0.5, 1.0), (0.8, 2.0)])
def test_epsilon_of_the_cube_grasp_solved_on_paper(mu, scale):
    """ε = λ μ / √3 with λ = a / ρ, for six contacts at the face centres of a cube of half-size a
    about the cm, k = 4 cone edges along the world axes, torque_scale ρ.

    Wrenches. The contact at c = σ a e_i (σ = ±1) has n̂ = -σ e_i and edges f = -σ e_i + μ s e_j
    (j ≠ i, s = ±1); its moment divided by ρ is (σ a e_i) × f / ρ = λ μ σ s ε_ijk e_k. So each
    primitive wrench has moment ±λμ e_k, and the four with moment +λμ e_3 have forces
    ±v1, ±v2 with v1 = -e1 + μ e2, v2 = μ e1 + e2 (from (i, j) = (1, 2), σ = s and (2, 1),
    σ = -s): orthogonal, of length r = √(1 + μ²), spanning the plane ⟂ e_3. The same holds for
    each signed axis ±λμ e_k with a square in the plane ⟂ e_k.

    Support function h(u) = max_w u·w for a unit u = (x, y) (x force part, y moment part).
    Upper bound: u* = (0, (1, 1, 1)/√3) gives u*·w = ±λμ/√3 for every w, so the hull lies in
    {u*·w <= λμ/√3}: ε <= λμ/√3.
    Lower bound: for each k take the four wrenches with moment sign(y_k) λμ e_k:
    h(u) >= λμ|y_k| + max(|x·v1|, |x·v2|) >= λμ|y_k| + r |x_⊥k| / √2, as
    (x·v1)² + (x·v2)² = r² |x_⊥k|² (x_⊥k: x projected on the plane ⟂ e_k). When
    λμ <= r/√2 (true here): h(u) >= λμ (|y_k| + |x_⊥k|) >= λμ (y_k² + |x_⊥k|²)^(1/2), and
    Σ_k (y_k² + |x_⊥k|²) = |y|² + 2|x|² >= 1, so some k has y_k² + |x_⊥k|² >= 1/3:
    h(u) >= λμ/√3 for every unit u. Hence the origin is inside and ε = min_u h(u) = λμ/√3.
    """
    offset = np.array([0.1, -0.2, 0.05])  # ε is invariant under translating the whole grasp
    points, normals, frames, com = cube_grasp(offset)
    rho = scale * CUBE_HALF
    expected = mu / (scale * np.sqrt(3))
    eps = graspjax.ferrari_canny_epsilon(points, normals, com, mu, frames=frames, k=4, torque_scale=rho)
    np.testing.assert_allclose(eps, expected, rtol=_RTOL_EPS)
    # Default frames: t̂ = world y, and world x where n̂ = ±y -- the same set of four edges.
    eps_default = graspjax.ferrari_canny_epsilon(points, normals, com, mu, k=4, torque_scale=rho)
    np.testing.assert_allclose(eps_default, expected, rtol=_RTOL_EPS)
    # Independent check by LP (no Qhull): the ray from the origin along u leaves the hull at
    # t(u) >= ε, with equality along the facet normal u*.
    W = np.asarray(wrenches(points, normals, com, mu, frames=frames, k=4, torque_scale=rho)).reshape(-1, 6)
    np.testing.assert_allclose(ray_exit(W, np.array([0, 0, 0, 1.0, 1.0, 1.0]) / np.sqrt(3)), expected, rtol=_RTOL_LP)
    u = np.random.default_rng(3).normal(size=(20, 6))
    exits = np.array([ray_exit(W, v / np.linalg.norm(v)) for v in u])
    assert np.all(exits >= expected * (1 - _RTOL_EXIT))


def ray_exit(W, u):
    """max t such that t u ∈ conv(W), by linear programming: t u = Σ λ_k w_k, Σ λ = 1, λ >= 0."""
    n = len(W)
    A_eq = np.zeros((7, n + 1))
    A_eq[:6, :n] = W.T
    A_eq[:6, n] = -u
    A_eq[6, :n] = 1.0
    b_eq = np.r_[np.zeros(6), 1.0]
    c = np.zeros(n + 1)
    c[n] = -1.0
    res = linprog(c, A_eq=A_eq, b_eq=b_eq, bounds=[(0, None)] * n + [(None, None)], method="highs")
    assert res.status == 0
    return res.x[n]


def lp_force_closure_margin(W):
    """max s with Σ λ_k w_k = 0, Σ λ = 1, λ_k >= s: > 0 iff the origin is in the relative
    interior of conv(W); with rank W = 6 that is force closure."""
    n = len(W)
    A_eq = np.zeros((7, n + 1))
    A_eq[:6, :n] = W.T
    A_eq[6, :n] = 1.0
    A_ub = np.hstack([-np.eye(n), np.ones((n, 1))])  # s - λ_k <= 0
    c = np.zeros(n + 1)
    c[n] = -1.0
    res = linprog(c, A_ub=A_ub, b_ub=np.zeros(n), A_eq=A_eq, b_eq=np.r_[np.zeros(6), 1.0],
                  bounds=[(0, None)] * n + [(None, None)], method="highs")
    return res.x[n] if res.status == 0 else -np.inf


def np_cylinder_wrenches(points, normals, mu, k):
    """Primitive wrenches written out for contacts on a y-cylinder (t̂ = y), cm at the origin."""
    angles = 2 * np.pi * np.arange(k) / k
    t = np.broadcast_to([0.0, 1.0, 0.0], normals.shape)
    o = np.cross(normals, t)
    f = normals[:, None] + mu * (np.cos(angles)[None, :, None] * t[:, None] + np.sin(angles)[None, :, None] * o[:, None])
    rho = np.linalg.norm(points, axis=-1).max()
    m = np.cross(points[:, None, :], f) / rho
    return np.concatenate([f, m], -1).reshape(-1, 6)


def cylinder_points(theta, y, radius=0.02):
    points = np.stack([radius * np.cos(theta), y, radius * np.sin(theta)], -1)
    normals = -np.stack([np.cos(theta), np.zeros_like(theta), np.sin(theta)], -1)
    return points, normals


def test_primitive_wrenches_match_their_formula(rng):
    points, normals = cylinder_points(rng.uniform(0, 2 * np.pi, 5), rng.uniform(-0.05, 0.05, 5))
    W = np.asarray(wrenches(points, normals, np.zeros(3), 0.7, k=6))
    assert W.shape == (5, 6, 6)
    np.testing.assert_allclose(W.reshape(-1, 6), np_cylinder_wrenches(points, normals, 0.7, 6), atol=_ATOL_WRENCH)
    # Pure JAX: differentiable in the contact points.
    f = lambda p: graspjax.grasp.metrics.primitive_wrenches(p.reshape(5, 3), normals, jnp.zeros(3), 0.7, k=6, torque_scale=0.03)
    J = np.asarray(jax.jacfwd(f)(jnp.asarray(points.ravel())))
    np.testing.assert_allclose(J, central_fd(jax.jit(f), points.ravel()), atol=_ATOL_FD_WRENCH)


def test_force_closure_agrees_with_a_linear_program(rng):
    """Random five-contact grasps of the ⌀4 cm cylinder, μ = 0.8: force closure (Qhull) iff the
    LP finds strictly positive weights balancing the primitive wrenches."""
    theta = rng.uniform(0, 2 * np.pi, (12, 5))
    y = rng.uniform(-0.05, 0.05, (12, 5))
    theta[:3, :] = rng.uniform(0, 1.2, (3, 5))  # all on one side: not force closure
    points, normals = cylinder_points(theta, y)
    eps = graspjax.ferrari_canny_epsilon(points, normals, np.zeros(3), 0.8)
    closure = graspjax.is_force_closure(points, normals, np.zeros(3), 0.8)
    assert eps.shape == closure.shape == (12,)
    np.testing.assert_array_equal(closure, eps > _CLOSURE_EPS)
    lp = np.array([lp_force_closure_margin(np_cylinder_wrenches(p, n, 0.8, 8)) for p, n in zip(points, normals)])
    decided = np.abs(eps) > _DECIDED_EPS
    np.testing.assert_array_equal(closure[decided], lp[decided] > _CLOSURE_EPS)
    assert 0 < closure.sum() < 12 and not closure[:3].any()
    # A batch is the loop over its grasps.
    np.testing.assert_allclose(eps[3:5], [graspjax.ferrari_canny_epsilon(p, n, np.zeros(3), 0.8) for p, n in
                                          zip(points[3:5], normals[3:5])], rtol=_RTOL_LOG)


def test_good_five_finger_cylinder_grasp_is_force_closure():
    """Thumb opposing four fingers spread along the axis of the ⌀4 cm cylinder, μ = 0.8."""
    theta = np.array([0.0, np.pi - 0.5, np.pi - 0.15, np.pi + 0.15, np.pi + 0.5])
    points, normals = cylinder_points(theta, np.array([0.0, 0.03, 0.01, -0.01, -0.03]))
    assert graspjax.is_force_closure(points, normals, np.zeros(3), 0.8) is True
    eps = graspjax.ferrari_canny_epsilon(points, normals, np.zeros(3), 0.8)
    assert eps > 0.01
    W = np_cylinder_wrenches(points, normals, 0.8, 8)
    u = np.random.default_rng(5).normal(size=(10, 6))
    assert all(ray_exit(W, v / np.linalg.norm(v)) >= eps * (1 - _RTOL_EXIT) for v in u)
    # A finer cone is a larger inscribed pyramid: ε grows with k.
    assert graspjax.ferrari_canny_epsilon(points, normals, np.zeros(3), 0.8, k=16) > eps


def test_grasps_that_are_not_force_closure():
    # Two antipodal hard contacts cannot resist a moment about the line through them: every
    # wrench has zero moment about e_x, the hull is flat (rank 5) and ε = 0.
    points = np.array([[0.03, 0.0, 0.0], [-0.03, 0.0, 0.0]])
    normals = np.array([[-1.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    assert graspjax.ferrari_canny_epsilon(points, normals, np.zeros(3), 0.8) == 0.0
    assert graspjax.is_force_closure(points, normals, np.zeros(3), 0.8) is False
    # Four contacts on the lower cap of a sphere pushing up (n_z = cos 30°), μ = 0.5: every edge
    # has f_z >= cos 30° - 0.5 sin 30° > 0, so the hull lies in {f_z > 0}: origin outside.
    az = np.arange(4) * np.pi / 2
    n = np.stack([-np.sin(np.pi / 6) * np.cos(az), -np.sin(np.pi / 6) * np.sin(az), np.full(4, np.cos(np.pi / 6))], -1)
    eps = graspjax.ferrari_canny_epsilon(-0.03 * n, n, np.zeros(3), 0.5)
    assert eps < 0
    assert not graspjax.is_force_closure(-0.03 * n, n, np.zeros(3), 0.5)


# --- bad input ------------------------------------------------------------------------------------


def test_bad_input_raises_naming_the_field(hand, rng):
    points, normals = cylinder_points(rng.uniform(0, 6, 5), rng.uniform(-0.05, 0.05, 5))
    com = np.zeros(3)
    for mu in (0.0, -0.3):
        with pytest.raises(ValueError, match="mu"):
            graspjax.ferrari_canny_epsilon(points, normals, com, mu)
    with pytest.raises(ValueError, match=r"^k:"):
        graspjax.is_force_closure(points, normals, com, 0.8, k=2)
    with pytest.raises(ValueError, match="torque_scale"):
        graspjax.grasp.metrics.primitive_wrenches(points, normals, com, 0.8, torque_scale=0.0)
    with pytest.raises(ValueError, match="normals"):
        graspjax.ferrari_canny_epsilon(points, normals[:, :2], com, 0.8)
    with pytest.raises(ValueError, match=r"^f:"):
        graspjax.force_norm(np.ones(7))
    with pytest.raises(ValueError, match="contact"):
        graspjax.force_norm(np.ones(6), "slippery")
    with pytest.raises(ValueError, match=r"^J:"):
        graspjax.manipulability(np.ones(15))
    with pytest.raises(ValueError, match="q_max"):
        graspjax.grasp.metrics.joint_limit_distance(hand.q_mid, hand.q_max, hand.q_min)
    with pytest.raises(ValueError, match="q_min"):
        graspjax.grasp.metrics.joint_limit_distance(hand.q_mid, hand.q_min[:3], hand.q_max)
    H = rng.normal(size=(6, 15))
    bad_H = H.copy()
    bad_H[0, 0] = np.nan
    with pytest.raises(ValueError, match=r"^H:"):
        graspjax.grasp.metrics.transmission_ratios(bad_H, FORCE_DIRS)
    with pytest.raises(ValueError, match="eta"):
        graspjax.grasp.metrics.transmission_ratios(H, np.zeros((1, 6)))
    with pytest.raises(ValueError, match="eta"):
        graspjax.grasp.metrics.transmission_ratios(H, np.ones((2, 5)))
    empty, none = np.zeros((0, 6)), np.zeros(0)
    with pytest.raises(ValueError, match="force_directions"):
        graspjax.task_compatibility(H, np.zeros((1, 6)), [1.0], [1.0], empty, none, none)
    with pytest.raises(ValueError, match="velocity_weights"):
        graspjax.task_compatibility(H, empty, none, none, VEL_DIRS, [1.0, -1.0], VEL_S)
    with pytest.raises(ValueError, match="velocity_signs"):
        graspjax.task_compatibility(H, empty, none, none, VEL_DIRS, VEL_W, [1.0, 0.5])
    with pytest.raises(ValueError, match="force_weights"):
        graspjax.task_compatibility(H, FORCE_DIRS, [1.0], FORCE_S, empty, none, none)
