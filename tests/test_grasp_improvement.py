"""Thesis ch. 7: sensitivities D = U⁻¹S vs implicit differentiation vs finite differences, and SGI."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import graspjax as gj
from graspjax.optimize import improvement as gi
from graspjax.optimize.improvement import SensitivityStatus, SGIStatus
from graspjax.cli.grasp import DEFAULT_GRASP
from helpers import central_fd

HAND = gj.dlr_hit2()
CYL = gj.cylinder(0.02, 0.15, mass=0.2)
WEIGHTS = (1.0, 0.3, 0.3)
MU = 0.8
GRAVITY = (0.0, -9.81, 0.0)
D_MIN = 0.015  # [m] fingertip collision distance of these tests (the built-in grasp's ring and pinky are 15.9 mm apart)

_RTOL_FD = 1e-5  # D against central differences of re-solves
_RTOL_IMPLICIT = 1e-9  # D against the implicit differentiation of solve_gfo
_ATOL_KKT = 1e-9  # [N] stationarity of (f*, λ*, μ*)
_RTOL_Z = 1e-12  # z* of var against the re-solved z
_MIN_DECREASE = 0.05  # z decrease SGI must reach in 25 steps from the built-in grasp
_SIGN_STEP = 1.0  # Alg. 2 moves every parameter by exactly ±ε_i
_LIMIT_TOL_RAD = 1e-9  # within the joint limits (inverse_kinematics' limit_tol)
_REACH_TOL_M = 1e-9  # [m] the IK posture reaches the fingertip centres
_COLLISION_MARGIN_M = 5e-5  # [m] the collision distance this far below the closest neighbours' gap
_FRICTION_MARGIN = 0.01  # μ this fraction above the least friction that holds the grasp


def default_p():
    """p = (h, φ, wrist) of the built-in ⌀4 cm cylinder grasp."""
    q, wrist = np.array(DEFAULT_GRASP["grasp"]["q"]), np.array(DEFAULT_GRASP["grasp"]["wrist"])
    h_phi = np.asarray(gj.model.surfaces.surface_coordinates(CYL, gj.fingertip_positions(HAND, q, wrist)))
    return np.concatenate([h_phi[:, 0], h_phi[:, 1], wrist])


P0 = default_p()
LOG_M_REF = float(gj.optimize.improvement.grasp_state(HAND, CYL, P0).log_M)


ARGS = (MU, np.array(WEIGHTS), LOG_M_REF, np.array(GRAVITY))


def sensitivities(p):  # the compiled functions gj.improve uses, shared
    return gi._sens_jit(HAND, CYL, p, *ARGS)


def z_and_f(p):
    out = gi._evaluate(HAND, CYL, p, *ARGS)
    return jax.numpy.concatenate([out[0][None], out[-1]])


z_and_f_jit = jax.jit(z_and_f)


def rel_err(a, b):
    return np.max(np.abs(np.asarray(a) - np.asarray(b))) / np.max(np.abs(np.asarray(b)))


def test_thesis_D_equals_implicit_jacobian_and_finite_differences():
    s = sensitivities(P0)
    assert int(s.status) == SensitivityStatus.REGULAR and bool(np.all(s.active))
    assert s.D.shape == (4 * 5 + 7, 16)
    # ∂z/∂p (row 27 of D, Alg. 1's dvar(4nc+7)) and ∂f/∂p (rows 1-15) vs re-solves ...
    fd = central_fd(z_and_f_jit, P0)
    assert rel_err(s.D[-1], fd[0]) < _RTOL_FD
    assert rel_err(s.D[:15], fd[1:]) < _RTOL_FD
    # ... and vs the implicit-diff route through solve_gfo (second-order-cone KKT)
    implicit = jax.jit(jax.jacfwd(z_and_f))(P0)
    assert rel_err(s.D[-1], implicit[0]) < _RTOL_IMPLICIT
    assert rel_err(s.D[:15], implicit[1:]) < _RTOL_IMPLICIT
    # var = (f*, λ*, μ*, z*) satisfies the KKT conditions (7.5)-(7.9) with the smooth cone form
    f, lam, mult = np.asarray(s.var[:15]), np.asarray(s.var[15:21]), np.asarray(s.var[21:26])
    G = np.asarray(gj.optimize.improvement.grasp_state(HAND, CYL, P0).G)
    fb = f.reshape(5, 3)
    grad_g = np.zeros((15, 5))
    for j in range(5):
        grad_g[3 * j : 3 * j + 3, j] = (-2 * MU**2 * fb[j, 0], 2 * fb[j, 1], 2 * fb[j, 2])
    grad_F = np.zeros(15)
    grad_F[0::3] = fb[:, 0] / np.linalg.norm(fb[:, 0])
    np.testing.assert_allclose(WEIGHTS[0] * grad_F + G.T @ lam + grad_g @ mult, 0.0, atol=_ATOL_KKT)
    assert np.all(mult >= 0)
    np.testing.assert_allclose(float(s.var[-1]), float(z_and_f_jit(P0)[0]), rtol=_RTOL_Z)


def test_improve_lowers_z_with_both_step_rules_and_respects_the_stopping_rules():
    max_iterations = 25
    results = {m: gj.improve(HAND, CYL, P0, method=m, weights=WEIGHTS, max_iterations=max_iterations,
                             min_fingertip_distance=D_MIN) for m in ("sign", "line_search")}
    for m, r in results.items():
        h = r.history
        assert r.iterations >= 1 and len(h["z"]) == r.iterations + 1
        assert h["z"].min() < h["z"][0] - _MIN_DECREASE, m
        assert h["inv_M"][-1] < h["inv_M"][0], m
        state = gj.optimize.improvement.grasp_state(HAND, CYL, r.p)
        assert bool(state.within_limits)  # the returned grasp satisfies the joint limits
        # the cap and only the cap gives MAX_ITERATIONS; any other stop is one of Algorithm 1's rules
        assert (r.status == SGIStatus.MAX_ITERATIONS) == (r.iterations == max_iterations), (m, r.stop_reason)
        assert r.status == SGIStatus.MAX_ITERATIONS or SGIStatus.ok(r.status), (m, r.stop_reason)
        assert r.stop_reason == SGIStatus(r.status).message
    ls = results["line_search"].history["z"]
    assert np.all(np.diff(ls) < 0)  # the line search only accepts decreases
    sign = results["sign"].history
    assert np.all(sign["predicted_dz"][1:] < 0)  # Alg. 2 steps go downhill to first order
    assert np.allclose(sign["step"][1:], _SIGN_STEP)  # every parameter moved by exactly ±ε_i


def _contacts(p):
    return np.asarray(gi.grasp_state(HAND, CYL, jnp.asarray(p)).p_world_contact)


def _next_sign_step(r, mu, weights):
    """The trial grasp Algorithm 2 tried after the last accepted iterate of ``r``: p + dp with
    dp_i = -ε_i sign(∂z/∂p_i), ∂z/∂p from the same compiled sensitivities ``improve`` uses."""
    p = r.history["p"][-1]
    sens_fn, _ = gi._compiled(HAND, CYL, dict(mu=mu, weights=tuple(map(float, weights)), log_m_ref=r.log_m_ref,
                                              gravity=GRAVITY))
    grad = np.asarray(sens_fn(jnp.asarray(p)).D)[-1]
    assert np.all(np.isfinite(grad))
    eps = gi.default_steps(CYL, HAND.n_fingers)
    return p + np.where(grad > 0, -eps, eps)


def _within_limits(p):
    """IK of p's fingertip centres within the joint limits, checked here: the IK posture reaches the
    tips (FK) and lies in [q_min, q_max]."""
    state = gi.grasp_state(HAND, CYL, jnp.asarray(p))
    q = np.asarray(state.q)
    tips = np.asarray(state.p_world_contact) - HAND.fingertip_radius * np.asarray(state.R_world_contact)[:, :, 0]
    reached = np.abs(np.asarray(gj.fingertip_positions(HAND, q, np.asarray(p)[10:])) - tips).max() < _REACH_TOL_M
    lo, hi = np.asarray(HAND.q_min), np.asarray(HAND.q_max)
    return bool(reached and np.all(q >= lo - _LIMIT_TOL_RAD) and np.all(q <= hi + _LIMIT_TOL_RAD))


def _has_closure(p, mu):
    """Clarabel (the reference conic solver, its default tolerances) finds forces in the friction
    cones that hold the weight at p: the feasibility problem of the GFO."""
    import cvxpy as cp

    G = np.asarray(gi.grasp_state(HAND, CYL, jnp.asarray(p)).G)
    f = cp.Variable(15)
    cones = [cp.SOC(mu * f[3 * i], f[3 * i + 1: 3 * i + 3]) for i in range(5)]
    prob = cp.Problem(cp.Minimize(0), [G @ f == -np.asarray(gj.weight_wrench(CYL, GRAVITY)), *cones])
    prob.solve(solver=cp.CLARABEL)
    assert prob.status in ("optimal", "infeasible"), prob.status
    return prob.status == "optimal"


def _collides(c, c_ref, d_min):
    """Neighbouring fingers (index..pinky) closer than d_min or in reversed order against c_ref."""
    gaps = c[2:] - c[1:-1]
    ref = c_ref[2:] - c_ref[1:-1]
    return bool(np.any(np.linalg.norm(gaps, axis=1) < d_min) or np.any(np.sum(gaps * ref, axis=1) <= 0))


def _assert_valid(p, mu, d_min):
    assert _within_limits(p) and _has_closure(p, mu) and not _collides(_contacts(p), _contacts(P0), d_min)


def test_sgi_stops_at_a_finger_collision():
    """Ring and pinky start 15.9 mm apart; with the collision distance 0.05 mm below that, the
    first sign step brings them closer than it: FINGER_COLLISION, and the start is returned."""
    c0 = _contacts(P0)
    d_min = np.linalg.norm(c0[2:] - c0[1:-1], axis=1).min() - _COLLISION_MARGIN_M
    r = gj.improve(HAND, CYL, P0, weights=WEIGHTS, max_iterations=25, min_fingertip_distance=d_min)
    assert r.status == SGIStatus.FINGER_COLLISION and r.stop_reason == "finger collision"
    assert SGIStatus.ok(r.status)
    trial = _next_sign_step(r, MU, WEIGHTS)
    assert _within_limits(trial) and _has_closure(trial, MU)  # it violates nothing checked before
    assert _collides(_contacts(trial), c0, d_min)
    _assert_valid(r.p, MU, d_min)


def test_sgi_stops_at_a_joint_limit():
    """Without the joint-limit term (wQ = 0) the sign steps drive the pinky's first joint (5.3e-2 rad
    from its limit at the start) out of its range: JOINT_LIMIT, and the last grasp within them."""
    weights = (1.0, 0.3, 0.0)
    r = gj.improve(HAND, CYL, P0, weights=weights, max_iterations=60, min_fingertip_distance=D_MIN)
    assert r.status == SGIStatus.JOINT_LIMIT and r.stop_reason == "joint limit"
    assert 1 <= r.iterations < 60
    trial = _next_sign_step(r, MU, weights)
    assert not _within_limits(trial)
    _assert_valid(r.p, MU, D_MIN)


def _least_friction(p, lo=0.01, hi=MU, steps=40):
    """The least μ at which solve_gfo holds the weight at p (bisection on its status, through the
    compiled evaluation ``improve`` uses; μ is an argument of it, not a constant)."""
    args = (jnp.asarray(WEIGHTS), jnp.asarray(LOG_M_REF), jnp.asarray(GRAVITY))
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        status = int(gi._eval_jit(HAND, CYL, jnp.asarray(p), jnp.asarray(mid), *args)[4])
        lo, hi = (lo, mid) if gj.GFOStatus.ok(status) else (mid, hi)
    return hi


def test_sgi_stops_where_force_closure_is_lost():
    """μ 1 % above the least friction that holds the built-in grasp, and z = Q alone (wF = wM = 0:
    the steps follow the joint-limit distance, blind to the friction margin; with any force term
    they keep the margin): the first step leaves the grasps that can hold the weight,
    FORCE_CLOSURE_LOST, and the start is returned."""
    margin, weights = _FRICTION_MARGIN, (0.0, 0.0, 1.0)
    mu_star = _least_friction(P0)
    mu = mu_star * (1.0 + margin)
    assert _has_closure(P0, mu) and not _has_closure(P0, mu_star * (1.0 - margin))  # Clarabel agrees on μ*
    r = gj.improve(HAND, CYL, P0, mu=mu, weights=weights, max_iterations=40, min_fingertip_distance=D_MIN)
    assert r.status == SGIStatus.FORCE_CLOSURE_LOST and r.stop_reason == "force closure lost"
    assert SGIStatus.ok(r.status)
    trial = _next_sign_step(r, mu, weights)
    assert _within_limits(trial)  # the joint limits, checked first, hold
    assert not _has_closure(trial, mu)
    _assert_valid(r.p, mu, D_MIN)


def test_sgi_status_follows_the_status_convention():
    codes = [int(m) for m in SGIStatus]
    assert sorted(codes) == list(range(len(codes)))
    assert all(m.message for m in SGIStatus)
    assert not SGIStatus.ok(SGIStatus.MAX_ITERATIONS) and not SGIStatus.ok(SGIStatus.SENSITIVITIES_UNAVAILABLE)
    for m in (SGIStatus.FINGER_COLLISION, SGIStatus.JOINT_LIMIT, SGIStatus.FORCE_CLOSURE_LOST,
              SGIStatus.INSIGNIFICANT_IMPROVEMENT, SGIStatus.INSIGNIFICANT_PREDICTED_IMPROVEMENT,
              SGIStatus.NO_IMPROVEMENT, SGIStatus.NO_ACCEPTABLE_STEP):
        assert SGIStatus.ok(m)
    r = gi.SGIResult("sign", P0, np.zeros(15), 0, SGIStatus.JOINT_LIMIT, {}, 0.0)
    assert r.stop_reason == "joint limit" and r.status == 5


def test_improve_rejects_an_invalid_start():
    bad = P0.copy()
    bad[10:13] += 0.3  # wrist 30 cm away: the fingers cannot reach
    with pytest.raises(ValueError, match="^p0:"):
        gj.improve(HAND, CYL, bad, min_fingertip_distance=D_MIN)
    with pytest.raises(ValueError, match="^method:"):
        gj.improve(HAND, CYL, P0, method="newton")
