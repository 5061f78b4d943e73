"""The MJX contact check of a whole sweep (:func:`apply_contact_check`): every restart's posture
through :func:`graspjax.verify.mjx_check.check_contacts` in one jitted batch; lanes that fail get the status
"collision".
"""

from __future__ import annotations

import time

import jax
import numpy as np

from graspjax.optimize.problem import build_problem
from graspjax.optimize.solve import float64
from graspjax.optimize.sweep import GraspStatus, SweepResult, rank_grasps
from graspjax.verify import mjx_check, mjx_model


@float64
def apply_contact_check(result: SweepResult, hand_mjx=None) -> SweepResult:
    """Pass a sweep's grasps through the MJX contact check (:func:`graspjax.verify.mjx_check.check_contacts`).

    Every restart is checked (one jitted, vmapped call); feasible restarts that fail get the
    status COLLISION (``grasp_status``; ``contact_check["collision"]`` marks every restart that
    fails, feasible or not), ``feasible`` becomes analytically feasible *and* collision-free in
    MJX, ``best`` is re-chosen among those, and ``timings`` gains ``check_s`` (in ``total_s``). Parameters from
    ``result.config.contact_check``.

    Args:
      result: a :class:`SweepResult` with non-penetration on and fingertip spheres (> 0).
      hand_mjx: optional prebuilt :class:`graspjax.verify.mjx_model.HandMJX` for this hand and object.
    Returns:
      a new :class:`SweepResult`.
    Raises:
      ValueError for a reproduction-mode sweep (point fingertips) or an unsupported pair
      (``contact_check.unsupported = "raise"``).
    """
    cfg = result.config
    if result.contact_check is not None:
        raise ValueError("result: the contact check was already applied")
    cc = cfg.contact_check
    t0 = time.perf_counter()
    prob = build_problem(cfg)
    if hand_mjx is None:
        hand_mjx = mjx_model.make_hand_mjx(prob.hand, prob.obj, unsupported=cc.unsupported,
                                           report_range=cc.report_range, penetration_tol=cc.penetration_tol,
                                           tip_gap_tol=cc.tip_gap_tol)
    report = jax.device_get(mjx_check.check_contacts(hand_mjx, prob.obj, result.q, result.wrist))
    report = mjx_check.ContactReport(*(np.asarray(a) for a in report))
    collision = ~report.passed
    feasible = np.asarray(result.feasible) & report.passed
    # the status partition: a feasible restart that collides becomes COLLISION (the others keep theirs)
    status = np.where(np.asarray(result.feasible) & collision, GraspStatus.COLLISION, result.grasp_status)
    order = rank_grasps(feasible, result.objective, result.unresisted)
    best = int(order[0]) if order.size else -1
    info = {"report": report, "collision": collision, "feasible_analytic": np.asarray(result.feasible),
            "analytic_pairs": [list(p) for p in hand_mjx.analytic_pairs],
            "timings": {"check_s": time.perf_counter() - t0}}
    timings = dict(result.timings)
    timings["check_s"] = info["timings"]["check_s"]
    timings["total_s"] = timings.get("total_s", 0.0) + timings["check_s"]  # the total includes the MJX check
    return result._replace(feasible=feasible, best=best, contact_check=info, grasp_status=status.astype(np.int32),
                           timings=timings)
