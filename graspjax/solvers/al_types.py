"""The augmented-Lagrangian solver's types: its status codes, settings (static and traced fields)
and result (graspjax.solvers.augmented_lagrangian runs the solver)."""

from __future__ import annotations

import enum
from typing import NamedTuple

import jax
import numpy as np

from graspjax.status import Status


__all__ = ["ALStatus", "ALSettings", "ALHistory", "ALResult"]

class ALStatus(Status):
    """Per-lane outcome of :func:`al_solve`; ``ALStatus.ok`` = ended within the tolerance
    (CONVERGED or MAX_ITERATIONS)."""

    CONVERGED = 0, "violation <= tol and the inner problem solved (gradient or progress test)"
    INFEASIBLE = 1, "the work bound was reached with violation > tol"
    MAX_ITERATIONS = 2, "feasible (violation <= tol) but not yet stationary when the bound hit"
    NAN = 3, "the objective or constraints became non-finite; x is the last finite point"

    OK = enum.nonmember((0, 2))


DIRECTIONS = ("lbfgs", "bfgs")  # ALSettings.direction, [solver] direction


class ALSettings(NamedTuple):
    """Solver settings: the fields in ``TRACED`` are numbers that may be traced (tolerances,
    penalties, the trust radius), every other field is static (counts and switches fix shapes and
    loops). :meth:`split` separates the two, so that a compiled solver takes the numbers as
    arguments and one compilation serves every value of them.

    Attributes:
      outer_iterations: multiplier/penalty updates (static).
      inner_iterations: L-BFGS steps per outer iteration (static).
      memory: L-BFGS memory (static).
      direction: the inner solve's quasi-Newton direction (static): "lbfgs" (the default, the last
        ``memory`` curvature pairs) or "bfgs" (dense BFGS: an n x n inverse-Hessian
        approximation holding every pair of the inner solve, n² work per step; docs/solver.md).
      linesearch_steps: backtracking steps per L-BFGS step (static); each trial is one tick, the
        last one taken whatever its decrease (unless it is not finite).
      tol: constraint tolerance on max(|h|, g⁺, bound violation) in the problem's units.
      gtol: inner stopping test on the ∞-norm of ∇_u L.
      ftol: inner stopping test on the relative decrease of L over one step.
      stall_window, stall_rtol: inner stopping test on the progress of L over a window of
        steps (static window; 0 turns it off): the inner solve stops when L fell by at most
        stall_rtol x max(1, |L|) over the last stall_window steps (checked every stall_window
        steps). An inner solve at fixed multipliers that has reached its minimizer to that
        relative accuracy gains nothing from more steps, while the next multiplier update does:
        on the thesis' 4b problem the inner solves spent about 200 of their 300 steps on such a
        plateau (F unchanged in 4 digits, the violation constant), and per-step ``ftol`` never
        fires there because L keeps creeping down.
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
      lanes: 0 (default): one lane per start, and a batch runs until its slowest lane is done.
        A positive count streams the starts through that many lanes (static): a lane that
        finishes takes the next start at once, so the batch's cost follows the mean work per
        start rather than the largest. Same result per start either way.
      handoff_violation: the outer loop also ends once an inner solve has converged with the
        violation at or below this (0, the default: only at ``tol``); the polish then takes the
        point the rest of the way, and the status says whether it reached ``tol``. Where the
        multiplier updates close the last orders of magnitude slowly and the polish closes them
        in a step or two, this saves the last outer iterations: on the thesis' 4b problem
        (256 starts, float64) 1e-3 took 17.6 % fewer ticks for 251 instead of 254 feasible grasps.
        Whether the polish can close the gap depends on the constraints: with the six pushes'
        epigraph rows in the problem it left 5 of 8 restarts infeasible at 1e-3 (3 without).
        Needs ``polish_steps`` > 0.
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
    lanes: int = 0
    stall_window: int = 25
    stall_rtol: float = 1e-7
    handoff_violation: float = 0.0
    direction: str = "lbfgs"

    # the traced fields (not NamedTuple fields: no annotation); all others are static
    TRACED = ("tol", "gtol", "ftol", "penalty", "growth", "reduction", "max_penalty", "max_step", "active_tol",
              "stall_rtol", "handoff_violation")

    def split(self, dtype) -> tuple["ALSettings", dict]:
        """(these settings with the traced fields set to None, {name: 0-d NumPy array of dtype})."""
        static = self._replace(**dict.fromkeys(self.TRACED, None))
        return static, {k: np.asarray(getattr(self, k), dtype) for k in self.TRACED}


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
