"""Property-based tests (hypothesis, the fixed "ci" profile of conftest.py): FK/IK round trip,
grasp-matrix rank and wrench balance, GFO optimality and infeasibility, solver status against
residuals, configuration round trips. Every jitted function compiles once per module (fixed
shapes); the examples vary the values."""
import math
import tomllib

import jax
import jax.numpy as jnp
import numpy as np
from hypothesis import assume, event, given
from hypothesis import strategies as st

import graspjax as gj
from graspjax.solvers.augmented_lagrangian import al_solve
from graspjax.solvers.al_types import ALSettings, ALStatus
from graspjax.io.config import config_from_dict, config_to_dict, config_to_toml, load_config

HAND = gj.dlr_hit2(0.01)
LO, HI = np.asarray(HAND.q_min), np.asarray(HAND.q_max)
fk = jax.jit(gj.fingertip_positions)
ik = jax.jit(gj.inverse_kinematics)
grasp_matrix = jax.jit(lambda p, R, com: gj.grasp_matrix(p, None, com, frames=R))
solve_gfo = jax.jit(gj.solve_gfo)

_ATOL_IK_RAD = 1e-9  # IK(FK(q)) = q
_ATOL_WRENCH = 1e-12  # [N, N m] G f against the summed wrenches
_RANK_TOL = 1e-9  # singular-value threshold of rank G
_MIN_NORMAL = 0.1  # drawn normals shorter than this are not used (no direction)
_MIN_SPREAD_M = 1e-3  # [m] collinear / non-collinear contacts are this clearly so
_ATOL_PRIMAL_N = 1e-10  # [N] equilibrium and cones of the GFO optimum
_ATOL_DUAL = 1e-9  # dual feasibility of its multipliers
_RTOL_GAP = 1e-8  # duality gap relative to F
_RTOL_F = 1e-6  # F* against Clarabel's optimum
_RTOL_F_INACCURATE = 1e-4  # ... where Clarabel reports "optimal_inaccurate" (its reduced tolerances)
_RTOL_VIOLATION, _ATOL_VIOLATION = 1e-6, 1e-14  # the solver's violation against the recomputed one
_CONTRADICTION = 0.5  # x0 - x1 = c1 and = c1 + 1 cannot both be nearer than 1/2
_ATOL_CONTRADICTION = 1e-9


def unit_floats(n):
    return st.lists(st.floats(0.0, 1.0), min_size=n, max_size=n).map(np.asarray)


@given(u=unit_floats(15), wrist=st.lists(st.floats(-1.0, 1.0), min_size=6, max_size=6).map(np.asarray))
def test_ik_inverts_fk_within_the_joint_limits(u, wrist):
    q = LO + u * (HI - LO)
    wrist = wrist * np.array([0.1, 0.1, 0.1, np.pi, np.pi / 2, np.pi])
    sol = ik(HAND, fk(HAND, q, wrist), wrist)
    assert bool(jnp.all(sol.reachable)) and bool(jnp.all(sol.within_limits))
    np.testing.assert_allclose(np.asarray(sol.q), q, atol=_ATOL_IK_RAD, rtol=0)


def _skew(r):
    return np.array([[0, -r[2], r[1]], [r[2], 0, -r[0]], [-r[1], r[0], 0]])


@given(points=st.lists(st.lists(st.floats(-0.05, 0.05), min_size=3, max_size=3), min_size=5, max_size=5),
       normals=st.lists(st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3), min_size=5, max_size=5),
       forces=st.lists(st.floats(-10.0, 10.0), min_size=15, max_size=15), collinear=st.booleans())
def test_grasp_matrix_balances_wrenches_and_has_rank_6_unless_collinear(points, normals, forces, collinear):
    p = np.asarray(points)
    n = np.asarray(normals)
    assume(np.all(np.linalg.norm(n, axis=1) > _MIN_NORMAL))
    if collinear:  # all contacts on one line through p[0] along p[1] - p[0]
        d = p[1] - p[0]
        assume(np.linalg.norm(d) > _MIN_SPREAD_M)
        p = p[0] + np.linspace(-1.0, 1.5, 5)[:, None] * d
    else:  # clearly not collinear: the centred points span a plane (second singular value)
        assume(np.linalg.svd(p - p.mean(0), compute_uv=False)[1] > _MIN_SPREAD_M)
    R = np.asarray(gj.contact_frames(n / np.linalg.norm(n, axis=1, keepdims=True)))
    com = np.array([0.001, -0.002, 0.003])
    G = np.asarray(grasp_matrix(p, R, com))
    f = np.asarray(forces)
    f_world = np.einsum("cij,cj->ci", R, f.reshape(5, 3))
    wrench = np.concatenate([f_world.sum(0), sum(_skew(pi - com) @ fi for pi, fi in zip(p, f_world))])
    np.testing.assert_allclose(G @ f, wrench, atol=_ATOL_WRENCH)  # G f is the net wrench on the object
    assert np.linalg.matrix_rank(G, tol=_RANK_TOL) == (5 if collinear else 6)


CYL = gj.cylinder(0.02, 0.15, mass=0.2)
W_EXT = np.asarray(gj.weight_wrench(CYL))


def _clarabel(G, mu):
    import cvxpy as cp

    f = cp.Variable(G.shape[1])
    cons = [G @ f == -W_EXT] + [cp.norm(f[3 * i + 1: 3 * i + 3]) <= mu * f[3 * i] for i in range(G.shape[1] // 3)]
    prob = cp.Problem(cp.Minimize(cp.norm(f[0::3])), cons)
    prob.solve(solver=cp.CLARABEL)
    return prob.status, prob.value


@given(h=st.lists(st.floats(-0.06, 0.06), min_size=5, max_size=5),
       phi=st.lists(st.floats(0.0, 2 * math.pi), min_size=5, max_size=5),
       mu=st.floats(0.1, 1.2), one_sided=st.booleans())
def test_gfo_optimum_satisfies_kkt_and_infeasible_means_no_force_exists(h, phi, mu, one_sided):
    """Every example counts: Clarabel's "optimal_inaccurate" is compared with the looser
    ``_RTOL_F_INACCURATE`` and counted (hypothesis ``event``), never dropped; graspjax's own
    optimum is always checked by its KKT conditions, which certify it whatever Clarabel says."""
    phi = np.asarray(phi) * (0.15 if one_sided else 1.0)  # one-sided: normals within ±0.47 rad
    p, R = gj.surface_frame(CYL, np.stack([np.asarray(h), phi], -1))
    G = np.asarray(grasp_matrix(p, R, CYL.position))
    res = solve_gfo(G, W_EXT, mu)
    status, F_ref = _clarabel(G, mu)
    code = int(res.status)
    event(f"clarabel: {status}")
    assert status in ("optimal", "optimal_inaccurate", "infeasible", "infeasible_inaccurate"), status
    if status == "infeasible" or (status == "infeasible_inaccurate" and code == gj.GFOStatus.INFEASIBLE):
        assert code == gj.GFOStatus.INFEASIBLE and bool(jnp.all(jnp.isnan(res.f)))
        return
    assert gj.GFOStatus.ok(code), gj.GFOStatus.describe(code)
    f = np.asarray(res.f).reshape(5, 3)
    y, z = np.asarray(res.eq_multipliers), np.asarray(res.cone_duals)
    Gty = (G.T @ y).reshape(5, 3)
    # KKT of min ‖fn‖ s.t. G f = -w, f_i ∈ K_μ: primal and dual feasibility, zero gap
    np.testing.assert_allclose(G @ f.reshape(-1), -W_EXT, atol=_ATOL_PRIMAL_N)
    assert np.all(np.hypot(f[:, 1], f[:, 2]) <= mu * f[:, 0] + _ATOL_PRIMAL_N)
    np.testing.assert_allclose(z[:, 1:], Gty[:, 1:], atol=_ATOL_DUAL)
    assert np.all(z[:, 0] >= np.hypot(z[:, 1], z[:, 2]) - _ATOL_DUAL)
    assert np.linalg.norm(Gty[:, 0] - mu * z[:, 0]) <= 1.0 + _ATOL_DUAL
    F = float(res.F)
    assert abs(F - W_EXT @ y) <= _RTOL_GAP * F
    # and the same optimum as Clarabel (to its own accuracy when it says it is inaccurate; where it
    # says "infeasible_inaccurate" the KKT conditions above have certified graspjax's optimum)
    if status != "infeasible_inaccurate":
        rtol = _RTOL_F if status == "optimal" else _RTOL_F_INACCURATE
        assert abs(F - F_ref) <= rtol * F_ref


SETTINGS = ALSettings(outer_iterations=6, inner_iterations=40, tol=1e-8)


def _qp(x, d):
    """min |x - a|² s.t. Σx = b, x0 - x1 = c1, k (x0 - x1 - c1 - 1) = 0, x0 <= c0 (k = 1: contradictory)."""
    a, b, c, k = d
    return jnp.sum((x - a) ** 2), jnp.zeros((1,), x.dtype), \
        jnp.stack([jnp.sum(x) - b, x[0] - x[1] - c[1], k * (x[0] - x[1] - c[1] - 1.0)]), jnp.stack([x[0] - c[0]])


solve_qp = jax.jit(lambda x0, d: al_solve(_qp, x0, d, settings=SETTINGS, batched_data=False))


@given(a=st.lists(st.floats(-2.0, 2.0), min_size=3, max_size=3), b=st.floats(-3.0, 3.0),
       c=st.lists(st.floats(-2.0, 2.0), min_size=2, max_size=2), x0=st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3),
       contradictory=st.booleans())
def test_solver_status_agrees_with_the_residuals(a, b, c, x0, contradictory):
    """The status is CONVERGED/MAX_ITERATIONS exactly when the independently recomputed
    violation is within tol, else INFEASIBLE; two contradictory equalities (x0 - x1 = c1 and
    = c1 + 1) always end INFEASIBLE with a violation >= 1/2."""
    a, c, k = np.asarray(a), np.asarray(c), float(contradictory)
    res = solve_qp(jnp.asarray([x0]), (jnp.asarray(a), jnp.asarray(b), jnp.asarray(c), jnp.asarray(k)))
    x = np.asarray(res.x[0])
    d = x[0] - x[1] - c[1]
    viol = max(abs(x.sum() - b), abs(d), abs(k * (d - 1.0)), max(x[0] - c[0], 0.0))
    status = int(res.status[0])
    assert status != ALStatus.NAN
    np.testing.assert_allclose(float(res.violation[0]), viol, rtol=_RTOL_VIOLATION, atol=_ATOL_VIOLATION)
    if status in (ALStatus.CONVERGED, ALStatus.MAX_ITERATIONS):
        assert viol <= SETTINGS.tol
    else:
        assert status == ALStatus.INFEASIBLE and viol > SETTINGS.tol
    if contradictory:
        assert status == ALStatus.INFEASIBLE and viol >= _CONTRADICTION - _ATOL_CONTRADICTION
    else:  # a consistent convex problem from any start: solved
        assert status in (ALStatus.CONVERGED, ALStatus.MAX_ITERATIONS)


FINITE = dict(allow_nan=False, allow_infinity=False)
TABLE_VALUES = {
    "problem": {"formulation": st.sampled_from(["surface", "joint", "synergy", "bilevel"]),
                "non_penetration": st.booleans(), "label": st.text(max_size=40)},
    "objective": {"force": st.floats(0.0, 10.0), "manipulability": st.floats(0.0, 10.0)},
    "hand": {"fingertip_radius": st.floats(0.001, 0.02), "n_synergies": st.integers(1, 15),
             "stiffness": st.floats(1.0, 1e7)},
    "object": {"type": st.sampled_from(["cylinder", "sphere", "ellipsoid"]), "radius": st.floats(0.005, 0.08),
               "height": st.floats(0.01, 0.5), "mass": st.floats(0.001, 5.0),
               "position": st.lists(st.floats(-1.0, 1.0, **FINITE), min_size=3, max_size=3),
               "semi_axes": st.lists(st.floats(0.005, 0.08), min_size=3, max_size=3)},
    "contact": {"mu": st.floats(0.01, 5.0), "gravity": st.lists(st.floats(-20.0, 20.0), min_size=3, max_size=3)},
    "constraints": {"finger_gap": st.floats(0.0, 0.05)},
    "solver": {"outer_iterations": st.integers(1, 50), "inner_iterations": st.integers(1, 1000),
               "tol": st.floats(1e-14, 1e-2), "penalty": st.one_of(st.just("auto"), st.floats(1e-3, 1e4)), "growth": st.floats(1.01, 100.0),
               "polish_steps": st.integers(0, 100)},
    "sweep": {"restarts": st.integers(1, 100000), "seed": st.integers(0, 2**63), "tilt": st.floats(0.0, 1.0)},
}


@st.composite
def user_configs(draw):
    user = {}
    for table in draw(st.lists(st.sampled_from(sorted(TABLE_VALUES)), unique=True, max_size=5)):
        keys = draw(st.lists(st.sampled_from(sorted(TABLE_VALUES[table])), unique=True, min_size=1))
        user[table] = {k: draw(TABLE_VALUES[table][k]) for k in keys}
    return user


@given(user=user_configs())
def test_config_round_trips_through_toml(user, tmp_path_factory):
    try:
        cfg = config_from_dict(user, "hypothesis")
    except gj.ConfigError:
        assume(False)  # an invalid combination (e.g. a point fingertip with non-penetration): not this test
    text = config_to_toml(cfg)
    assert config_from_dict(tomllib.loads(text)) == cfg
    path = tmp_path_factory.mktemp("cfg") / "c.toml"
    path.write_text(text, encoding="utf-8")
    assert load_config(path) == cfg
    assert config_from_dict(config_to_dict(cfg)) == cfg
