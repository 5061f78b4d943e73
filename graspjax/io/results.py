"""The files a sweep writes and reads back: ``summary.json`` (:func:`sweep_summary`, with
:func:`environment_info`), ``grasps.npz``, ``best.xml`` and the plots (:func:`write_sweep_outputs`),
and :func:`load_sweep_outputs`, which verifies the recorded digests; for a sweep over several
meshes one such directory per mesh under ``objects/`` and a top-level ``summary.json`` with the
per-object table (:func:`write_objects_outputs`). The top of the io layer: it may import every stage.
"""

from __future__ import annotations

import json
import os
import pathlib

import numpy as np

from graspjax.io.config import config_to_dict, initial_penalty
from graspjax.io.files import (
    CheckpointError,
    file_digest,
    savez_atomic,
    to_jsonable,
    verify_file,
    write_json_atomic,
)
from graspjax.io.plots import plot_convergence, plot_grasp_3d
from graspjax.optimize.checks import CHECK_TOL, CHECK_UNITS
from graspjax.optimize.problem import COMPONENTS, build_problem
from graspjax.optimize.sweep import GraspStatus, rank_grasps
from graspjax.solvers.al_types import ALStatus
from graspjax.verify.mjcf import write_scene_mjcf
from graspjax.verify.mjx_check import ContactStatus
from graspjax.verify.physics import physics_summary
from graspjax.verify.physics_check import HELD, OUTCOME_NAMES


def cpu_model() -> str:
    """The CPU's model name (from /proc/cpuinfo where there is one)."""
    import platform

    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def environment_info() -> dict:
    """Versions of the stack and a description of the machine, for result files."""
    import sys

    import jax

    versions = {"python": sys.version.split()[0]}
    for name in ("graspjax", "jax", "jaxlib", "numpy", "scipy", "mujoco", "mujoco_mjx", "matplotlib"):
        try:
            mod = __import__(name)
            versions[name] = getattr(mod, "__version__", "?")
        except Exception:  # noqa: BLE001 - an optional package missing is not an error here
            versions[name] = None
    cpu = cpu_model()
    dev = jax.devices()[0]
    return {"versions": versions, "device": {"platform": dev.platform, "kind": getattr(dev, "device_kind", "?"),
                                             "count": jax.device_count(), "cpu": cpu, "cpu_count": os.cpu_count(),
                                             "x64": bool(jax.config.jax_enable_x64)}}


def sweep_summary(result) -> dict:
    """The JSON summary of a :class:`graspjax.SweepResult` (config, versions, timings, best grasp)."""

    cfg = result.config
    n = int(result.objective.shape[0])
    feas = np.asarray(result.feasible)
    obj_feas = np.asarray(result.objective)[feas]
    grasp_status = np.asarray(result.grasp_status)
    status_counts = {name: int(np.sum(grasp_status == code)) for code, name in enumerate(GraspStatus.names())}
    solver_status_counts = {name: int(np.sum(result.status == code)) for code, name in enumerate(ALStatus.names())}
    summary = {
        "constraints": ("thesis constraints only: a reproduction, finger links may pass through the object (docs/model.md §5)"
                        if result.reproduction_only else
                        "thesis constraints + non-penetration (links, palm and fingers clear, with their thickness)")
                       + ("; edge and corner contacts allowed on the box (the contact normal tilts there: its F "
                          "is what the model's tilted normal allows, not a face contact's)"
                          if cfg.object.type == "box" and cfg.constraints.edge_contacts else ""),
        "config": config_to_dict(cfg),
        **environment_info(),
        "timings_s": result.timings,
        "sweep_devices": {"devices": list(result.devices), "sharding": result.sharding},
        "complete": bool(getattr(result, "complete", True)),
        "restarts_requested": int(cfg.sweep.restarts),
        "restarts": n,
        "feasible": int(feas.sum()),
        "feasible_fraction": float(feas.mean()) if n else 0.0,
        "status_counts": status_counts,
        "status_meaning": {m.name.lower(): m.message for m in GraspStatus},
        "solver_status_counts": solver_status_counts,
        "kkt": {"tol": float(result.kkt_tol),
                "test": "relative projected-gradient stationarity and complementarity of the solver's point <= tol",
                "stationarity_median_feasible": (float(np.median(result.kkt_stationarity[feas])) if feas.any() else None)},
        "forces": ("the exact-cone GFO optimum at each grasp's contacts (solve_gfo); the solver's own forces are "
                   "f_al in grasps.npz" if result.forces_resolved else
                   "the solver's forces within the synergy force model (eq. 5.5): F is an upper bound of that "
                   "model's optimum at the contacts"),
        "checks_convention": {k: f"violation [{u}], satisfied at <= 0 (margins) or = 0 (errors), within "
                              f"{CHECK_TOL:g}" for k, u in CHECK_UNITS.items()},
        "iterations": {"outer_median": float(np.median(result.outer_iterations)),
                       "inner_median": float(np.median(result.inner_iterations)),
                       "inner_max": int(np.max(result.inner_iterations)),
                       "inner_bound": cfg.solver.outer_iterations * cfg.solver.inner_iterations},
        "initial_penalty": initial_penalty(cfg),  # what [solver] penalty (default "auto") resolved to
        "objective": {"best": float(obj_feas.min()) if obj_feas.size else None,
                      "median_feasible": float(np.median(obj_feas)) if obj_feas.size else None},
        "F": {"best": float(np.min(result.components[feas, 0])) if feas.any() else None,
              "median_feasible": float(np.median(result.components[feas, 0])) if feas.any() else None},
        "test_pushes": {
            "rule": "whether forces in the exact cones at a grasp's contacts resist each of the physics test's six "
                    "pushes m a (+-x, +-y, +-z), a = [physics] force_accel; 'best' is the lowest objective among the "
                    "feasible restarts that resist all six, else among all feasible",
            "feasible_resisting_all": int(np.sum(feas & (np.asarray(result.unresisted) == 0))),
            "feasible": int(feas.sum())},
        "best": None,
    }
    b = result.best
    if b >= 0:
        chk = {f"{k}_{CHECK_UNITS[k].replace(', ', '_').replace(' ', '_')}": float(np.asarray(getattr(result.checks, k))[b])
               for k in result.checks._fields if k != "feasible"}
        summary["best"] = {
            "restart": b,
            "objective": float(result.objective[b]),
            "components": {name: float(result.components[b, i]) for i, name in enumerate(COMPONENTS)},
            "q_rad": result.q[b], "wrist": result.wrist[b],
            "p_world_contact_m": result.p_world_contact[b],
            "f_contact_frame_N": result.f[b], "f_world_N": result.f_world[b],
            "checks": chk,
            "status": GraspStatus.names()[int(grasp_status[b])],
            "solver_status": ALStatus.names()[int(result.status[b])],
            "kkt_stationarity": float(result.kkt_stationarity[b]),
            "F_al": float(result.components_al[b, 0]),
            "unresisted_test_pushes": int(result.unresisted[b]),
            "F_worst_test_push_N": float(result.F_worst_push[b]),
            "outer_iterations": int(result.outer_iterations[b]), "inner_iterations": int(result.inner_iterations[b]),
        }
    if getattr(result, "contact_check", None) is not None:
        summary["contact_check"] = contact_check_summary(result)
    if getattr(result, "physics", None) is not None:
        summary["physics"] = physics_check_summary(result)
        if b >= 0:
            summary["best"]["physics_outcome"] = OUTCOME_NAMES[int(result.physics["outcome"][b])]
        summary["test_pushes"]["rule"] += ("; with the physics test run (sweep --validate), the grasps that held in the "
                                           "simulation rank first")
    return to_jsonable(summary)


def physics_check_summary(result) -> dict:
    """The ``physics`` block of ``summary.json`` after ``graspjax sweep --validate``
    (:func:`graspjax.verify.physics_check.apply_physics_check`): the physics test's summary of the
    simulated restarts (:func:`graspjax.verify.physics.physics_summary`, best k ranked as the sweep
    ranks), the engine, and validated grasps per second -- of the physics step, and end to end
    (holding grasps per second of the whole sweep: setup, compilation, solve, MJX check and physics)."""
    info = result.physics
    simulated = np.asarray(info["simulated"])
    rank = np.asarray(rank_grasps(result.feasible, result.objective, result.unresisted,
                                  held=np.asarray(info["outcome"]) == HELD))
    pos = np.full(len(result.objective), -1)
    pos[simulated] = np.arange(simulated.size)
    block = physics_summary(info["report"], info["params"], order=pos[rank[np.isin(rank, simulated)]])
    held = int(np.sum(np.asarray(info["outcome"]) == HELD))
    wall, total = info["timings"]["physics_s"], result.timings.get("total_s", float("nan"))
    block.update({
        "engine": info["engine"], "object_mass_kg": info["mass"],
        "selection": "the feasible restarts" + (" (analytically feasible and collision-free in MJX)"
                                                  if result.contact_check is not None else ""),
        "validated_grasps_per_s": {"value": simulated.size / wall if wall > 0 else None, "wall_s": wall,
                                   "grasps": int(simulated.size),
                                   "includes": "model build, squeeze targets and compilation (this call)"},
        "holding_grasps_per_s_end_to_end": {"value": held / total if total > 0 else None, "held": held,
                                            "total_s": total,
                                            "includes": "setup, compilation, solve, MJX contact check and physics"},
    })
    return block


def contact_check_summary(result) -> dict:
    """The ``contact_check`` block of ``summary.json`` (after :func:`graspjax.apply_contact_check`):
    how many analytically feasible restarts MJX finds collision-free, the reasons, and the
    penetration statistics [m] over those restarts."""

    info = result.contact_check
    rep = info["report"]
    fa = np.asarray(info["feasible_analytic"])
    status = np.asarray(rep.status)
    reasons = {f.name: int(np.sum(fa & ((status & f.value) != 0))) for f in ContactStatus if f.value}

    def stat(x):
        x = np.asarray(x)[fa]
        return {"max": float(x.max()), "median": float(np.median(x))} if x.size else None

    tip = np.abs(np.asarray(rep.tip_distance))
    return {
        "checker": "MJX (mujoco-mjx) collision of the DLR/HIT II MJCF with the object as a primitive",
        "analytic_pairs": info["analytic_pairs"],
        "collision": int(np.sum(np.asarray(info["collision"]))),
        "feasible_analytic": int(fa.sum()),
        "feasible_analytic_and_collision_free": int(np.sum(fa & np.asarray(rep.passed))),
        "reasons_among_feasible_analytic": reasons,
        "penetration_m_among_feasible_analytic": {
            "finger_finger": stat(rep.finger_finger_penetration), "finger_palm": stat(rep.finger_palm_penetration),
            "hand_object": stat(np.max(np.asarray(rep.object_penetration), axis=-1)),
            "fingertip_abs_distance": stat(np.max(tip, axis=-1))},
        "timings_s": info["timings"],
    }


def write_sweep_outputs(out_dir, result, *, plots: bool = True) -> dict[str, pathlib.Path]:
    """Write a sweep's files into ``out_dir`` (created if needed), each atomically.

    ``summary.json`` (:func:`sweep_summary`), ``grasps.npz`` (every restart: x, x0, q, wrist,
    q0, wrist0, contacts, frames, forces, status, objective and its components, violation,
    iteration counts, checks, the history as float32), ``best.xml`` (a MuJoCo scene of hand and
    object in the best grasp, keyframes "grasp" and "initial"; only when a restart is feasible)
    and the plots ``convergence.png`` (thesis Figs. 4.5-4.6) and ``grasp_3d.png`` (Fig. 4.3).
    Returns the paths written.
    """

    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {}
    arrays = {k: np.asarray(getattr(result, k)) for k in (
        "x", "x0", "q", "wrist", "q0", "wrist0", "p_world_contact", "R_world_contact", "f", "f_world", "objective",
        "components", "violation", "status", "outer_iterations", "inner_iterations", "feasible", "grasp_status",
        "f_al", "objective_al", "components_al", "gfo_status", "kkt_stationarity", "kkt_complementarity",
        "unresisted", "F_worst_push")}
    arrays["kkt_tol"] = np.asarray(result.kkt_tol)
    arrays["grasp_status_names"] = np.asarray(GraspStatus.names())
    arrays.update({f"check_{k}": np.asarray(getattr(result.checks, k)) for k in result.checks._fields})
    arrays["component_names"] = np.asarray(COMPONENTS)
    if getattr(result, "contact_check", None) is not None:
        info = result.contact_check
        arrays["collision"] = np.asarray(info["collision"])
        arrays["feasible_analytic"] = np.asarray(info["feasible_analytic"])
        arrays.update({f"contact_{k}": np.asarray(v) for k, v in info["report"]._asdict().items()})
    if getattr(result, "physics", None) is not None:  # sweep --validate: per restart, NaN / -1 where not simulated
        info = result.physics
        arrays["physics_outcome"] = np.asarray(info["outcome"], np.int8)
        arrays["physics_outcome_names"] = np.asarray([OUTCOME_NAMES[k] for k in sorted(OUTCOME_NAMES)])
        arrays["physics_outcome_codes"] = np.asarray(sorted(OUTCOME_NAMES), np.int8)
        arrays["physics_displacement"] = np.asarray(info["displacement"])
        arrays["physics_rotation"] = np.asarray(info["rotation"])
    if result.history is not None:
        arrays.update({f"history_{k}": np.asarray(v, np.float32) for k, v in result.history.items()})
        arrays["history_length"] = np.asarray(result.history_length)
    paths["grasps"] = savez_atomic(out / "grasps.npz", **arrays)
    prob = build_problem(result.config) if (result.best >= 0 or plots) else None
    if result.best >= 0:
        b = result.best
        paths["best_scene"] = write_scene_mjcf(out / "best.xml", prob.hand, prob.obj, result.q[b], result.wrist[b],
                                               q_initial=result.q0[b], wrist_initial=result.wrist0[b],
                                               contacts=result.p_world_contact[b])
    if plots:
        label = result.config.problem.label or result.config.problem.formulation
        tag = "\nthesis constraints only: a reproduction, links may pass through the object" if result.reproduction_only else ""
        if result.history is not None:
            hist = {}
            for k, v in result.history.items():
                v = np.array(v, np.float64)
                idx = np.arange(v.shape[1])[None, :]
                v[idx >= np.asarray(result.history_length)[:, None]] = np.nan  # padding past each restart's end
                hist[k] = v
            # every component; plot_convergence skips the all-zero ones (unused terms). The history
            # ends before the restoration polish: each restart's result is appended after it
            final = {"objective": result.objective, "violation": result.violation,
                     **{name: result.components[:, i] for i, name in enumerate(COMPONENTS)}}
            paths["convergence"] = plot_convergence(out / "convergence.png", hist, title=f"{label}{tag}",
                                                    components=COMPONENTS, best=result.best if result.best >= 0 else None,
                                                    feasibility_tol=result.config.solver.tol, final=final)
        b = result.best if result.best >= 0 else int(np.argmin(result.violation))
        paths["grasp_3d"] = plot_grasp_3d(
            out / "grasp_3d.png", prob.hand, prob.obj, result.q[b], result.wrist[b], q_initial=result.q0[b],
            wrist_initial=result.wrist0[b], contacts=result.p_world_contact[b], forces=result.f_world[b],
            title=f"{label}: restart {b}, F = {result.components[b, 0]:.4f} N{tag}")
    summary = sweep_summary(result)
    # checksums of the array file: a reader (graspjax evaluate, load_sweep_outputs) detects a
    # corrupt or truncated grasps.npz, or one that does not belong to this summary

    summary["files"] = {"grasps.npz": file_digest(paths["grasps"])}
    paths["summary"] = write_json_atomic(out / "summary.json", summary)
    return paths


OBJECTS_DIR = "objects"  # a sweep over several meshes: one output directory per mesh in OUT/objects/


def object_dir_name(index: int, file) -> str:
    """The output directory of mesh ``index`` of a sweep over several meshes: ``000_<file stem>``
    (the index keeps equal stems of different directories or suffixes apart)."""
    stem = "".join(c if c.isalnum() or c in "-_." else "_" for c in pathlib.Path(file).stem) or "mesh"
    return f"{index:03d}_{stem}"


def objects_summary(result, object_files: dict | None = None) -> dict:
    """The top-level ``summary.json`` of a sweep over several meshes
    (:class:`graspjax.optimize.objects_sweep.ObjectsSweepResult`): the configuration, versions,
    timings, totals (restarts, feasible, status counts: the sums of the per-object rows) and
    ``objects``, one row per mesh (file, SHA-256, its output directory, first restart, restarts,
    feasible, best F and objective, status counts, MJX collisions, and ``files``: the SHA-256 of its
    summary.json and grasps.npz when written, from ``object_files`` {index: {name: digest}})."""
    cfg = result.config
    rows, totals = [], {name: 0 for name in GraspStatus.names()}
    for j, r in enumerate(result.results):
        feas = np.asarray(r.feasible)
        status = np.asarray(r.grasp_status)
        counts = {name: int(np.sum(status == code)) for code, name in enumerate(GraspStatus.names())}
        for k, v in counts.items():
            totals[k] += v
        b = int(r.best)
        row = {"index": j, "file": result.files[j], "sha256": result.sha256[j],
               "dir": f"{OBJECTS_DIR}/{object_dir_name(j, result.files[j])}",
               "first_restart": int(result.first_restart[j]), "restarts": int(len(r.objective)),
               "feasible": int(feas.sum()),
               "best_F_N": float(r.components[b, 0]) if b >= 0 else None,
               "best_objective": float(r.objective[b]) if b >= 0 else None,
               "best_restart": b if b >= 0 else None,
               "best_restart_in_sweep": int(result.first_restart[j]) + b if b >= 0 else None,
               "best_resists_all_test_pushes": bool(r.unresisted[b] == 0) if b >= 0 else None,
               "status_counts": counts,
               "mjx_collisions": (int(np.sum(status == GraspStatus.COLLISION))
                                  if getattr(r, "contact_check", None) is not None else None),
               "timings_s": r.timings}
        if object_files and j in object_files:
            row["files"] = object_files[j]
        rows.append(row)
    n = sum(row["restarts"] for row in rows)
    feasible = sum(row["feasible"] for row in rows)
    with_best = [row for row in rows if row["best_objective"] is not None]
    # the best of the meshes' best grasps, ranked as rank_grasps ranks: those that resist all six pushes first
    best = min(with_best, key=lambda row: (not row["best_resists_all_test_pushes"], row["best_objective"]), default=None)
    summary = {
        "objects_sweep": "one sweep over several meshes ([object] files): per-object outputs in "
                         f"{OBJECTS_DIR}/<index>_<stem>/, each the output directory of a single-mesh sweep",
        "restart_assignment": "contiguous blocks in file order (files sorted by path): mesh j gets restarts "
                              "first_restart .. first_restart + restarts - 1, n // k each and one more for the first "
                              "n % k; they are the restarts of a single-mesh sweep of that mesh with that many "
                              "restarts and the same seed",
        "config": config_to_dict(cfg),
        **environment_info(),
        "timings_s": result.timings,
        "compilation": {"chunk_program_traces": int(result.traces), "hull_vertices_padded_to": int(result.hull_count),
                        "note": "every mesh's chunks run one compiled program (equal grid, chunk and padded hull "
                                "shapes); traces = 1 when the first mesh compiled it, 0 when it was cached"},
        "complete": bool(result.complete),
        "restarts_requested": int(cfg.sweep.restarts),
        "restarts": n,
        "feasible": feasible,
        "feasible_fraction": feasible / n if n else 0.0,
        "status_counts": totals,
        "best": None if best is None else {"object": best["index"], "file": best["file"], "dir": best["dir"],
                                           "restart": best["best_restart"], "F_N": best["best_F_N"],
                                           "objective": best["best_objective"]},
        "objects": rows,
    }
    return to_jsonable(summary)


def write_objects_outputs(out_dir, result, *, plots: bool = True) -> dict:
    """Write a sweep over several meshes into ``out_dir``: per mesh j its single-mesh outputs in
    ``out_dir/objects/<j>_<stem>/`` (:func:`write_sweep_outputs`: summary.json, grasps.npz,
    best.xml, plots), then the top-level ``summary.json`` (:func:`objects_summary`) with every
    per-object file's SHA-256, written last and atomically: it names only complete directories.
    Returns {"summary": path, "objects": [paths of each mesh]}."""
    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    per_object, digests = [], {}
    for j, r in enumerate(result.results):
        d = out / OBJECTS_DIR / object_dir_name(j, result.files[j])
        paths = write_sweep_outputs(d, r, plots=plots)
        per_object.append(paths)
        digests[j] = {"summary.json": file_digest(paths["summary"]), "grasps.npz": file_digest(paths["grasps"])}
    path = write_json_atomic(out / "summary.json", objects_summary(result, digests))
    return {"summary": path, "objects": per_object}


def load_sweep_outputs(out_dir) -> tuple[dict, dict[str, np.ndarray]]:
    """Read a complete sweep's ``summary.json`` and ``grasps.npz``, verifying the array file.

    Returns:
      (summary dict, {name: array}).
    Raises:
      graspjax.io.files.CheckpointError (a ``ValueError``) naming the file: a missing file,
      a summary that is not valid JSON or not a sweep summary, an interrupted sweep (resume it
      with ``graspjax sweep --resume DIR``), or a ``grasps.npz`` whose size or SHA-256 differs
      from the one recorded in ``summary.json`` (corrupt, truncated or from another run).
    """

    d = pathlib.Path(out_dir)
    path = d / "summary.json"
    try:
        summary = json.loads(path.read_text())
    except FileNotFoundError:
        raise CheckpointError(f"{d}: no summary.json (run graspjax sweep --out {d} first)") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise CheckpointError(f"{path}: unreadable ({exc})") from None
    except json.JSONDecodeError as exc:
        raise CheckpointError(f"{path}: corrupt or truncated (not valid JSON: {exc})") from None
    if not isinstance(summary, dict) or not isinstance(summary.get("config"), dict):
        raise CheckpointError(f"{path}: not a graspjax sweep summary (no [config] table)")
    if summary.get("complete") is False:
        raise CheckpointError(f"{d}: the sweep there was interrupted ({summary.get('restarts')} of "
                              f"{summary.get('restarts_requested')} restarts); finish it with graspjax sweep --resume {d}")
    if isinstance(summary.get("objects"), list):
        dirs = [row.get("dir") for row in summary["objects"] if isinstance(row, dict)]
        raise CheckpointError(f"{d}: a sweep over {len(dirs)} meshes; each mesh's results are a sweep's output "
                              f"directory of their own: {', '.join(str(d / x) for x in dirs[:3])}"
                              + (", ..." if len(dirs) > 3 else ""))
    digest = (summary.get("files") or {}).get("grasps.npz")
    if isinstance(digest, dict):
        verify_file(d / "grasps.npz", digest, "grasps.npz (recorded in summary.json)")
    try:
        with open(d / "grasps.npz", "rb") as fh:
            if fh.read(4) != b"PK\x03\x04":
                raise CheckpointError(f"{d / 'grasps.npz'}: not an .npz file (corrupt, or not written by graspjax)")
        with np.load(d / "grasps.npz", allow_pickle=False) as z:
            grasps = {k: z[k] for k in z.files}
    except FileNotFoundError:
        raise CheckpointError(f"{d}: no grasps.npz (run graspjax sweep --out {d} first)") from None
    except CheckpointError:
        raise
    except Exception as exc:  # noqa: BLE001 - zipfile/format errors of a file without a recorded checksum
        raise CheckpointError(f"{d / 'grasps.npz'}: unreadable ({type(exc).__name__}: {exc})") from None
    return summary, grasps
