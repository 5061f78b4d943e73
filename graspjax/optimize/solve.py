"""The batched solve of a grasp problem and its compiled, cached program.

:func:`solve_grasps` runs the augmented-Lagrangian solver (:func:`graspjax.al_solve`) from every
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

import jax

from graspjax.io.config import SweepConfig, initial_penalty
from graspjax.optimize.checks import GraspChecks, check_grasps
from graspjax.optimize.formulations import al_objective, evaluate_grasp
from graspjax.optimize.problem import (
    GraspEvaluation,
    GraspProblem,
    variable_bounds_and_scale,
)
from graspjax.solvers import linalg as _linalg
from graspjax.solvers.augmented_lagrangian import ALResult, ALSettings, al_solve

__all__ = ["settings_from_config", "solve_grasps", "compiled_solver", "solve_and_check", "float64"]

COMPILED_CACHE_SIZE = 32  # compiled solver programs kept per process (least recently used dropped)
_COMPILED: collections.OrderedDict = collections.OrderedDict()


def settings_from_config(cfg: SweepConfig, history: bool = True) -> ALSettings:
    """The :class:`ALSettings` of a configuration's ``[solver]`` table (history switch aside)."""
    s = cfg.solver
    return ALSettings(outer_iterations=s.outer_iterations, inner_iterations=s.inner_iterations, tol=s.tol,
                      penalty=initial_penalty(cfg), growth=s.growth, history=history, lanes=s.lanes,
                      stall_window=s.stall_window, stall_rtol=s.stall_rtol, polish_steps=s.polish_steps,
                      handoff_violation=s.handoff_violation)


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


def solve_and_check(prob: GraspProblem, x0, settings: ALSettings) -> tuple[ALResult, GraspEvaluation, GraspChecks]:
    """One chunk's program: solve from every start, evaluate and check the grasps (jittable)."""
    res, ev = solve_grasps(prob, x0, settings)
    checks = check_grasps(prob, ev.q, ev.wrist, ev.R_world_contact, ev.f)
    return res, ev, checks


def _solve_packed(packed, x0, settings: ALSettings):
    prob, numbers = packed
    return solve_and_check(prob, x0, settings._replace(**numbers))


def compiled_program(packed, static: ALSettings, x0):
    """The compiled program ``exe((prob, numbers), x0)`` for ``packed`` = (problem, traced numbers
    of :meth:`ALSettings.split`), from the bounded cache (compiled on a miss)."""
    key = (jax.tree.structure(packed), static, x0.shape, str(x0.dtype), tuple(sorted(d.id for d in x0.devices())),
           _linalg.use_plain(),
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
    """``run(prob, x0) -> (ALResult, GraspEvaluation, GraspChecks)``: the compiled solve-and-check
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
