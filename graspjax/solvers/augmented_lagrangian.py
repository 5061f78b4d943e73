"""A batched augmented-Lagrangian solver for smooth nonlinear programs (the grasp optimizer's engine).

Problem, per restart (one "lane")::

    minimize   z(x)
    subject to h(x) = 0,   g(x) <= 0,   lower <= x <= upper

The solver minimizes the Powell-Hestenes-Rockafellar augmented Lagrangian with per-constraint
multipliers and penalties (Nocedal & Wright, *Numerical Optimization*, §17.4; Birgin & Martínez,
*Practical Augmented Lagrangian Methods*, Alg. 4.1)::

    L(x; λ, ν, ρ) = z + Σ λ_k h_k + ½ Σ ρ_k h_k² + Σ (max(0, ν_j + ρ_j g_j)² - ν_j²) / (2 ρ_j)

by L-BFGS (the two-loop recursion of optax's ``scale_by_lbfgs``, unrolled, with a step cap, and
an Armijo line search that backtracks by safeguarded quadratic interpolation) in the variables
u = x / scale, until ∇L is small or L stalls (per step, or over a window of steps), then updates λ ← λ + ρ h, ν ← max(0, ν + ρ g) and multiplies the
penalty of every constraint whose violation did not shrink by ``reduction`` by ``growth``.
Finite box bounds become inequality rows of the same Lagrangian.

Everything is fixed-shape and runs under ``jit`` + ``vmap`` over restarts (a leading batch
axis on x0 and on the problem data). The work is bounded: at most ``outer_iterations`` x
``inner_iterations`` L-BFGS steps per lane; a lane stops as soon as it has converged, and the
iteration counts are returned. A lane is a state machine advanced one tick at a time, one
evaluation of L and ∇L per tick (a line-search trial, or the start of an inner solve at new
multipliers), so lanes at different outer iterations or line-search trials move together. Under
``vmap`` a finished lane idles while the others run, so a batch costs as much as its slowest
lane; with ``settings.lanes`` = B the starts stream through B lanes instead, a finished lane
taking the next start at once, and the cost follows the mean work per start. A lane whose
objective or constraints turn non-finite is frozen at its last finite point with status
``NAN``; the other lanes are unaffected.

The problem is given as one function ``fun(x, data) -> (z, components, h, g)`` so that the
objective and the constraints share their intermediate results (kinematics, grasp matrix);
``components`` is a small vector of objective terms kept in the history for plots.

Its types (status, settings, result) are in :mod:`graspjax.solvers.al_types`, the L-BFGS
direction in :mod:`graspjax.solvers.lbfgs`.
"""

from __future__ import annotations

import math
from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp

from graspjax.solvers import linalg as _linalg
from graspjax.solvers.al_types import DIRECTIONS, ALHistory, ALResult, ALSettings, ALStatus
from graspjax.solvers.lbfgs import _bfgs_direction, _bfgs_init, _lbfgs_direction, _lbfgs_init
from graspjax.solvers.linalg import full_precision

__all__ = ["al_solve", "constraint_violation"]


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


class _Lane(NamedTuple):
    """One lane's solver state between two ticks (one tick = one line-search trial, an accepted
    one being an L-BFGS step, or one restart of the inner solve at new multipliers).

    ``init`` marks the first tick of an outer iteration: it evaluates L and ∇L at u with the
    current multipliers (the inner solve's start) and takes no step."""

    u: jax.Array
    lam: jax.Array
    nu: jax.Array
    rho_e: jax.Array
    rho_i: jax.Array
    viol_e: jax.Array  # per-constraint violations after the last outer iteration
    viol_i: jax.Array
    k: jax.Array  # outer iterations finished
    inner_total: jax.Array  # L-BFGS steps taken in the finished outer iterations
    u_start: jax.Array  # u at the start of this outer iteration
    init: jax.Array
    qn: tuple  # the quasi-Newton memory (_LBFGSState, or _BFGSState for direction='bfgs')
    d: jax.Array  # the search direction from u
    lr: jax.Array  # the step length of the next trial (a search starts at min(3 x the last accepted, 1))
    trial: jax.Array  # trials rejected in this line search
    L: jax.Array
    L_window: jax.Array  # L at the last window boundary of this inner solve (+inf before the first)
    g: jax.Array
    aux: tuple  # (z, components, violation, h, g incl. bounds) at u
    i: jax.Array  # L-BFGS steps in this outer iteration
    converged: jax.Array  # the inner test (gradient or progress) held at the last step
    bad: jax.Array
    done: jax.Array  # the outer test held: feasible and stationary
    stationary: jax.Array  # the inner solve of the last outer iteration ended stationary
    hist: ALHistory


class _Final(NamedTuple):
    """What :func:`_LaneProgram.finish` needs of a finished lane (the record a streamed solve keeps)."""

    u: jax.Array
    lam: jax.Array
    nu: jax.Array
    k: jax.Array
    inner_total: jax.Array
    bad: jax.Array
    done: jax.Array
    stationary: jax.Array
    hist: ALHistory


class _LaneProgram(NamedTuple):
    start: Callable  # (x0) -> _Lane, no evaluation of fun
    tick: Callable  # (_Lane, data) -> _Lane
    finished: Callable  # (_Lane) -> no more ticks: done, bad, or outer_iterations reached
    finish: Callable  # (_Final, data) -> ALResult (polish, status)


def _final(s: _Lane) -> _Final:
    return _Final(*(getattr(s, f) for f in _Final._fields))


def _lane_program(fun: Callable, settings: ALSettings, x_like, data_like, lower, upper, scale) -> _LaneProgram:
    """The per-lane solver as a state machine: ``start`` a lane at x0, ``tick`` it until
    ``finished``, ``finish`` it. One tick is one evaluation of L and ∇L: a line-search trial
    (an accepted one is an L-BFGS step) or the start of an inner solve, so lanes at different outer
    iterations advance together under ``vmap`` and a finished lane can be refilled with a new
    start (:func:`al_solve` ``lanes``)."""
    dtype = x_like.dtype
    shapes = jax.eval_shape(fun, x_like, data_like)
    m_eq, n_ineq_general, n_comp = shapes[2].shape[0], shapes[3].shape[0], shapes[1].shape[0]
    n = x_like.shape[0]
    m_in = n_ineq_general + 2 * n
    n_outer, n_inner = settings.outer_iterations, settings.inner_iterations
    T = n_outer * n_inner if settings.history else 1
    if settings.direction not in DIRECTIONS:
        raise ValueError(f"settings.direction: expected one of {DIRECTIONS}, got {settings.direction!r}")
    qn_init, qn_direction = ((_lbfgs_init, _lbfgs_direction) if settings.direction == "lbfgs"
                             else (_bfgs_init, _bfgs_direction))
    tol = jnp.asarray(settings.tol, dtype)
    finfo = jnp.finfo(dtype)

    def parts(u, data):
        x = u * scale
        # in the solver's dtype: a fun that returns, say, a float64 constant for a float32 start
        # (x64 on) would otherwise change the loop carry's dtype
        z, comps, h, g = (jnp.asarray(v).astype(dtype) for v in fun(x, data))
        return x, z, comps, h, jnp.concatenate([g, _bound_rows(x, lower, upper)])

    def lagrangian(u, lam, nu, rho_e, rho_i, data):
        x, z, comps, h, g = parts(u, data)
        shifted = jnp.maximum(0.0, nu + rho_i * g)
        L = z + jnp.sum(lam * h) + 0.5 * jnp.sum(rho_e * h * h) + jnp.sum((shifted * shifted - nu * nu) / (2.0 * rho_i))
        return L, (z, comps, constraint_violation(h, g), h, g)

    value_and_grad = jax.value_and_grad(lagrangian, has_aux=True)
    # the search direction: L-BFGS (_lbfgs_direction), capped at max_step (2-norm in u), a trust
    # region on every step; the step length: Armijo's sufficient decrease (slope_rtol 1e-4), the
    # first trial at min(3 lr_prev, 1), a rejected trial lr followed by the minimizer of the
    # quadratic through L(0), L'(0) and L(lr), kept within [0.1, 0.5] lr (Nocedal & Wright
    # §3.5), up to linesearch_steps times, the last trial taken whatever its decrease unless it is
    # not finite. optax.scale_by_backtracking_linesearch's rule (from min(1.5 lr_prev, 1), halving)
    # cost more ticks for fewer feasible grasps (2-core AMD EPYC, float64, same starts; ticks and
    # feasible restarts, the rule before -> this one): 4a thesis' constraints, 256 starts 132 713 ->
    # 113 094 ticks, 246 -> 252 feasible; 4b 160 880 -> 144 865, 251 -> 254; with non-penetration,
    # 128 starts, 4a 149 022 -> 151 937 ticks, 46 -> 55 feasible; 4b 171 770 -> 166 439, 77 -> 85.
    # Interpolation alone took 4a to 119 687 ticks, a first trial at min(3 lr_prev, 1) alone to
    # 127 508. One trial per tick, each evaluating L and ∇L, so the accepted trial's gradient is
    # the next step's and a lane that backtracks costs ticks of its own: under vmap a line search in a while_loop ran every lane for as many trials as the
    # lane that needed most (on 4a, B = 16, a tick cost 70 µs per lane against 41 µs with a single
    # trial).
    slope_rtol, increase_factor = 1e-4, 3.0

    def start(x0) -> _Lane:
        u0 = (x0 / scale).astype(dtype)
        zero = jnp.zeros((), dtype)
        false = jnp.zeros((), bool)
        izero = jnp.zeros((), jnp.int32)
        aux0 = (zero, jnp.zeros((n_comp,), dtype), zero, jnp.zeros((m_eq,), dtype), jnp.zeros((m_in,), dtype))
        hist0 = ALHistory(jnp.zeros((T,), dtype), jnp.zeros((T, n_comp), dtype), jnp.zeros((T,), dtype), izero)
        return _Lane(u0, jnp.zeros((m_eq,), dtype), jnp.zeros((m_in,), dtype), jnp.full((m_eq,), settings.penalty, dtype),
                     jnp.full((m_in,), settings.penalty, dtype), jnp.full((m_eq,), finfo.max, dtype),
                     jnp.full((m_in,), finfo.max, dtype), izero, izero, u0, jnp.ones((), bool), qn_init(u0, settings.memory),
                     jnp.zeros_like(u0), jnp.ones((), dtype), izero, zero, jnp.full((), jnp.inf, dtype), jnp.zeros_like(u0),
                     aux0, izero, false, false, false, false, hist0)

    def finished(s: _Lane):
        return (s.k >= n_outer) | s.done | s.bad

    def outer_update(s: _Lane) -> _Lane:
        """The end of an outer iteration (its inner solve stopped): multipliers and penalties."""
        h, g = s.aux[3], s.aux[4]
        viol = constraint_violation(h, g)
        lam = jnp.clip(s.lam + s.rho_e * h, -1e12, 1e12)
        nu = jnp.minimum(jnp.maximum(0.0, s.nu + s.rho_i * g), 1e12)
        viol_e = jnp.abs(h)
        viol_i = jnp.abs(jnp.maximum(g, -s.nu / s.rho_i))  # the PHR complementarity measure
        grow_e = (viol_e > tol) & (viol_e > settings.reduction * s.viol_e)
        grow_i = (viol_i > tol) & (viol_i > settings.reduction * s.viol_i)
        rho_e = jnp.where(grow_e, jnp.minimum(s.rho_e * settings.growth, settings.max_penalty), s.rho_e)
        rho_i = jnp.where(grow_i, jnp.minimum(s.rho_i * settings.growth, settings.max_penalty), s.rho_i)
        step = jnp.max(jnp.abs(s.u - s.u_start))
        done_tol = tol if settings.polish_steps == 0 else jnp.maximum(tol, settings.handoff_violation)
        done = (viol <= done_tol) & (s.converged | (step <= 1e3 * finfo.eps * (1.0 + jnp.max(jnp.abs(s.u)))))
        s = s._replace(lam=lam, nu=nu, rho_e=rho_e, rho_i=rho_i, viol_e=viol_e, viol_i=viol_i, k=s.k + 1,
                       inner_total=s.inner_total + s.i, u_start=s.u, done=done, stationary=s.converged)
        return s._replace(init=~finished(s))

    def tick(s: _Lane, data) -> _Lane:
        mult = (s.lam, s.nu, s.rho_e, s.rho_i)
        # the one evaluation of this tick: at u to start an inner solve, else at the line search's trial
        p = jnp.where(s.init, s.u, s.u + s.lr * s.d)
        (L_p, aux_p), g_p = value_and_grad(p, *mult, data)
        select = lambda c, a, b: jax.tree.map(lambda x, y: jnp.where(c, x, y), a, b)  # noqa: E731
        # the direction from p, should p become the lane's point (an inner solve starts with a
        # cleared memory)
        qn_in = select(s.init, qn_init(s.u, settings.memory), s.qn)
        d_p, qn_p = qn_direction(g_p, qn_in, p, settings.max_step)
        one, izero = jnp.ones((), dtype), jnp.zeros((), jnp.int32)
        small_grad = jnp.max(jnp.abs(g_p)) <= settings.gtol
        # an inner solve's start (s.init): L and ∇L at u, no step
        start = s._replace(qn=qn_p, d=d_p, lr=one, trial=izero, L=L_p, L_window=jnp.full((), jnp.inf, dtype),
                           g=g_p, aux=aux_p, i=izero,
                           converged=small_grad,
                           bad=~jnp.isfinite(L_p) | ~jnp.all(jnp.isfinite(g_p)), init=jnp.zeros((), bool))
        # a trial: Armijo's sufficient decrease, or the last trial
        slope = jnp.sum(s.d * s.g)  # L'(0) along d; elementwise: no reduced-precision dot on GPUs
        err = L_p - s.L - s.lr * slope_rtol * slope
        err = jnp.maximum(jnp.where(jnp.isnan(err), jnp.inf, err), 0.0)
        last = s.trial >= settings.linesearch_steps
        accept = (err <= 0.0) | last
        # the next trial: the quadratic's minimizer, -L'(0) lr² / (2 (L(lr) - L(0) - L'(0) lr)),
        # within [0.1, 0.5] lr (halving where the quadratic has no minimum or L(lr) is not finite)
        curv = L_p - s.L - s.lr * slope
        ok = (curv > 0.0) & jnp.isfinite(curv)
        lr_q = -slope * s.lr * s.lr / (2.0 * jnp.where(ok, curv, 1.0))
        lr_next = jnp.clip(jnp.where(ok & jnp.isfinite(lr_q), lr_q, 0.5 * s.lr), 0.1 * s.lr, 0.5 * s.lr)
        backtrack = s._replace(lr=lr_next, trial=s.trial + 1)
        # an accepted trial is a step, unless it or every trial was non-finite: the lane is then
        # frozen at u (status NAN)
        finite = ~(last & jnp.isinf(err)) & jnp.isfinite(L_p) & jnp.all(jnp.isfinite(g_p)) & jnp.all(jnp.isfinite(p))
        stalled = jnp.abs(s.L - L_p) <= settings.ftol * jnp.maximum(1.0, jnp.abs(L_p))
        keep = lambda new, old: select(finite, new, old)  # noqa: E731
        L_kept = jnp.where(finite, L_p, s.L)
        L_window = s.L_window
        if settings.stall_window > 0:  # the progress of L over the last stall_window steps
            boundary = (s.i + 1) % settings.stall_window == 0
            stalled = stalled | (boundary & (s.L_window - L_kept <= settings.stall_rtol * jnp.maximum(1.0, jnp.abs(L_kept))))
            L_window = jnp.where(boundary, L_kept, s.L_window)
        aux_kept = keep(aux_p, s.aux)
        hist = s.hist
        if settings.history:
            idx = jnp.minimum(s.inner_total + s.i, T - 1)
            z_r, c_r, v_r = aux_kept[:3]
            hist = ALHistory(hist.objective.at[idx].set(z_r), hist.components.at[idx].set(c_r),
                             hist.violation.at[idx].set(v_r), idx + 1)
        stepped = s._replace(u=keep(p, s.u), qn=keep(qn_p, s.qn), d=keep(d_p, s.d),
                             lr=jnp.where(finite, jnp.minimum(increase_factor * s.lr, 1.0), s.lr), trial=izero,
                             L=L_kept, L_window=L_window, g=keep(g_p, s.g), aux=aux_kept, i=s.i + 1,
                             converged=finite & (small_grad | stalled), bad=~finite, hist=hist)
        if settings.history:  # a lane's very first evaluation fills the history until its first step
            first = s.init & (s.k == 0)
            start = start._replace(hist=ALHistory(
                jnp.where(first, jnp.full((T,), aux_p[0]), s.hist.objective),
                jnp.where(first, jnp.broadcast_to(aux_p[1], (T, n_comp)), s.hist.components),
                s.hist.violation, s.hist.length))
        new = select(s.init, start, select(accept, stepped, backtrack))
        inner_stop = (new.i >= n_inner) | new.converged | new.bad
        # no freeze of finished lanes here: a vmapped while_loop keeps them as they are, and a
        # streamed solve records a lane the tick it finishes
        return select(inner_stop, outer_update(new), new)

    def all_constraints(u, data):
        _, _, _, h, g = parts(u, data)
        return jnp.concatenate([h, g])

    def finish(s: _Final, data) -> ALResult:
        def polish_body(_, carry):
            # one linearization per step (primal and tangents in one trace); a step is kept only if
            # the next linearization point shows a smaller violation, so the best iterate is returned
            u, u_best, viol_best, stop = carry
            c, tangent = jax.linearize(lambda v: all_constraints(v, data), u)
            viol = constraint_violation(c[:m_eq], c[m_eq:])
            better = jnp.isfinite(viol) & (viol < viol_best)
            u_best, viol_best = jnp.where(better, u, u_best), jnp.where(better, viol, viol_best)
            stop = stop | ~better
            gpart = c[m_eq:]
            active = jnp.concatenate([jnp.ones((m_eq,), bool), (gpart > -settings.active_tol) | (s.nu > 0)])
            # the Jacobian column by column (one traced JVP in a scan): jax.jacfwd's n-wide tangent
            # batch through the clearance searches costs much more XLA compile time
            A = jax.lax.map(tangent, jnp.eye(u.shape[0], dtype=dtype)).T
            A = jnp.where(active[:, None], A, 0.0)
            r = jnp.where(active, c, 0.0)
            AAt = A @ A.T
            # δ: a rank guard, far below the curvature of any row that matters. 1e3 eps (the earlier
            # factor) halved each step along rows 100x smaller than the largest in float32: on 4a
            # (1024 starts, CPU) 856 of 925 solver-feasible float32 restarts passed the checks at
            # 1e-6 against 912 of 938 with 10 eps; 4b 930 -> 1001; float64 counts unchanged
            delta = jnp.maximum(1e1 * finfo.eps * jnp.max(jnp.abs(jnp.diagonal(AAt))), finfo.tiny)
            M = AAt + delta * jnp.eye(AAt.shape[0], dtype=dtype) + jnp.diag(jnp.where(active, 0.0, 1.0))
            u_new = u - A.T @ _linalg.solve(M, r)
            u_next = jnp.where(stop | ~jnp.all(jnp.isfinite(u_new)), u, u_new)
            return (u_next, u_best, viol_best, stop)

        u_final = s.u
        if settings.polish_steps > 0 and (m_eq + m_in) > 0:
            inf = jnp.asarray(jnp.inf, dtype)
            # polish_steps + 1 linearizations: the last only evaluates the last step
            u_final = jax.lax.fori_loop(0, settings.polish_steps + 1, polish_body, (s.u, s.u, inf, s.bad))[1]
        x, z, comps, h, g = parts(u_final, data)
        viol = constraint_violation(h, g)
        finite = jnp.isfinite(z) & jnp.isfinite(viol) & ~s.bad
        # converged: feasible and the inner problem stationary (or stalled) at the last outer iteration
        stationary = s.done | s.stationary
        status = jnp.where(~finite, ALStatus.NAN,
                           jnp.where(viol > tol, ALStatus.INFEASIBLE,
                                     jnp.where(stationary, ALStatus.CONVERGED, ALStatus.MAX_ITERATIONS))).astype(jnp.int32)
        hist = None
        if settings.history:
            last = jnp.maximum(s.hist.length - 1, 0)
            fill = jnp.arange(T) >= s.hist.length
            hist = ALHistory(jnp.where(fill, s.hist.objective[last], s.hist.objective),
                             jnp.where(fill[:, None], s.hist.components[last], s.hist.components),
                             jnp.where(fill, s.hist.violation[last], s.hist.violation), s.hist.length)
        return ALResult(x, z, comps, viol, s.lam, s.nu[:n_ineq_general], status, s.k, s.inner_total, hist)

    return _LaneProgram(start, tick, finished, finish)


def _lane_solve(fun: Callable, settings: ALSettings, x0, data, lower, upper, scale):
    prog = _lane_program(fun, settings, x0, data, lower, upper, scale)
    s = jax.lax.while_loop(lambda s: ~prog.finished(s), lambda s: prog.tick(s, data), prog.start(x0))
    return prog.finish(_final(s), data)


def _stream_solve(fun: Callable, settings: ALSettings, x0, data, lower, upper, scale, batched_data: bool):
    """Solve N starts (x0: (N, n)) with ``settings.lanes`` lanes: a lane that finishes is refilled
    with the next start at once, so a batch no longer waits for its slowest lane before taking new
    work; only the last starts leave lanes idle. Each start's arithmetic is the same as in a lane of
    its own (the same ticks in the same order), whichever lane runs it."""
    N = x0.shape[0]
    B = min(settings.lanes, N)
    one = (lambda a: a[0]) if batched_data else (lambda a: a)
    prog = _lane_program(fun, settings, x0[0], jax.tree.map(one, data), lower, upper, scale)
    lane_data = (lambda slot: jax.tree.map(lambda a: a[slot], data)) if batched_data else (lambda slot: data)
    start = jax.vmap(prog.start)
    tick = jax.vmap(prog.tick, in_axes=(0, 0 if batched_data else None))
    n_pad = -(-N // B) * B  # the record buffer is finished in B-lane blocks
    pad = lambda a: jnp.concatenate([a, jnp.repeat(a[-1:], n_pad - N, axis=0)])  # noqa: E731
    blocks = lambda a: a.reshape((n_pad // B, B) + a.shape[1:])  # noqa: E731
    buf0 = jax.vmap(lambda x: _final(prog.start(x)))(pad(x0))

    def where_lanes(mask, a, b):
        return jax.tree.map(lambda u, v: jnp.where(mask.reshape(mask.shape + (1,) * (u.ndim - 1)), u, v), a, b)

    def cond(c):
        return jnp.any(c[2])

    def body(c):
        lanes, slot, active, next_start, buf = c
        lanes = tick(lanes, lane_data(slot))
        fin = active & jax.vmap(prog.finished)(lanes)
        target = jnp.where(fin, slot, n_pad)  # out of range: dropped
        buf = jax.tree.map(lambda b, a: b.at[target].set(a, mode="drop"), buf, _final(lanes))
        new_slot = next_start + jnp.cumsum(fin.astype(jnp.int32)) - 1
        refill = fin & (new_slot < N)
        lanes = where_lanes(refill, start(x0[jnp.clip(new_slot, 0, N - 1)]), lanes)
        slot = jnp.where(refill, new_slot, slot)
        return lanes, slot, jnp.where(fin, refill, active), next_start + jnp.sum(fin, dtype=jnp.int32), buf

    slot0 = jnp.arange(B, dtype=jnp.int32)
    c0 = (start(x0[:B]), slot0, jnp.ones((B,), bool), jnp.asarray(B, jnp.int32), buf0)
    buf = jax.lax.while_loop(cond, body, c0)[4]
    buf_blocks = jax.tree.map(blocks, buf)
    if batched_data:
        data_blocks = jax.tree.map(lambda a: blocks(pad(a)), data)
        out = jax.lax.map(lambda fd: jax.vmap(prog.finish)(*fd), (buf_blocks, data_blocks))
    else:
        out = jax.lax.map(lambda f: jax.vmap(prog.finish, in_axes=(0, None))(f, data), buf_blocks)
    return jax.tree.map(lambda a: a.reshape((n_pad,) + a.shape[2:])[:N], out)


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
    for name, minimum in (("lanes", 0), ("memory", 1), ("stall_window", 0)):  # static counts: shapes and loop lengths
        v = getattr(settings, name)
        if not isinstance(v, int) or isinstance(v, bool) or v < minimum:
            raise ValueError(f"settings.{name}: expected an integer >= {minimum}, got {v!r}")
    hv = settings.handoff_violation
    if isinstance(hv, (int, float)) and not isinstance(hv, bool):  # a traced number is the caller's to check
        if not (math.isfinite(hv) and hv >= 0):
            raise ValueError(f"settings.handoff_violation: expected a finite number >= 0, got {hv!r}")
        if hv > 0 and settings.polish_steps == 0:
            raise ValueError("settings.handoff_violation: needs polish_steps > 0 (the polish takes a handed-off "
                             "point to tol)")
    n_starts = math.prod(batch)
    if batch and 0 < settings.lanes < n_starts:
        flat = lambda a: a.reshape((n_starts,) + a.shape[len(batch):])  # noqa: E731
        out = _stream_solve(fun, settings, flat(x0), jax.tree.map(flat, data) if batched_data else data,
                            lower, upper, scale, batched_data)
        return jax.tree.map(lambda a: a.reshape(batch + a.shape[1:]), out)
    solve = lambda x, d: _lane_solve(fun, settings, x, d, lower, upper, scale)  # noqa: E731
    for _ in batch:
        solve = jax.vmap(solve, in_axes=(0, 0 if batched_data else None))
    return solve(x0, data)
