"""Thesis ch. 7: sensitivities D = U⁻¹S vs implicit differentiation vs finite differences, and SGI."""
import jax
import numpy as np
import pytest

import graspjax as gj
from graspjax.optimize import improvement as gi
from graspjax.optimize.improvement import SensitivityStatus
from graspjax.cli.grasp import DEFAULT_GRASP
from helpers import central_fd

HAND = gj.dlr_hit2()
CYL = gj.cylinder(0.02, 0.15, mass=0.2)
WEIGHTS = (1.0, 0.3, 0.3)


def default_p():
    """p = (h, φ, wrist) of the built-in ⌀4 cm cylinder grasp."""
    q, wrist = np.array(DEFAULT_GRASP["grasp"]["q"]), np.array(DEFAULT_GRASP["grasp"]["wrist"])
    h_phi = np.asarray(gj.model.objects.surface_coordinates(CYL, gj.fingertip_positions(HAND, q, wrist)))
    return np.concatenate([h_phi[:, 0], h_phi[:, 1], wrist])


P0 = default_p()
LOG_M_REF = float(gj.optimize.improvement.grasp_state(HAND, CYL, P0).log_M)


ARGS = (0.8, np.array(WEIGHTS), LOG_M_REF, np.array([0.0, -9.81, 0.0]))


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
    assert rel_err(s.D[-1], fd[0]) < 1e-5
    assert rel_err(s.D[:15], fd[1:]) < 1e-5
    # ... and vs the implicit-diff route through solve_gfo (second-order-cone KKT)
    implicit = jax.jit(jax.jacfwd(z_and_f))(P0)
    assert rel_err(s.D[-1], implicit[0]) < 1e-9
    assert rel_err(s.D[:15], implicit[1:]) < 1e-9
    # var = (f*, λ*, μ*, z*) satisfies the KKT conditions (7.5)-(7.9) with the smooth cone form
    f, lam, mult = np.asarray(s.var[:15]), np.asarray(s.var[15:21]), np.asarray(s.var[21:26])
    G = np.asarray(gj.optimize.improvement.grasp_state(HAND, CYL, P0).G)
    fb = f.reshape(5, 3)
    grad_g = np.zeros((15, 5))
    for j in range(5):
        grad_g[3 * j : 3 * j + 3, j] = (-2 * 0.8**2 * fb[j, 0], 2 * fb[j, 1], 2 * fb[j, 2])
    grad_F = np.zeros(15)
    grad_F[0::3] = fb[:, 0] / np.linalg.norm(fb[:, 0])
    np.testing.assert_allclose(WEIGHTS[0] * grad_F + G.T @ lam + grad_g @ mult, 0.0, atol=1e-9)
    assert np.all(mult >= 0)
    np.testing.assert_allclose(float(s.var[-1]), float(z_and_f_jit(P0)[0]), rtol=1e-12)


def test_improve_lowers_z_with_both_step_rules_and_respects_the_stopping_rules():
    results = {m: gj.improve(HAND, CYL, P0, method=m, weights=WEIGHTS, max_iterations=25, min_fingertip_distance=0.015)
               for m in ("sign", "line_search")}
    for m, r in results.items():
        h = r.history
        assert r.iterations >= 1 and len(h["z"]) == r.iterations + 1
        assert h["z"].min() < h["z"][0] - 0.05, m
        assert h["inv_M"][-1] < h["inv_M"][0], m
        state = gj.optimize.improvement.grasp_state(HAND, CYL, r.p)
        assert bool(state.within_limits)  # the returned grasp satisfies the joint limits
        assert r.stop_reason in {"max iterations", "joint limit", "finger collision", "insignificant improvement",
                                 "insignificant predicted improvement", "no acceptable step (line search)",
                                 "no improvement of the re-solved z in 10 steps"}
    ls = results["line_search"].history["z"]
    assert np.all(np.diff(ls) < 0)  # the line search only accepts decreases
    sign = results["sign"].history
    assert np.all(sign["predicted_dz"][1:] < 0)  # Alg. 2 steps go downhill to first order
    assert np.allclose(sign["step"][1:], 1.0)  # every parameter moved by exactly ±ε_i


def test_improve_rejects_an_invalid_start():
    bad = P0.copy()
    bad[10:13] += 0.3  # wrist 30 cm away: the fingers cannot reach
    with pytest.raises(ValueError, match="^p0:"):
        gj.improve(HAND, CYL, bad, min_fingertip_distance=0.015)
    with pytest.raises(ValueError, match="^method:"):
        gj.improve(HAND, CYL, P0, method="newton")
