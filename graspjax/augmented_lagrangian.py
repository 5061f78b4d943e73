"""A batched augmented-Lagrangian solver for smooth nonlinear programs (the grasp optimizer's engine).

Problem, per restart (one "lane")::

    minimize   z(x)
    subject to h(x) = 0,   g(x) <= 0,   lower <= x <= upper

The solver minimizes the Powell-Hestenes-Rockafellar augmented Lagrangian with per-constraint
multipliers and penalties (Nocedal & Wright, *Numerical Optimization*, §17.4; Birgin & Martínez,
*Practical Augmented Lagrangian Methods*, Alg. 4.1)::

    L(x; λ, ν, ρ) = z + Σ λ_k h_k + ½ Σ ρ_k h_k² + Σ (max(0, ν_j + ρ_j g_j)² - ν_j²) / (2 ρ_j)

by L-BFGS (optax's ``scale_by_lbfgs`` direction with a step cap, and an Armijo backtracking line
search whose trials evaluate L only; the accepted point is differentiated once) in the variables u = x / scale, then
updates λ ← λ + ρ h, ν ← max(0, ν + ρ g) and multiplies the penalty of every constraint whose
violation did not shrink by ``reduction`` by ``growth``. Finite box bounds become inequality
rows of the same Lagrangian.

Everything is fixed-shape and runs under ``jit`` + ``vmap`` over restarts (a leading batch
axis on x0 and on the problem data). The work is bounded: at most ``outer_iterations`` x
``inner_iterations`` L-BFGS steps per lane; a lane stops as soon as it has converged, and the
iteration counts are returned (under ``vmap`` a finished lane idles while the others run, so a
batch costs as much as its slowest lane, never more than the bound). A lane whose objective or
constraints turn non-finite is frozen at its last finite point with status ``NAN``; the other
lanes are unaffected.

The problem is given as one function ``fun(x, data) -> (z, components, h, g)`` so that the
objective and the constraints share their intermediate results (kinematics, grasp matrix);
``components`` is a small vector of objective terms kept in the history for plots.
"""

from __future__ import annotations

from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp

from graspjax import _linalg
from graspjax._linalg import full_precision
import optax

__all__ = ["ALSettings", "ALStatus", "ALResult", "ALHistory", "al_solve", "constraint_violation"]


class ALStatus:
    """Per-lane outcome of :func:`al_solve`."""

    CONVERGED = 0  # violation <= tol and the inner problem solved (gradient or progress test)
    INFEASIBLE = 1  # the work bound was reached with violation > tol
    MAX_ITERATIONS = 2  # feasible (violation <= tol) but not yet stationary when the bound hit
    NAN = 3  # the objective or constraints became non-finite; x is the last finite point

    names = ("converged", "infeasible", "max_iterations", "nan")


class ALSettings(NamedTuple):
    """Solver settings. Iteration counts are static (they fix shapes); the rest may be traced.

    Attributes:
      outer_iterations: multiplier/penalty updates (static).
      inner_iterations: L-BFGS steps per outer iteration (static).
      memory: L-BFGS memory (static).
      linesearch_steps: backtracking steps per L-BFGS step (static).
      tol: constraint tolerance on max(|h|, g⁺, bound violation) in the problem's units.
      gtol: inner stopping test on the ∞-norm of ∇_u L.
      ftol: inner stopping test on the relative decrease of L over one step.
      penalty: initial penalty ρ of every constraint.
      growth: penalty factor for constraints whose violation did not shrink enough.
      reduction: required violation ratio per outer iteration (0.25 is customary).
      max_penalty: penalty cap.
      history: record (z, components, violation) at every inner step (static).
      max_step: longest L-BFGS step, 2-norm in the scaled variables u (a trust region: longer
        search directions are shortened before the line search). It keeps a fresh L-BFGS memory after a penalty
        increase from jumping across the branch switches of IK into another basin.
      polish_steps: Gauss-Newton restoration steps after the last outer iteration (static):
        the least-norm correction -Aᵀ(AAᵀ + δI)⁻¹c onto the equalities and the active or
        violated inequalities (g > -active_tol or ν > 0), accepted only while the violation
        falls. It turns the AL's slowly vanishing last 1e-5 of violation into rounding error.
      active_tol: near-active threshold of the polish.
    """

    outer_iterations: int = 12
    inner_iterations: int = 60
    memory: int = 10
    linesearch_steps: int = 5
    tol: float = 1e-7
    gtol: float = 1e-9
    ftol: float = 1e-13
    penalty: float = 10.0
    growth: float = 10.0
    reduction: float = 0.25
    max_penalty: float = 1e9
    history: bool = False
    max_step: float = 0.25
    polish_steps: int = 4
    active_tol: float = 1e-6


class ALHistory(NamedTuple):
    """Per-inner-step trace of one lane (length outer x inner; entries past ``length`` repeat the last)."""

    objective: jax.Array  # (T,)
    components: jax.Array  # (T, k)
    violation: jax.Array  # (T,)
    length: jax.Array  # () int32, number of recorded steps


class ALResult(NamedTuple):
    """Result of :func:`al_solve` (leading batch axes as in x0).

    Attributes:
      x: (..., n) solution.
      objective: (...,) z(x).
      components: (..., k) objective terms at x.
      violation: (...,) max(|h|, g⁺, bound violation) at x.
      eq_multipliers: (..., m_eq) λ.
      ineq_multipliers: (..., m_in) ν (general inequalities only, bounds excluded).
      status: (...,) int32 :class:`ALStatus`.
      outer_iterations: (...,) int32 outer iterations run.
      inner_iterations: (...,) int32 L-BFGS steps run in total.
      history: :class:`ALHistory` or None.
    """

    x: jax.Array
    objective: jax.Array
    components: jax.Array
    violation: jax.Array
    eq_multipliers: jax.Array
    ineq_multipliers: jax.Array
    status: jax.Array
    outer_iterations: jax.Array
    inner_iterations: jax.Array
    history: ALHistory | None


def _bound_rows(x, lower, upper):
    """Bound constraints as rows g <= 0; infinite bounds give -1 (never active)."""
    lo = jnp.where(jnp.isfinite(lower), lower - x, -1.0)
    hi = jnp.where(jnp.isfinite(upper), x - upper, -1.0)
    return jnp.concatenate([lo, hi])


def constraint_violation(h, g):
    """max(|h|, max(g, 0)), 0 for empty constraint sets."""
    v = jnp.zeros((), jnp.result_type(h, g))
    if h.size:
        v = jnp.maximum(v, jnp.max(jnp.abs(h)))
    if g.size:
        v = jnp.maximum(v, jnp.max(g))
    return v


def _lane_solve(fun: Callable, settings: ALSettings, x0, data, lower, upper, scale):
    dtype = x0.dtype
    z0, comps0, h0, g0 = fun(x0, data)
    m_eq, m_in, n_comp = h0.shape[0], g0.shape[0] + 2 * x0.shape[0], comps0.shape[0]
    n_ineq_general = g0.shape[0]
    n_outer, n_inner = settings.outer_iterations, settings.inner_iterations
    T = n_outer * n_inner if settings.history else 1
    tol = jnp.asarray(settings.tol, dtype)
    finfo = jnp.finfo(dtype)

    def parts(u):
        x = u * scale
        z, comps, h, g = fun(x, data)
        return x, z, comps, h, jnp.concatenate([g, _bound_rows(x, lower, upper)])

    def lagrangian(u, lam, nu, rho_e, rho_i):
        x, z, comps, h, g = parts(u)
        shifted = jnp.maximum(0.0, nu + rho_i * g)
        L = z + jnp.sum(lam * h) + 0.5 * jnp.sum(rho_e * h * h) + jnp.sum((shifted * shifted - nu * nu) / (2.0 * rho_i))
        return L, (z, comps, constraint_violation(h, g))

    value_and_grad = jax.value_and_grad(lagrangian, has_aux=True)
    # the search direction: optax's L-BFGS, capped at max_step (2-norm in u), a trust region on
    # every step; the step length: the Armijo backtracking of optax.scale_by_backtracking_linesearch
    # (same rule and constants), written here so that a trial costs one forward evaluation of L and
    # only the accepted point is differentiated. optax's version linearizes L at every trial and,
    # under vmap, its lax.cond turns into a select that transposes every trial as well.
    direction = optax.chain(
        optax.scale_by_lbfgs(memory_size=settings.memory),
        optax.scale(-1.0),
        optax.clip_by_global_norm(settings.max_step),
    )
    slope_rtol, decrease_factor, increase_factor = 1e-4, 0.5, 1.5

    def line_search(u, d, L, grad, lr_prev, lam, nu, rho_e, rho_i):
        """Armijo backtracking from min(1.5 lr_prev, 1): at most linesearch_steps + 1 trials."""
        slope = jnp.sum(d * grad)  # elementwise: no reduced-precision dot on GPUs

        def decrease_error(lr, L_new):
            err = L_new - L - lr * slope_rtol * slope
            return jnp.maximum(jnp.where(jnp.isnan(err), jnp.inf, err), 0.0)

        def cond(c):
            _, err, k = c
            return ~(err <= 0.0) & (k <= settings.linesearch_steps)

        def body(c):
            lr, _, k = c
            lr = jnp.where(k > 0, decrease_factor * lr, lr)
            L_new = lagrangian(u + lr * d, lam, nu, rho_e, rho_i)[0]
            return lr, decrease_error(lr, L_new), k + 1

        lr0 = jnp.minimum(increase_factor * lr_prev, 1.0)
        lr, err, _ = jax.lax.while_loop(cond, body, (lr0, jnp.full_like(L, jnp.inf), jnp.zeros((), jnp.int32)))
        # every trial non-finite: no step, and the caller freezes the lane (status NAN)
        return jnp.where(jnp.isinf(err), 0.0, lr), jnp.isinf(err)

    class Outer(NamedTuple):
        u: jax.Array
        lam: jax.Array
        nu: jax.Array
        rho_e: jax.Array
        rho_i: jax.Array
        viol_e: jax.Array  # per-constraint violations after the last outer iteration
        viol_i: jax.Array
        k: jax.Array
        inner_total: jax.Array
        done: jax.Array
        bad: jax.Array
        stationary: jax.Array
        hist: ALHistory

    def inner(o: Outer):

        class Inner(NamedTuple):
            u: jax.Array
            state: optax.OptState
            lr: jax.Array  # the last accepted step length (the next search starts at 1.5x it)
            L: jax.Array
            g: jax.Array
            aux: tuple
            i: jax.Array
            converged: jax.Array
            bad: jax.Array
            hist: ALHistory

        (L0, aux0), grad0 = value_and_grad(o.u, o.lam, o.nu, o.rho_e, o.rho_i)

        def cond(s: Inner):
            return (s.i < n_inner) & ~s.converged & ~s.bad

        def body(s: Inner):
            d, state = direction.update(s.g, s.state, s.u)
            lr, failed = line_search(s.u, d, s.L, s.g, s.lr, o.lam, o.nu, o.rho_e, o.rho_i)
            u_new = s.u + lr * d
            (L_new, aux_new), g_new = value_and_grad(u_new, o.lam, o.nu, o.rho_e, o.rho_i)
            finite = ~failed & jnp.isfinite(L_new) & jnp.all(jnp.isfinite(g_new)) & jnp.all(jnp.isfinite(u_new))
            small_grad = jnp.max(jnp.abs(g_new)) <= settings.gtol
            stalled = jnp.abs(s.L - L_new) <= settings.ftol * jnp.maximum(1.0, jnp.abs(L_new))
            keep = lambda new, old: jax.tree.map(lambda a, b: jnp.where(finite, a, b), new, old)  # noqa: E731
            aux_new = keep(aux_new, s.aux)
            hist = s.hist
            if settings.history:
                idx = jnp.minimum(o.inner_total + s.i, T - 1)
                z_r, c_r, v_r = aux_new
                hist = ALHistory(hist.objective.at[idx].set(z_r), hist.components.at[idx].set(c_r),
                                 hist.violation.at[idx].set(v_r), idx + 1)
            return Inner(keep(u_new, s.u), keep(state, s.state), jnp.where(finite, lr, s.lr),
                         jnp.where(finite, L_new, s.L), keep(g_new, s.g), aux_new, s.i + 1,
                         finite & (small_grad | stalled), ~finite, hist)

        s0 = Inner(o.u, direction.init(o.u), jnp.ones((), dtype), L0, grad0, aux0, jnp.zeros((), jnp.int32),
                   jnp.max(jnp.abs(grad0)) <= settings.gtol, ~jnp.isfinite(L0), o.hist)
        s = jax.lax.while_loop(cond, body, s0)
        return s

    def outer_cond(o: Outer):
        return (o.k < n_outer) & ~o.done & ~o.bad

    def outer_body(o: Outer):
        s = inner(o)
        _, _, _, h, g = parts(s.u)
        viol = constraint_violation(h, g)
        lam = o.lam + o.rho_e * h
        nu = jnp.maximum(0.0, o.nu + o.rho_i * g)
        lam = jnp.clip(lam, -1e12, 1e12)
        nu = jnp.minimum(nu, 1e12)
        viol_e = jnp.abs(h)
        viol_i = jnp.abs(jnp.maximum(g, -o.nu / o.rho_i))  # the PHR complementarity measure
        grow_e = (viol_e > tol) & (viol_e > settings.reduction * o.viol_e)
        grow_i = (viol_i > tol) & (viol_i > settings.reduction * o.viol_i)
        rho_e = jnp.where(grow_e, jnp.minimum(o.rho_e * settings.growth, settings.max_penalty), o.rho_e)
        rho_i = jnp.where(grow_i, jnp.minimum(o.rho_i * settings.growth, settings.max_penalty), o.rho_i)
        step = jnp.max(jnp.abs(s.u - o.u))
        converged = (viol <= tol) & (s.converged | (step <= 1e3 * finfo.eps * (1.0 + jnp.max(jnp.abs(s.u)))))
        return Outer(s.u, lam, nu, rho_e, rho_i, viol_e, viol_i, o.k + 1, o.inner_total + s.i, converged,
                     s.bad, s.converged, s.hist)

    u0 = x0 / scale
    hist0 = ALHistory(jnp.full((T,), z0), jnp.broadcast_to(comps0, (T, n_comp)), jnp.zeros((T,), dtype),
                      jnp.zeros((), jnp.int32))
    big = jnp.full((m_eq,), finfo.max, dtype), jnp.full((m_in,), finfo.max, dtype)
    o0 = Outer(u0, jnp.zeros((m_eq,), dtype), jnp.zeros((m_in,), dtype), jnp.full((m_eq,), settings.penalty, dtype),
               jnp.full((m_in,), settings.penalty, dtype), big[0], big[1], jnp.zeros((), jnp.int32),
               jnp.zeros((), jnp.int32), jnp.zeros((), bool), ~jnp.isfinite(z0), jnp.zeros((), bool), hist0)
    o = jax.lax.while_loop(outer_cond, outer_body, o0)

    def all_constraints(u):
        _, _, _, h, g = parts(u)
        return jnp.concatenate([h, g])

    def polish_body(_, carry):
        # one linearization per step (primal and tangents in one trace); a step is kept only if
        # the next linearization point shows a smaller violation, so the best iterate is returned
        u, u_best, viol_best, stop = carry
        c, tangent = jax.linearize(all_constraints, u)
        viol = constraint_violation(c[:m_eq], c[m_eq:])
        better = jnp.isfinite(viol) & (viol < viol_best)
        u_best, viol_best = jnp.where(better, u, u_best), jnp.where(better, viol, viol_best)
        stop = stop | ~better
        gpart = c[m_eq:]
        active = jnp.concatenate([jnp.ones((m_eq,), bool), (gpart > -settings.active_tol) | (o.nu > 0)])
        # the Jacobian column by column (one traced JVP in a scan): jax.jacfwd's n-wide tangent
        # batch through the clearance searches costs much more XLA compile time
        A = jax.lax.map(tangent, jnp.eye(u.shape[0], dtype=dtype)).T
        A = jnp.where(active[:, None], A, 0.0)
        r = jnp.where(active, c, 0.0)
        AAt = A @ A.T
        delta = jnp.maximum(1e3 * finfo.eps * jnp.max(jnp.abs(jnp.diagonal(AAt))), finfo.tiny)
        M = AAt + delta * jnp.eye(AAt.shape[0], dtype=dtype) + jnp.diag(jnp.where(active, 0.0, 1.0))
        u_new = u - A.T @ _linalg.solve(M, r)
        u_next = jnp.where(stop | ~jnp.all(jnp.isfinite(u_new)), u, u_new)
        return (u_next, u_best, viol_best, stop)

    u_final = o.u
    if settings.polish_steps > 0 and (m_eq + m_in) > 0:
        inf = jnp.asarray(jnp.inf, dtype)
        # polish_steps + 1 linearizations: the last only evaluates the last step
        carry = (o.u, o.u, inf, o.bad)
        u_final = jax.lax.fori_loop(0, settings.polish_steps + 1, polish_body, carry)[1]
    x, z, comps, h, g = parts(u_final)
    viol = constraint_violation(h, g)
    finite = jnp.isfinite(z) & jnp.isfinite(viol) & ~o.bad
    # converged: feasible and the inner problem stationary (or stalled) at the last outer iteration
    stationary = o.done | o.stationary
    status = jnp.where(~finite, ALStatus.NAN,
                       jnp.where(viol > tol, ALStatus.INFEASIBLE,
                                 jnp.where(stationary, ALStatus.CONVERGED, ALStatus.MAX_ITERATIONS))).astype(jnp.int32)
    hist = None
    if settings.history:
        last = jnp.maximum(o.hist.length - 1, 0)
        idx = jnp.arange(T)
        fill = idx >= o.hist.length
        hist = ALHistory(jnp.where(fill, o.hist.objective[last], o.hist.objective),
                         jnp.where(fill[:, None], o.hist.components[last], o.hist.components),
                         jnp.where(fill, o.hist.violation[last], o.hist.violation), o.hist.length)
    return ALResult(x, z, comps, viol, o.lam, o.nu[:n_ineq_general], status, o.k, o.inner_total, hist)


@full_precision
def al_solve(fun: Callable, x0, data=None, *, lower=None, upper=None, scale=None, settings: ALSettings = ALSettings(),
             batched_data: bool = True):
    """Solve min z(x) s.t. h(x) = 0, g(x) <= 0, lower <= x <= upper for a batch of starts.

    Args:
      fun: ``fun(x, data) -> (z (), components (k,), h (m_eq,), g (m_in,))`` for one lane.
      x0: (..., n) starting points (any leading batch axes).
      data: pytree of problem data passed to ``fun`` (hand, object, weights...). With
        ``batched_data`` its leaves carry the same leading batch axes as x0 (one problem per
        lane); otherwise it is shared by every lane.
      lower, upper: (n,) bounds (±inf for none); default unbounded.
      scale: (n,) typical magnitudes of the variables (L-BFGS works on x / scale).
      settings: :class:`ALSettings`.
      batched_data: whether ``data`` is batched like x0.
    Returns:
      :class:`ALResult`.
    """
    x0 = jnp.asarray(x0)
    if x0.ndim < 1:
        raise ValueError(f"x0: expected shape (..., n), got {x0.shape}")
    n = x0.shape[-1]
    dtype = x0.dtype if jnp.issubdtype(x0.dtype, jnp.floating) else jnp.float32
    x0 = x0.astype(dtype)
    inf = jnp.full((n,), jnp.inf, dtype)
    lower = -inf if lower is None else jnp.asarray(lower, dtype)
    upper = inf if upper is None else jnp.asarray(upper, dtype)
    scale = jnp.ones((n,), dtype) if scale is None else jnp.asarray(scale, dtype)
    for name, v in (("lower", lower), ("upper", upper), ("scale", scale)):
        if v.shape != (n,):
            raise ValueError(f"{name}: expected shape ({n},), got {v.shape}")
    batch = x0.shape[:-1]
    solve = lambda x, d: _lane_solve(fun, settings, x, d, lower, upper, scale)  # noqa: E731
    for _ in batch:
        solve = jax.vmap(solve, in_axes=(0, 0 if batched_data else None))
    return solve(x0, data)
