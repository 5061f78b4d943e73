"""graspjax.solvers.linalg (plain-JAX LU/QR/triangular solves) against NumPy's LAPACK and central
finite differences, and the sweep program free of LAPACK custom calls (the multi-device CPU
deadlock of jaxlib 0.10's batched LAPACK kernels; see the module docstring)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from graspjax.solvers import linalg as _linalg
from helpers import dot_precisions

# the plain-JAX versions (used where several CPU devices run at once), checked directly
L = type("Plain", (), {n: staticmethod(jax.jit(getattr(_linalg, f"plain_{n}"), static_argnames=static))
                       for n, static in (("lu_factor", ()), ("lu_solve", ("trans",)), ("qr", ()), ("slogdet", ()),
                                         ("solve", ()), ("solve_triangular", ("lower",)))})

jax.config.update("jax_enable_x64", True)

# tolerances, float64
_TOL_SOLVE = 1e-10  # rtol and atol of LU solves against LAPACK (random matrices up to 31 x 31)
_TOL_EXACT = 1e-12  # slogdet, triangular solves, |R| of QR against LAPACK
_TOL_QR = 1e-13  # Q R = M and Qᵀ Q = I
_RTOL_FD, _ATOL_FD = 1e-6, 1e-7  # derivatives against central differences (step 1e-6)
_FD_STEP = 1e-6
_RTOL_SPD, _ATOL_SPD = 1e-9, 1e-10  # spd_solve (Cholesky, unrolled) against LAPACK's LU
_RTOL_BATCH, _ATOL_BATCH = 1e-14, 1e-15  # vmapped spd_solve against the one-at-a-time program


def _rng(*key):
    """A generator of its own per test (and parameter), so that draws do not depend on test order."""
    return np.random.default_rng([7, *key])


@pytest.mark.parametrize("n", [1, 3, 6, 15, 31])
def test_solve_slogdet_match_lapack(n):
    rng = _rng(1, n)
    A = rng.normal(size=(n, n))
    b, B = rng.normal(size=n), rng.normal(size=(n, 3))
    np.testing.assert_allclose(L.solve(A, b), np.linalg.solve(A, b), rtol=_TOL_SOLVE, atol=_TOL_SOLVE)
    np.testing.assert_allclose(L.solve(A, B), np.linalg.solve(A, B), rtol=_TOL_SOLVE, atol=_TOL_SOLVE)
    np.testing.assert_allclose(L.lu_solve(L.lu_factor(A), b, trans=1), np.linalg.solve(A.T, b), rtol=_TOL_SOLVE, atol=_TOL_SOLVE)
    sign, logdet = L.slogdet(A)
    ref = np.linalg.slogdet(A)
    assert float(sign) == ref.sign
    np.testing.assert_allclose(logdet, ref.logabsdet, rtol=_TOL_EXACT, atol=_TOL_EXACT)
    T = np.triu(A) + n * np.eye(n)
    np.testing.assert_allclose(L.solve_triangular(T, B, lower=False), np.linalg.solve(T, B), rtol=_TOL_EXACT, atol=_TOL_EXACT)
    np.testing.assert_allclose(L.solve_triangular(T.T, B, lower=True), np.linalg.solve(T.T, B), rtol=_TOL_EXACT, atol=_TOL_EXACT)


def test_qr_and_singular():
    rng = _rng(2)
    M = rng.normal(size=(15, 6))
    Q, R = L.qr(M)
    np.testing.assert_allclose(Q @ R, M, atol=_TOL_QR)
    np.testing.assert_allclose(Q.T @ Q, np.eye(6), atol=_TOL_QR)
    np.testing.assert_allclose(np.abs(R), np.abs(np.linalg.qr(M)[1]), atol=_TOL_EXACT)
    assert np.allclose(R, np.triu(R))
    sign, logdet = L.slogdet(np.ones((3, 3)))
    assert float(sign) == 0.0 and float(logdet) == -np.inf
    assert not np.all(np.isfinite(L.solve(np.ones((3, 3)), np.ones(3))))
    with pytest.raises(ValueError, match="tall"):
        L.qr(np.ones((2, 3)))


def _fd_grad(f, X, eps=_FD_STEP):
    f = jax.jit(f)
    g = np.zeros_like(X)
    for idx in np.ndindex(X.shape):
        E = np.zeros_like(X)
        E[idx] = eps
        g[idx] = (f(X + E) - f(X - E)) / (2 * eps)
    return g


def test_derivatives_match_central_differences():
    rng = _rng(3)
    A = rng.normal(size=(5, 5)) + 3 * np.eye(5)
    b = rng.normal(size=5)
    f = lambda A_: jnp.sum(jnp.sin(L.solve(A_, b))) + L.slogdet(A_)[1]  # noqa: E731
    np.testing.assert_allclose(jax.jit(jax.grad(f))(A), _fd_grad(f, A), rtol=_RTOL_FD, atol=_ATOL_FD)
    fb = lambda b_: jnp.sum(L.solve(A, b_) ** 3)  # noqa: E731
    np.testing.assert_allclose(jax.grad(fb)(b), _fd_grad(fb, b), rtol=_RTOL_FD, atol=_ATOL_FD)
    M = rng.normal(size=(9, 4))
    fq = lambda M_: jnp.sum(jnp.sin(L.qr(M_)[1])) + jnp.sum(L.qr(M_)[0] ** 3)  # noqa: E731
    np.testing.assert_allclose(jax.jit(jax.grad(fq))(M), _fd_grad(fq, M), rtol=_RTOL_FD, atol=_ATOL_FD)
    T = np.triu(A)
    ft = lambda T_: jnp.sum(jnp.sin(L.solve_triangular(T_, b, lower=False)))  # noqa: E731
    np.testing.assert_allclose(np.triu(jax.grad(ft)(T)), np.triu(_fd_grad(ft, T)), rtol=_RTOL_FD, atol=_ATOL_FD)
    # forward mode too (the sweep's polish linearizes)
    d = rng.normal(size=A.shape)
    np.testing.assert_allclose(jax.jvp(f, (A,), (d,))[1], (f(A + _FD_STEP * d) - f(A - _FD_STEP * d)) / (2 * _FD_STEP), rtol=_RTOL_FD)


def test_jit_vmap_loop_agree():
    rng = _rng(4)
    As = rng.normal(size=(4, 6, 6)) + 2 * np.eye(6)
    bs = rng.normal(size=(4, 6))
    batched = jax.jit(jax.vmap(L.solve))(As, bs)
    loop = np.stack([np.asarray(L.solve(a, b)) for a, b in zip(As, bs)])
    np.testing.assert_array_equal(np.asarray(batched), loop)


def test_sweep_program_has_no_lapack_calls(monkeypatch):
    from graspjax.optimize import problem, solve, starts
    from graspjax.io.config import SweepConfig

    monkeypatch.setenv("GRASPJAX_PLAIN_LINALG", "1")  # as on a CPU with several devices

    cfg = SweepConfig().replace(problem={"non_penetration": False}, hand={"fingertip_radius": 0.0})
    prob = problem.build_problem(cfg)
    x0, _, _ = starts.initial_guesses(prob, cfg, 2, 0)
    st = solve.settings_from_config(cfg, False)
    text = jax.jit(lambda p, x: solve.solve_and_check(p, x, st)).lower(prob, jnp.asarray(x0)).as_text()
    assert "lapack" not in text.lower()
    monkeypatch.setenv("GRASPJAX_PLAIN_LINALG", "0")  # one CPU device: LAPACK, as before
    text = jax.jit(lambda p, x: solve.solve_and_check(p, x, st)).lower(prob, jnp.asarray(x0)).as_text()
    assert "lapack" in text.lower()


def test_float32_programs_use_full_precision_products():
    """On GPUs the default float32 product is TensorFloat-32 (1e-3 relative error), which left every
    float32 restart infeasible on an H200; the solver, the grasp terms and their gradients must ask
    for HIGHEST in every dot_general, also when traced inside a caller's jit/grad (checked here on
    the traced program, which the CPU can do)."""
    import graspjax
    from graspjax.optimize import formulations, problem, solve, starts
    from graspjax.io.config import SweepConfig

    highest = (jax.lax.Precision.HIGHEST, jax.lax.Precision.HIGHEST)
    cfg = SweepConfig().replace(problem={"non_penetration": False}, hand={"fingertip_radius": 0.0},
                                   objective={"manipulability": 0.1, "disturbance": 0.5})
    prob = problem.build_problem(cfg, dtype=jnp.float32)
    x0 = jnp.asarray(starts.initial_guesses(prob, cfg, 2, 0)[0], jnp.float32)
    st = solve.settings_from_config(cfg, False)
    programs = {
        "solver": jax.make_jaxpr(lambda p, x: solve.solve_and_check(p, x, st))(prob, x0),
        "grad of z": jax.make_jaxpr(jax.grad(lambda x: formulations.evaluate_grasp(prob, x).objective))(x0[0]),
        "grad of the GFO": jax.make_jaxpr(jax.grad(lambda G: graspjax.solve_gfo(G, prob.w_ext, prob.mu).F))(
            jnp.ones((6, 15), jnp.float32)),
    }
    for name, jpr in programs.items():
        precisions = dot_precisions(jpr.jaxpr)
        assert precisions, name
        assert all(p == highest for p in precisions), (name, set(precisions))


def test_spd_solve_matches_lapack_and_central_differences():
    rng = _rng(5)
    for n in (1, 12, 13):  # 12: the largest unrolled size; 13: past SMALL_SPD, the LU fallback
        P = rng.normal(size=(n, n))
        A = P @ P.T + 0.1 * np.eye(n)
        b, B = rng.normal(size=n), rng.normal(size=(n, 4))
        np.testing.assert_allclose(_linalg.spd_solve(A, b), np.linalg.solve(A, b), rtol=_RTOL_SPD, atol=_ATOL_SPD)
        np.testing.assert_allclose(_linalg.spd_solve(A, B), np.linalg.solve(A, B), rtol=_RTOL_SPD, atol=_ATOL_SPD)
    n = 6  # G Gᵀ's size
    P = rng.normal(size=(n, n))
    B = rng.normal(size=(n, 4))
    # derivatives through a symmetric A(P) = P Pᵀ + I and through B, both modes
    f = lambda P_, B_: jnp.sum(jnp.sin(_linalg.spd_solve(P_ @ P_.T + jnp.eye(n), B_)))  # noqa: E731
    np.testing.assert_allclose(jax.jit(jax.grad(f))(P, B), _fd_grad(lambda P_: f(P_, B), P), rtol=_RTOL_FD, atol=_ATOL_FD)
    np.testing.assert_allclose(jax.grad(f, 1)(P, B), _fd_grad(lambda B_: f(P, B_), B), rtol=_RTOL_FD, atol=_ATOL_FD)
    d = rng.normal(size=P.shape)
    np.testing.assert_allclose(jax.jvp(lambda P_: f(P_, B), (P,), (d,))[1],
                               (f(P + _FD_STEP * d, B) - f(P - _FD_STEP * d, B)) / (2 * _FD_STEP), rtol=_RTOL_FD)


def test_spd_solve_batched_and_indefinite():
    rng = _rng(6)
    P = rng.normal(size=(4, 6, 6))
    As = P @ np.swapaxes(P, 1, 2) + np.eye(6)
    Bs = rng.normal(size=(4, 6, 15))
    batched = jax.jit(jax.vmap(_linalg.spd_solve))(As, Bs)
    loop = np.stack([np.asarray(jax.jit(_linalg.spd_solve)(a, b)) for a, b in zip(As, Bs)])
    np.testing.assert_allclose(np.asarray(batched), loop, rtol=_RTOL_BATCH, atol=_ATOL_BATCH)
    np.testing.assert_allclose(batched, np.linalg.solve(As, Bs), rtol=_RTOL_SPD, atol=_ATOL_SPD)
    # not positive definite: NaN, not a wrong finite answer
    assert np.all(np.isnan(np.asarray(_linalg.spd_solve(-As[0], Bs[0]))))
