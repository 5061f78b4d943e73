"""The batched solve of a grasp problem and its compiled, cached program.

:func:`solve_grasps` runs the augmented-Lagrangian solver (:func:`graspjax.solvers.augmented_lagrangian.al_solve`) from every
start and evaluates the final grasps; :func:`compiled_solver` returns the compiled solve-and-check
program of a problem structure, settings and batch shape, the one the sweep runs per chunk. The
compiled programs are kept in a bounded cache keyed by everything that fixes the program (the
problem's structure and array shapes, the static settings of :class:`graspjax.ALSettings`, the
batch's shape, dtype and devices), not by the traced numbers, so that sweeps differing only in
tolerances or penalties share one compilation.
"""

from __future__ import annotations

import collections
import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp

from graspjax.grasp.contacts import grasp_matrix
from graspjax.grasp.forces import GFOStatus, solve_gfo
from graspjax.grasp.metrics import force_norm
from graspjax.io.config import SweepConfig, initial_penalty
from graspjax.optimize.checks import GraspChecks, check_grasps
from graspjax.optimize.formulations import al_objective, evaluate_grasp
from graspjax.optimize.problem import (
    GraspEvaluation,
    GraspProblem,
    variable_bounds_and_scale,
)
from graspjax.solvers import linalg as _linalg
from graspjax.solvers import socp as _socp
from graspjax.solvers.augmented_lagrangian import al_solve
from graspjax.solvers.al_types import ALResult, ALSettings

__all__ = ["settings_from_config", "solve_grasps", "compiled_solver", "solve_and_check", "optimal_forces",
           "kkt_residual", "GraspForces", "KKTResidual", "ChunkOutput", "float64", "trace_count"]

COMPILED_CACHE_SIZE = 32  # compiled solver programs kept per process (least recently used dropped)
_COMPILED: collections.OrderedDict = collections.OrderedDict()


def settings_from_config(cfg: SweepConfig, history: bool = True) -> ALSettings:
    """The :class:`ALSettings` of a configuration's ``[solver]`` table (history switch aside)."""
    s = cfg.solver
    return ALSettings(outer_iterations=s.outer_iterations, inner_iterations=s.inner_iterations, tol=s.tol,
                      penalty=initial_penalty(cfg), growth=s.growth, history=history, lanes=s.lanes,
                      stall_window=s.stall_window, stall_rtol=s.stall_rtol, polish_steps=s.polish_steps,
                      handoff_violation=s.handoff_violation, direction=s.direction)


def solve_grasps(prob: GraspProblem, x0, settings: ALSettings = ALSettings()) -> tuple[ALResult, GraspEvaluation]:
    """Run the augmented-Lagrangian solver from every row of x0 and evaluate the final grasps.

    Jittable (in ``settings`` the counts and switches are static, the numbers may be traced);
    batched over the leading axis of x0. Returns the solver's :class:`ALResult` and the batched
    :class:`GraspEvaluation` of its solutions.
    """
    lower, upper, scale = variable_bounds_and_scale(prob)
    res = al_solve(al_objective, x0, prob, lower=lower, upper=upper, scale=scale, settings=settings,
                   batched_data=False)
    ev = jax.vmap(lambda x: evaluate_grasp(prob, x))(res.x)
    return res, ev


class GraspForces(NamedTuple):
    """The forces a grasp is reported with: the exact-cone GFO optimum at its contacts.

    Attributes:
      f: (..., nc, 3) contact-frame forces: the GFO optimum (:func:`graspjax.solve_gfo`) at the
        returned contacts where ``resolved``, else the solver's own forces.
      F: (...,) [N] F of ``f``; F_push: (...,) [N] the largest optimal F over the disturbance
        wrenches (0 without disturbances).
      status: (...,) :class:`graspjax.GFOStatus` of the weight's GFO (the worst over the pushes'
        where they fail); CONVERGED where not re-solved.
      unresisted: (...,) int: how many of the physics test's six pushes (``prob.test_pushes``) no
        forces in the exact cones at the contacts resist (the GFO of that push fails); 0 for a grasp
        whose contacts can hold the object against every test push.
      F_worst_push: (...,) [N] the largest optimal F over the six test pushes (inf where one is
        unresisted): the grip the internal squeeze of the physics test commands scales with it.

    The synergistic hand ("synergy") is not re-solved: its forces are confined to its synergy
    force model (eq. 5.5), so the unrestricted GFO optimum is not something it can apply; its F is
    the solver's, an upper bound of that model's optimum at the contacts.
    """

    f: jax.Array
    F: jax.Array
    F_push: jax.Array
    status: jax.Array
    unresisted: jax.Array
    F_worst_push: jax.Array


def _push_verdict(push):
    """(unresisted, F_worst_push) from the six test pushes' GFO results (leading axes kept)."""
    ok = GFOStatus.ok(push.status)
    F_worst = jnp.where(jnp.all(ok, axis=-1), jnp.max(jnp.where(ok, push.F, 0.0), axis=-1), jnp.inf)
    return jnp.sum(~ok, axis=-1).astype(jnp.int32), F_worst


def push_resistance(prob: GraspProblem, p_world_contact, R_world_contact):
    """(unresisted, F_worst_push) of one grasp's contacts against the physics test's six pushes
    (:class:`GraspForces`): the exact-cone GFO (:func:`graspjax.solve_gfo`) of each push."""
    G = grasp_matrix(p_world_contact, None, prob.obj.position, frames=R_world_contact)
    return _push_verdict(jax.vmap(lambda w: solve_gfo(G, w, prob.mu))(prob.test_pushes))


class KKTResidual(NamedTuple):
    """The first-order optimality test of the solver's point (per lane).

    Attributes:
      stationarity: (...,) ‖u - Π(u - ∇_u L)‖∞ / max(1, ‖∇_u z‖∞), the projected gradient of the
        Lagrangian L = z + λᵀh + νᵀg at the returned multipliers, in the solver's scaled variables
        u = x / scale (bounds by projection), relative to the objective's gradient.
      complementarity: (...,) max |ν_i g_i| and the largest negative multiplier (scaled units).
    """

    stationarity: jax.Array
    complementarity: jax.Array


class ChunkOutput(NamedTuple):
    """What the compiled program of one chunk returns (:func:`solve_and_check`)."""

    result: ALResult  # the solver's
    grasps: GraspEvaluation  # the grasps at the solver's points, with the solver's forces
    checks: GraspChecks  # the independent checks with the reported (GFO) forces
    forces: GraspForces  # the reported forces
    kkt: KKTResidual


def optimal_forces(prob: GraspProblem, ev: GraspEvaluation) -> GraspForces:
    """The exact-cone GFO at the contacts of batched grasps (:class:`GraspForces`).

    Every wrench a grasp is solved for -- the external wrench (not for "synergy", whose forces are
    the solver's), the objective's disturbances and the six test pushes -- goes through one
    vmapped :func:`graspjax.solve_gfo`: one interior-point program in the compiled sweep instead
    of one per kind of wrench (each costs ~8 s of XLA compilation on a 2-core CPU)."""
    nc = prob.hand.n_fingers
    main = prob.formulation != "synergy"
    k = prob.n_disturbances
    W = jnp.concatenate(([prob.w_ext[None]] if main else []) + ([prob.disturbances] if k else [])
                        + [prob.test_pushes])  # (n_w, 6), static layout

    def one(p_c, R_c):
        G = grasp_matrix(p_c, None, prob.obj.position, frames=R_c)
        return jax.vmap(lambda w: solve_gfo(G, w, prob.mu))(W)

    sol = jax.vmap(one)(ev.p_world_contact, ev.R_world_contact)  # fields (B, n_w, ...)
    n_test = prob.test_pushes.shape[0]  # the last rows of W
    unresisted, F_worst_push = _push_verdict(jax.tree.map(lambda v: v[:, -n_test:], sol))
    if not main:
        f = ev.f
        F = force_norm(f.reshape(f.shape[:-2] + (-1,)))
        return GraspForces(f, F, ev.components[..., 3], jnp.zeros(F.shape, jnp.int32), unresisted, F_worst_push)
    status = sol.status[:, 0]
    F_push = jnp.zeros_like(sol.F[:, 0])
    if k:
        push_status = sol.status[:, 1 : 1 + k]
        F_push = jnp.max(sol.F[:, 1 : 1 + k], axis=1)
        bad = ~GFOStatus.ok(push_status)
        status = jnp.where(GFOStatus.ok(status) & jnp.any(bad, axis=1),
                           jnp.max(jnp.where(bad, push_status, 0), axis=1), status)
    return GraspForces(sol.f[:, 0].reshape(-1, nc, 3), sol.F[:, 0], F_push, status, unresisted, F_worst_push)


def kkt_residual(prob: GraspProblem, x, eq_multipliers, ineq_multipliers) -> KKTResidual:
    """The KKT test of one solver point x at its multipliers (:class:`KKTResidual`; no batch axes)."""
    lower, upper, scale = variable_bounds_and_scale(prob)

    def lagrangian(x_):
        z, _, h, g = al_objective(x_, prob)
        return z + jnp.sum(eq_multipliers * h) + jnp.sum(ineq_multipliers * g), (z, g)

    (_, (z, g)), grad_x = jax.value_and_grad(lagrangian, has_aux=True)(x)
    grad_z = jax.grad(lambda x_: al_objective(x_, prob)[0])(x)
    u = x / scale
    grad_u = grad_x * scale
    r = u - jnp.clip(u - grad_u, lower / scale, upper / scale)
    stationarity = jnp.max(jnp.abs(r)) / jnp.maximum(1.0, jnp.max(jnp.abs(grad_z * scale)))
    complementarity = jnp.maximum(jnp.max(jnp.abs(ineq_multipliers * g), initial=0.0),
                                  jnp.max(-ineq_multipliers, initial=0.0))
    return KKTResidual(stationarity, complementarity)


def solve_and_check(prob: GraspProblem, x0, settings: ALSettings) -> ChunkOutput:
    """One chunk's program (jittable): solve from every start, evaluate the grasps, re-solve their
    forces by the exact-cone GFO at their contacts, check them independently with those forces,
    and measure the KKT residual of the solver's points."""
    res, ev = solve_grasps(prob, x0, settings)
    forces = optimal_forces(prob, ev)
    checks = check_grasps(prob, ev.q, ev.wrist, ev.R_world_contact, forces.f)
    kkt = jax.vmap(lambda x, lam, nu: kkt_residual(prob, x, lam, nu))(res.x, res.eq_multipliers, res.ineq_multipliers)
    return ChunkOutput(res, ev, checks, forces, kkt)


_TRACES = [0]  # how many times the chunk program was traced in this process (trace_count)


def trace_count() -> int:
    """How many times this process traced the sweep's chunk program (:func:`solve_and_check`
    via :func:`compiled_program` or an SPMD step): a test that two sweeps share one compilation
    checks that the count grew by one (graspjax.optimize.objects)."""
    return _TRACES[0]


def _solve_packed(packed, x0, settings: ALSettings):
    _TRACES[0] += 1  # Python runs here only while JAX traces
    prob, numbers = packed
    return solve_and_check(prob, x0, settings._replace(**numbers))


def compiled_program(packed, static: ALSettings, x0):
    """The compiled program ``exe((prob, numbers), x0)`` for ``packed`` = (problem, traced numbers
    of :meth:`ALSettings.split`), from the bounded cache (compiled on a miss)."""
    key = (jax.tree.structure(packed), static, x0.shape, str(x0.dtype), tuple(sorted(d.id for d in x0.devices())),
           _linalg.use_plain(), _socp.NEWTON_SOLVE,  # both read when the program is traced
           tuple((a.shape, str(a.dtype)) for a in jax.tree.leaves(packed)))
    if key in _COMPILED:
        _COMPILED.move_to_end(key)
    else:
        _COMPILED[key] = jax.jit(functools.partial(_solve_packed, settings=static)).lower(packed, x0).compile()
        while len(_COMPILED) > COMPILED_CACHE_SIZE:
            _COMPILED.popitem(last=False)
    return _COMPILED[key]


def packed_program(static: ALSettings):
    """The uncompiled program ``fn((prob, numbers), x0)`` that :func:`compiled_program` compiles."""
    return functools.partial(_solve_packed, settings=static)


def compiled_solver(prob: GraspProblem, settings: ALSettings, x0):
    """``run(prob, x0) -> ChunkOutput``: the compiled solve-and-check
    program for this problem structure, settings and batch shape (cached: every sweep of the same
    formulation, switches and chunk size reuses one compilation, whatever its tolerances and
    penalties). ``x0`` fixes the batch shape, dtype and device.
    """
    static, numbers = settings.split(x0.dtype)
    exe = compiled_program((prob, numbers), static, x0)
    numbers = jax.device_put(numbers, next(iter(x0.devices())))  # once, not per call
    return lambda p, x: exe((p, numbers), x)


def float64(fn):
    """Run a host-level job in float64 whatever the caller's ``jax_enable_x64``: the solver's
    tolerances (1e-7 in 1 cm units) and the 1e-6 checks need it; in float32 every lane would end
    infeasible. Results are NumPy arrays, so nothing float64 leaks into the caller's JAX code."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with jax.enable_x64(True):
            return fn(*args, **kwargs)

    return wrapper
