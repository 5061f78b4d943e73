"""The batched augmented-Lagrangian solver against SciPy's SLSQP on small nonlinear programs."""
import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.optimize import minimize

from graspjax.solvers.augmented_lagrangian import al_solve
from graspjax.solvers.al_types import ALSettings, ALStatus

SETTINGS = ALSettings(outer_iterations=10, inner_iterations=80, history=True)

_ATOL_X_SLSQP = 1e-6  # x against SciPy SLSQP (tol 1e-14), float64
_ATOL_X_SLSQP_F32 = 5e-5  # the same in float32
_KKT_RTOL = 1e-4  # stationarity residual relative to 1 + |∇z|
_INFEASIBLE_VIOLATION = 1e-3  # an infeasible problem's reported violation is at least this
_RTOL_SAME, _ATOL_SAME = 1e-9, 1e-10  # streamed lanes against one lane per start: x
_RTOL_HIST, _ATOL_HIST = 1e-6, 1e-9  # ... the objective history
_RTOL_MULT, _ATOL_MULT = 1e-6, 1e-8  # ... the multipliers
_RTOL_VMAP, _ATOL_VMAP = 1e-10, 1e-12  # one start alone against the same start in a batch
_RTOL_OPTAX, _ATOL_OPTAX = 1e-12, 1e-15  # the L-BFGS direction against optax's
_ATOL_POLISH_F32 = 1e-6  # float32 restoration polish on linear constraints
_ATOL_X_QUADRATIC_F32 = 1e-5  # float32 solve of a separable quadratic
_Z_ABOVE_OPTIMUM = 1e-5  # a handoff stops short of SLSQP's optimum by at most this (z from 0.09 to 72)
_Z_BELOW_OPTIMUM = 1e-12  # ... and is never below it (feasible)


def _rosenbrock(x, d):
    """Rosenbrock with x0 + x1 = d (equality), x0 + x1²/10 <= 0.8 (inequality), x1 >= 0 (bound)."""
    z = (1 - x[0]) ** 2 + 100 * (x[1] - x[0] ** 2) ** 2
    return z, jnp.stack([z, (1 - x[0]) ** 2]), jnp.stack([x[0] + x[1] - d]), jnp.stack([x[0] + 0.1 * x[1] ** 2 - 0.8])


LOWER = np.array([-np.inf, 0.0])


@jax.jit
def _solve(x0, d):
    return al_solve(_rosenbrock, x0, d, lower=jnp.asarray(LOWER), settings=SETTINGS)


def _slsqp(d, x0):
    res = minimize(lambda x: (1 - x[0]) ** 2 + 100 * (x[1] - x[0] ** 2) ** 2, x0, method="SLSQP", tol=1e-14,
                   constraints=[{"type": "eq", "fun": lambda x: x[0] + x[1] - d},
                                {"type": "ineq", "fun": lambda x: 0.8 - x[0] - 0.1 * x[1] ** 2}],
                   bounds=[(None, None), (0, None)], options={"maxiter": 500})
    assert res.success
    return res.x


@pytest.fixture(scope="module")
def batch():
    rng = np.random.default_rng(4)
    x0 = 0.5 + 0.2 * rng.normal(size=(6, 2))  # in the basin of the global minimum
    d = np.array([1.5, 1.5, 1.2, 0.8, 1.9, 1.0])  # 1.5 and 1.9: the inequality is active
    return x0, d, _solve(jnp.asarray(x0), jnp.asarray(d))


def test_matches_slsqp_on_every_lane(batch):
    x0, d, res = batch
    status = np.asarray(res.status)
    # every lane ends within the tolerance: CONVERGED, or MAX_ITERATIONS (feasible, not yet stationary);
    # INFEASIBLE or NAN on any lane fails
    assert np.all(ALStatus.ok(status)), [ALStatus.describe(c) for c in status]
    assert not np.any((status == ALStatus.INFEASIBLE) | (status == ALStatus.NAN))
    for i in range(len(d)):
        ref = _slsqp(d[i], [0.5, 0.5])
        np.testing.assert_allclose(np.asarray(res.x[i]), ref, atol=_ATOL_X_SLSQP)
        assert float(res.violation[i]) <= SETTINGS.tol


def test_inequality_multiplier_matches_kkt(batch):
    """At d = 1.9 the inequality is active: ∇z + λ ∇h + ν ∇g = 0 with ν > 0."""
    _, d, res = batch
    i = 4
    x = np.asarray(res.x[i])
    grad_z = np.array([-2 * (1 - x[0]) - 400 * x[0] * (x[1] - x[0] ** 2), 200 * (x[1] - x[0] ** 2)])
    lam, nu = float(res.eq_multipliers[i][0]), float(res.ineq_multipliers[i][0])
    assert nu > 0
    residual = grad_z + lam * np.array([1.0, 1.0]) + nu * np.array([1.0, 0.2 * x[1]])
    assert np.max(np.abs(residual)) < _KKT_RTOL * (1 + np.max(np.abs(grad_z)))


def test_vmap_equals_loop(batch):
    x0, d, res = batch
    for i in (0, 3):
        one = _solve(jnp.asarray(x0[i: i + 1]), jnp.asarray(d[i: i + 1]))
        np.testing.assert_allclose(np.asarray(one.x[0]), np.asarray(res.x[i]), rtol=_RTOL_VMAP, atol=_ATOL_VMAP)
        assert int(one.inner_iterations[0]) == int(res.inner_iterations[i])


def test_history_and_work_bound(batch):
    _, _, res = batch
    bound = SETTINGS.outer_iterations * SETTINGS.inner_iterations
    assert np.all(np.asarray(res.inner_iterations) <= bound)
    assert np.all(np.asarray(res.history.length) == np.asarray(res.inner_iterations))
    h = np.asarray(res.history.violation)
    n = int(res.history.length[0])
    assert h[0, n - 1] < h[0, 0]  # the violation went down
    assert res.history.components.shape == (6, bound, 2)


def test_nan_lane_does_not_poison_the_batch(batch):
    x0, d, res = batch
    bad = np.array(d)
    bad[2] = np.nan  # an impossible equality target in one lane
    out = _solve(jnp.asarray(x0), jnp.asarray(bad))
    status = np.asarray(out.status)
    assert status[2] == ALStatus.NAN
    keep = np.arange(6) != 2
    np.testing.assert_array_equal(np.asarray(out.x)[keep], np.asarray(res.x)[keep])
    assert np.all(np.isfinite(np.asarray(out.x)))  # the NaN lane keeps its last finite point


def test_infeasible_problem_is_reported():
    def fun(x, _):  # x0 + x1 = 3 and x0² + x1² <= 2 cannot both hold
        return jnp.sum(x**2), jnp.sum(x**2)[None], jnp.stack([x[0] + x[1] - 3.0]), jnp.stack([x[0] ** 2 + x[1] ** 2 - 2.0])

    res = jax.jit(lambda x: al_solve(fun, x, None, settings=ALSettings(outer_iterations=6, inner_iterations=30),
                                     batched_data=False))(jnp.zeros((2, 2)))
    assert np.all(np.asarray(res.status) == ALStatus.INFEASIBLE)
    assert np.all(np.asarray(res.violation) > _INFEASIBLE_VIOLATION)


def test_bad_shapes_raise():
    with pytest.raises(ValueError, match="lower"):
        al_solve(_rosenbrock, jnp.zeros((2, 2)), jnp.ones(2), lower=jnp.zeros(3))
    with pytest.raises(ValueError, match="x0"):
        al_solve(_rosenbrock, jnp.zeros(()), jnp.ones(2))


@functools.lru_cache(maxsize=None)
def _lanes_solver(lanes):
    st = SETTINGS._replace(lanes=lanes)
    return jax.jit(lambda x, d: al_solve(_rosenbrock, x, d, lower=jnp.asarray(LOWER), settings=st))


def _solve_lanes(x0, d, lanes):
    return _lanes_solver(lanes)(x0, d)


def _assert_same_solves(out, res):
    np.testing.assert_allclose(np.asarray(out.x), np.asarray(res.x), rtol=_RTOL_SAME, atol=_ATOL_SAME)
    for f in ("status", "inner_iterations", "outer_iterations"):
        np.testing.assert_array_equal(np.asarray(getattr(out, f)), np.asarray(getattr(res, f)), err_msg=f)
    np.testing.assert_array_equal(np.asarray(out.history.length), np.asarray(res.history.length))
    np.testing.assert_allclose(np.asarray(out.history.objective), np.asarray(res.history.objective), rtol=_RTOL_HIST, atol=_ATOL_HIST)
    np.testing.assert_allclose(np.asarray(out.eq_multipliers), np.asarray(res.eq_multipliers), rtol=_RTOL_MULT, atol=_ATOL_MULT)


def test_streamed_lanes_give_every_start_its_own_solve(batch):
    """settings.lanes < starts: a finished lane takes the next start. Every start gets the solve it
    gets in a lane of its own (the starts need different numbers of steps, so lanes are refilled at
    different ticks; 4 lanes for 6 starts leave lanes idle at the end)."""
    x0, d, res = batch
    assert len(set(np.asarray(res.inner_iterations).tolist())) > 1
    _assert_same_solves(_solve_lanes(jnp.asarray(x0), jnp.asarray(d), 4), res)


def test_streamed_lanes_keep_leading_axes_and_isolate_a_nan_start(batch):
    x0, d, res = batch
    out = _solve_lanes(jnp.asarray(x0).reshape(2, 3, 2), jnp.asarray(d).reshape(2, 3), 4)
    assert out.x.shape == (2, 3, 2) and out.status.shape == (2, 3)
    _assert_same_solves(jax.tree.map(lambda a: a.reshape((6,) + a.shape[2:]), out), res)
    bad = np.array(d)
    bad[1] = np.nan  # the NaN start finishes first; its lane takes start 4
    out = _solve_lanes(jnp.asarray(x0), jnp.asarray(bad), 4)
    assert int(out.status[1]) == ALStatus.NAN
    keep = np.arange(6) != 1
    np.testing.assert_allclose(np.asarray(out.x)[keep], np.asarray(res.x)[keep], rtol=_RTOL_SAME, atol=_ATOL_SAME)
    np.testing.assert_array_equal(np.asarray(out.status)[keep], np.asarray(res.status)[keep])


def test_streamed_lanes_with_shared_data_and_the_sweep_setting(batch):
    """The sweep's case: one problem shared by every lane (batched_data=False), [solver] lanes
    passed through to the solver. Starts 0 and 1 of the batch have d = 1.5; three starts
    through two lanes."""
    from graspjax import SweepConfig
    from graspjax.optimize.solve import settings_from_config

    assert settings_from_config(SweepConfig().replace(solver={"lanes": 3})).lanes == 3
    x0, d, res = batch
    pick = np.array([0, 1, 0])
    assert np.all(d[pick] == 1.5)
    out = jax.jit(lambda x: al_solve(_rosenbrock, x, jnp.asarray(1.5), lower=jnp.asarray(LOWER),
                                     settings=SETTINGS._replace(lanes=2), batched_data=False))(jnp.asarray(x0[pick]))
    _assert_same_solves(out, jax.tree.map(lambda a: a[pick], res))


def test_lanes_must_be_a_count():
    with pytest.raises(ValueError, match="lanes"):
        al_solve(_rosenbrock, jnp.zeros((2, 2)), jnp.ones(2), settings=ALSettings(lanes=-1))

    with pytest.raises(ValueError, match="memory"):
        al_solve(_rosenbrock, jnp.zeros((2, 2)), jnp.ones(2), settings=ALSettings(memory=0))


def test_lbfgs_direction_matches_optax():
    """The unrolled L-BFGS direction against optax's scale_by_lbfgs chain (the reference it replaces),
    along an L-BFGS run on a nonconvex function: the memory fills, wraps, and holds a pair of
    negative curvature; some directions are capped."""
    import optax

    from graspjax.solvers.lbfgs import _lbfgs_direction, _lbfgs_init

    n, memory, max_step = 7, 4, 0.3
    rng = np.random.default_rng(0)
    A = rng.normal(size=(n, n))
    H = jnp.asarray(A @ A.T + 0.1 * np.eye(n))
    f = lambda u: 0.01 * u @ H @ u + jnp.sum(jnp.cos(2.0 * u))  # noqa: E731  (nonconvex)
    grad = jax.grad(f)
    ref = optax.chain(optax.scale_by_lbfgs(memory_size=memory), optax.scale(-1.0), optax.clip_by_global_norm(max_step))
    u = jnp.asarray(0.3 * rng.normal(size=n))  # near the maximum of the cosines: negative curvature
    s_ref, s_new = ref.init(u), _lbfgs_init(u, memory)
    capped = negative = 0
    for k in range(12):
        g = grad(u)
        d_ref, s_ref = ref.update(g, s_ref, u)
        d_new, s_new = _lbfgs_direction(g, s_new, u, max_step)
        np.testing.assert_allclose(d_new, d_ref, rtol=_RTOL_OPTAX, atol=_ATOL_OPTAX, err_msg=f"step {k}")
        capped += bool(np.linalg.norm(d_ref) >= max_step * (1 - _RTOL_OPTAX))
        negative += bool(np.any(np.asarray(s_new.rho) < 0))
        u = u + (0.5 if k % 3 else 1.7) * d_ref  # steps off and beyond the direction's length
    assert capped > 0 and negative > 0


def _bfgs_reference(H, s, y, first_pair):
    """The textbook inverse update (Nocedal & Wright eq. 6.17) with explicit matrices, H0 = γ I
    (eq. 6.20) at the first pair."""
    rho = 1.0 / (y @ s)
    if first_pair:
        H = (s @ y) / (y @ y) * np.eye(len(s))
    V = np.eye(len(s)) - rho * np.outer(y, s)
    return V.T @ H @ V + rho * np.outer(s, s)


def test_bfgs_direction_is_the_textbook_update_and_satisfies_the_secant_equation():
    """Dense BFGS (``direction="bfgs"``) along a run on a nonconvex function against the textbook
    update in NumPy: the same H after every pair, pairs of negative curvature skipped, directions
    -H ∇ capped at max_step; and the secant equation H y = s for the pair just taken."""
    from graspjax.solvers.lbfgs import _bfgs_direction, _bfgs_init

    n, max_step = 6, 0.3
    rng = np.random.default_rng(1)
    A = rng.normal(size=(n, n))
    Q = jnp.asarray(A @ A.T + 0.1 * np.eye(n))
    f = lambda u: 0.01 * u @ Q @ u + jnp.sum(jnp.cos(2.0 * u))  # noqa: E731  (nonconvex)
    grad = jax.grad(f)
    u = jnp.asarray(0.3 * rng.normal(size=n))
    state, H_ref, pairs = _bfgs_init(u), None, 0
    u_prev = g_prev = None
    skipped = capped = 0
    for k in range(14):
        g = grad(u)
        d, state = _bfgs_direction(g, state, u, max_step)
        if k:
            s_, y_ = np.asarray(u - u_prev), np.asarray(g - g_prev)
            if s_ @ y_ > 1e-10 * np.linalg.norm(s_) * np.linalg.norm(y_):
                H_ref = _bfgs_reference(H_ref, s_, y_, pairs == 0)
                pairs += 1
                np.testing.assert_allclose(np.asarray(state.H) @ y_, s_, rtol=1e-10, atol=1e-13)
            else:
                skipped += 1
        assert int(state.pairs) == pairs
        if pairs:
            np.testing.assert_allclose(state.H, H_ref, rtol=1e-10, atol=1e-13, err_msg=f"step {k}")
            d_ref = -H_ref @ np.asarray(g)
        else:
            d_ref = -min(1.0, 1.0 / np.linalg.norm(g)) * np.asarray(g)
        if np.linalg.norm(d_ref) >= max_step:
            d_ref, capped = d_ref * max_step / np.linalg.norm(d_ref), capped + 1
        np.testing.assert_allclose(d, d_ref, rtol=1e-10, atol=1e-13, err_msg=f"step {k}")
        u_prev, g_prev = u, g
        u = u + (0.5 if k % 3 else 1.7) * d
    assert skipped > 0 and capped > 0 and pairs > n


def test_bfgs_inner_steps_match_slsqp_on_every_lane():
    """The solver with dense BFGS inner steps reaches SLSQP's optimum on the Rosenbrock batch."""
    settings = SETTINGS._replace(direction="bfgs")
    rng = np.random.default_rng(4)
    x0 = 0.5 + 0.2 * rng.normal(size=(6, 2))
    d = np.array([1.5, 1.5, 1.2, 0.8, 1.9, 1.0])
    res = jax.jit(lambda x, dd: al_solve(_rosenbrock, x, dd, lower=jnp.asarray(LOWER), settings=settings))(
        jnp.asarray(x0), jnp.asarray(d))
    assert np.all(ALStatus.ok(np.asarray(res.status)))
    for i in range(len(d)):
        np.testing.assert_allclose(np.asarray(res.x[i]), _slsqp(d[i], [0.5, 0.5]), atol=_ATOL_X_SLSQP)


def test_unknown_direction_is_rejected():
    with pytest.raises(ValueError, match="direction"):
        al_solve(_rosenbrock, jnp.zeros((1, 2)), jnp.ones((1,)), settings=SETTINGS._replace(direction="newton"))


def _creeping_solve(window: int, rtol: float):
    """min 1/(1 + x) from x = 0, no constraints (L = z): L-BFGS steps at the step cap and L keeps
    creeping down, by less and less, with a gradient that stays above gtol for ~10⁵ steps."""
    def fun(x, _):
        z = 1.0 / (1.0 + x[0])
        return z, z[None], jnp.zeros((0,)), jnp.zeros((0,))

    settings = ALSettings(outer_iterations=1, inner_iterations=200, history=True, polish_steps=0,
                          stall_window=window, stall_rtol=rtol)
    return jax.jit(lambda x0: al_solve(fun, x0, None, scale=jnp.array([10.0]), settings=settings,
                                       batched_data=False))(jnp.zeros((1, 1)))


def test_stall_window_stops_the_inner_solve_where_its_progress_says():
    """The window test stops at the first window boundary n (a multiple of the window, after the
    first full window) where L fell by at most rtol x max(1, |L|) since step n - window; the run up
    to there is the run without the test, step for step."""
    window, rtol = 25, 1e-3
    off, on = _creeping_solve(0, rtol), _creeping_solve(window, rtol)
    assert int(off.inner_iterations[0]) == 200 and int(off.status[0]) == ALStatus.MAX_ITERATIONS
    z = np.asarray(off.history.objective[0])  # z[i]: L after step i + 1
    assert np.all(np.diff(z) < 0)  # still descending at every step
    expected = next(n for n in range(2 * window, 201, window) if z[n - window - 1] - z[n - 1] <= rtol * max(1.0, abs(z[n - 1])))
    assert 2 * window < expected < 200  # the test neither fires at once nor never
    assert int(on.inner_iterations[0]) == expected
    assert int(on.status[0]) == ALStatus.CONVERGED
    np.testing.assert_array_equal(np.asarray(on.history.objective[0, :expected]), z[:expected])
    from graspjax import SweepConfig
    from graspjax.optimize.solve import settings_from_config

    st = settings_from_config(SweepConfig().replace(solver={"stall_window": 0, "stall_rtol": 1e-5}))
    assert (st.stall_window, st.stall_rtol) == (0, 1e-5)  # [solver] stall_window / stall_rtol reach the solver
    assert (ALSettings().stall_window, ALSettings().stall_rtol) == (SweepConfig().solver.stall_window,
                                                                  SweepConfig().solver.stall_rtol)
    with pytest.raises(ValueError, match="stall_window"):
        al_solve(_rosenbrock, jnp.zeros((2, 2)), jnp.ones(2), settings=ALSettings(stall_window=-1))


def test_float32_solve_matches_slsqp():
    """The solver in float32 (x0's dtype), with a tolerance float32 can meet: the same optima as
    SLSQP in float64 to float32 accuracy, every lane feasible, the arithmetic kept in float32."""
    rng = np.random.default_rng(4)
    x0 = 0.5 + 0.2 * rng.normal(size=(6, 2))
    d = np.array([1.5, 1.5, 1.2, 0.8, 1.9, 1.0])
    settings = ALSettings(outer_iterations=10, inner_iterations=80, tol=1e-5)
    res = jax.jit(lambda x, dd: al_solve(_rosenbrock, x, dd, lower=jnp.asarray(LOWER, jnp.float32), settings=settings))(
        jnp.asarray(x0, jnp.float32), jnp.asarray(d, jnp.float32))
    assert res.x.dtype == jnp.float32 and res.objective.dtype == jnp.float32
    assert np.all(ALStatus.ok(np.asarray(res.status)))
    assert np.all(np.asarray(res.violation) <= settings.tol)
    for i in range(len(d)):
        np.testing.assert_allclose(np.asarray(res.x[i], np.float64), _slsqp(d[i], [0.5, 0.5]), atol=_ATOL_X_SLSQP_F32)


def test_float32_restoration_polish_reaches_rounding_level():
    """The Gauss-Newton restoration in float32 on linear constraints of very different scale (row
    norms 100 and 1.4): its regularization δ must stay far below the small row's curvature, or
    each step only closes part of that row's residual (δ = 1e3 eps max diag(A Aᵀ) closed ~half)."""
    def fun(x, _):
        z = 0.01 * jnp.sum(x * x)
        return z, z[None], jnp.stack([100.0 * (x[0] - 0.3), x[0] + x[1] - 1.0]), jnp.zeros((0,), x.dtype)

    settings = ALSettings(outer_iterations=1, inner_iterations=1, polish_steps=4, tol=1e-5)
    x0 = jnp.asarray([[0.31, 0.6], [0.25, 0.8]], jnp.float32)
    res = jax.jit(lambda x: al_solve(fun, x, None, settings=settings, batched_data=False))(x0)
    assert res.x.dtype == jnp.float32
    np.testing.assert_allclose(np.asarray(res.x, np.float64), [[0.3, 0.7], [0.3, 0.7]], atol=_ATOL_POLISH_F32)
    assert np.all(np.asarray(res.violation) <= settings.tol)


def test_float32_start_with_float64_outputs_of_fun():
    """x64 on, a float32 start and a fun whose outputs are float64 (a constant ``jnp.zeros((0,))``
    for no constraints, a float64 weight): the solve runs in x0's dtype, to the optimum."""
    w = jnp.asarray([1.0, 2.0, 3.0], jnp.float64)

    def fun(x, _):
        z = jnp.sum(w * (x - 1.0) ** 2)
        return z, z[None], jnp.zeros((0,)), jnp.zeros((0,))

    res = al_solve(fun, jnp.zeros((2, 3), jnp.float32), settings=ALSettings(outer_iterations=2, inner_iterations=40),
                   batched_data=False)
    assert res.x.dtype == jnp.float32 and res.objective.dtype == jnp.float32
    assert np.all(np.asarray(res.status) == ALStatus.CONVERGED)
    np.testing.assert_allclose(np.asarray(res.x), 1.0, atol=_ATOL_X_QUADRATIC_F32)


def test_handoff_ends_the_outer_loop_early_and_the_polish_finishes(batch):
    """handoff_violation: an outer loop that would go on past a converged inner solve with the
    violation at most that value stops there instead, and the polish takes the point to tol. The
    run up to the stop is the run without it, step for step; the objective is SLSQP's optimum to
    within the cost of stopping early."""
    x0, d, ref = batch
    settings = SETTINGS._replace(handoff_violation=1e-3)
    res = jax.jit(lambda x, dd: al_solve(_rosenbrock, x, dd, lower=jnp.asarray(LOWER), settings=settings))(
        jnp.asarray(x0), jnp.asarray(d))
    outer, outer_ref = np.asarray(res.outer_iterations), np.asarray(ref.outer_iterations)
    assert np.all(outer <= outer_ref) and np.any(outer < outer_ref)
    assert np.all(np.asarray(res.status) == ALStatus.CONVERGED)
    assert np.all(np.asarray(res.violation) <= settings.tol)
    for i in range(len(d)):
        n = int(res.inner_iterations[i])
        assert n <= int(ref.inner_iterations[i])
        np.testing.assert_array_equal(np.asarray(res.history.objective[i, :n]), np.asarray(ref.history.objective[i, :n]))
        # feasible, so no lower than SLSQP's optimum; stopped short of the multipliers' convergence,
        # so above it by O(handoff) (here up to 4e-6, with z between 0.09 and 72)
        z_ref = float(_rosenbrock(jnp.asarray(_slsqp(d[i], [0.5, 0.5])), d[i])[0])
        assert z_ref - _Z_BELOW_OPTIMUM <= float(res.objective[i]) <= z_ref + _Z_ABOVE_OPTIMUM
    for bad in (-1e-3, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="handoff_violation"):
            al_solve(_rosenbrock, jnp.zeros((2, 2)), jnp.ones(2), settings=ALSettings(handoff_violation=bad))
    with pytest.raises(ValueError, match="handoff_violation.*polish_steps"):
        al_solve(_rosenbrock, jnp.zeros((2, 2)), jnp.ones(2), settings=ALSettings(handoff_violation=1e-3, polish_steps=0))
    from graspjax import SweepConfig
    from graspjax.optimize.solve import settings_from_config

    assert settings_from_config(SweepConfig().replace(solver={"handoff_violation": 1e-4})).handoff_violation == 1e-4
    assert ALSettings().handoff_violation == SweepConfig().solver.handoff_violation == 0.0
