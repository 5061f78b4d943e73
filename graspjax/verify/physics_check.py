"""The physics test of a whole sweep (:func:`apply_physics_check`, ``graspjax sweep --validate``):
every feasible restart's grasp simulated with the six-push protocol (docs/checks-and-physics.md)
on the chosen engine -- C MuJoCo on all cores (the default), or MJX in batches on JAX's device
(:func:`graspjax.verify.physics.validate_grasps`) --, its outcome per restart, and the best grasp
re-chosen among those that hold.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from graspjax.optimize.problem import build_problem
from graspjax.optimize.sweep import SweepResult, rank_grasps
from graspjax.verify import physics

__all__ = ["apply_physics_check", "OUTCOME_NAMES", "NOT_SIMULATED", "DROPPED", "HELD", "UNSTABLE", "outcomes"]

# per-restart outcome codes (grasps.npz "physics_outcome"); the names are stored beside them
NOT_SIMULATED, DROPPED, HELD, UNSTABLE = -1, 0, 1, 2
OUTCOME_NAMES = {NOT_SIMULATED: "not_simulated", DROPPED: "dropped", HELD: "held", UNSTABLE: "unstable"}


def outcomes(report: physics.PhysicsReport) -> np.ndarray:
    """(B,) int8 outcome codes of a :class:`PhysicsReport`: held (every push passed), unstable (a
    diverging simulation: neither held nor dropped) or dropped."""
    return np.where(report.success, HELD, np.where(report.unstable, UNSTABLE, DROPPED)).astype(np.int8)


def apply_physics_check(result: SweepResult, params: physics.PhysicsConfig | None = None, *, engine: str | None = None,
                        batch: int | None = None, progress=None) -> SweepResult:
    """Simulate every feasible restart of a sweep (after the MJX contact check, if it ran: the
    analytically feasible *and* collision-free ones) with the physics test.

    The restarts get, in ``result.physics``: ``outcome`` (B,) int8 (:data:`OUTCOME_NAMES`;
    ``NOT_SIMULATED`` for restarts that were not feasible), ``displacement`` and ``rotation`` (B, 6)
    [m, rad] per push (NaN where not simulated), ``report`` (the :class:`PhysicsReport` of the
    simulated restarts), ``simulated`` (their indices), ``params``, ``engine`` and ``mass``; the
    best grasp is re-chosen among those that hold (:func:`graspjax.optimize.sweep.rank_grasps`
    with ``held``), and ``timings`` gains ``physics_s`` (in ``total_s``: model build, squeeze
    targets and any compilation included).

    Args:
      result: a complete :class:`SweepResult`.
      params: the protocol (default ``result.config.physics``).
      engine: "c", "mjx" or "auto" (default ``params.engine``; "auto" is C today, :func:`resolve_engine`).
      batch: ["mjx"] worlds per chunk. progress: ``progress(done, total)`` world-steps.
    Returns:
      a new :class:`SweepResult`.
    Raises:
      ValueError if the physics check was already applied or the sweep is incomplete.
    """
    if result.physics is not None:
        raise ValueError("result: the physics check was already applied")
    if not result.complete:
        raise ValueError("result: an incomplete (stopped) sweep; resume it first")
    cfg = result.config
    params = cfg.physics if params is None else params
    engine = physics.resolve_engine(engine or params.engine)
    t0 = time.perf_counter()
    prob = build_problem(cfg)
    mass = physics.protocol_mass(params, cfg.object.mass)
    simulated = np.flatnonzero(np.asarray(result.feasible, bool))
    rep = physics.validate_grasps(prob.hand, prob.obj, mass, result.q[simulated], result.wrist[simulated], params,
                                  p_world_contact=result.p_world_contact[simulated],
                                  R_world_contact=result.R_world_contact[simulated], engine=engine, batch=batch,
                                  progress=progress)
    n = len(result.objective)
    outcome = np.full(n, NOT_SIMULATED, np.int8)
    outcome[simulated] = outcomes(rep)
    displacement = np.full((n, 6), np.nan)
    rotation = np.full((n, 6), np.nan)
    displacement[simulated], rotation[simulated] = rep.displacement, rep.rotation
    wall = time.perf_counter() - t0
    order = rank_grasps(result.feasible, result.objective, result.unresisted, held=outcome == HELD)
    best = int(order[0]) if order.size else -1
    timings = dict(result.timings)
    timings["physics_s"] = wall
    timings["total_s"] = timings.get("total_s", 0.0) + wall
    info = {"outcome": outcome, "displacement": displacement, "rotation": rotation, "report": rep,
            "simulated": simulated, "params": dataclasses.replace(params), "engine": engine, "mass": float(mass),
            "timings": {"physics_s": wall, "simulate_s": float(rep.timings.get("simulate_s", 0.0))}}
    return result._replace(best=best, physics=info, timings=timings)
