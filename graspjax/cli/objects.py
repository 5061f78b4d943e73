"""``graspjax sweep`` over several meshes (``[object] files = GLOB`` or ``--objects GLOB``): the
sweep (:func:`graspjax.optimize.objects_sweep.sweep_objects`), each mesh's MJX contact check with
its own check model and its physics test, the outputs (one single-mesh output directory per mesh
in ``OUT/objects/``, then the top-level ``summary.json``: :func:`graspjax.io.results.write_objects_outputs`),
resume, and the closing table with one row per mesh.
"""

from __future__ import annotations

import dataclasses
import json
import os
import pathlib
import sys

import numpy as np

from graspjax.cli.progress import PhysicsProgress
from graspjax.cli.report import report_after_sweep
from graspjax.io.checkpoint import Abandoned, ChunkStore, call_stoppable
from graspjax.io.config import absolute_glob, config_from_dict, config_to_dict
from graspjax.io.files import CheckpointError, write_json_atomic
from graspjax.io.plots import render_scene_png
from graspjax.io.results import environment_info, objects_summary, write_objects_outputs
from graspjax.optimize.objects_sweep import OBJECTS_RECORD, sweep_objects
from graspjax.optimize.problem import tip_spheres
from graspjax.optimize.sweep import GraspStatus
from graspjax.verify.contact_check import apply_contact_check
from graspjax.verify.physics_check import HELD, apply_physics_check
from graspjax.verify.physics_model import resolve_engine


def objects_config(cfg, pattern: str):
    """``--objects GLOB``: the configuration with ``[object] type = "mesh"`` and ``files`` the glob
    (relative to the working directory), ``file`` cleared; errors name the flag."""
    d = config_to_dict(cfg)
    d["object"].update(type="mesh", file="", files=absolute_glob(pattern, os.getcwd()))
    return config_from_dict(d, f"--objects {pattern}")


def resume_objects_settings(out: pathlib.Path):
    """(config, chunk, history, out) of ``graspjax sweep --resume DIR`` for a sweep over several meshes,
    from DIR/checkpoint/objects.json."""
    where = out / "checkpoint" / OBJECTS_RECORD
    try:
        record = json.loads(where.read_text())
    except (OSError, ValueError) as exc:
        raise CheckpointError(f"{where}: unreadable or corrupt ({exc})") from None
    chunk, history = record.get("chunk") if isinstance(record, dict) else None, \
        record.get("history") if isinstance(record, dict) else None
    if not (isinstance(chunk, int) and not isinstance(chunk, bool) and chunk >= 1 and isinstance(history, bool)):
        raise CheckpointError(f"{where}: corrupt record (chunk {chunk!r}, history {history!r})")
    return config_from_dict(record.get("config"), str(where)), chunk, history, out


def _clear_checkpoint(out: pathlib.Path, n_objects: int) -> None:
    ck = out / "checkpoint"
    for j in range(n_objects):
        ChunkStore(ck / f"object_{j:03d}", {}, 0).clear()
    (ck / OBJECTS_RECORD).unlink(missing_ok=True)
    try:
        ck.rmdir()
    except OSError:
        pass


def _print_objects_table(result, paths) -> None:
    cfg = result.config
    mode = "thesis constraints only (reproduction: links may enter the object)" \
        if not cfg.problem.non_penetration else "non-penetration on"
    print(f"\ngraspjax sweep: {cfg.problem.label} ({cfg.problem.formulation} formulation, {len(result.files)} meshes, "
          f"{mode})")
    names = [pathlib.Path(f).name for f in result.files]
    width = max(len("mesh"), max(len(n) for n in names), len("total"))
    checked = any(r.contact_check is not None for r in result.results)
    print(f"  {'#':>3s}  {'mesh':{width}s}  {'restarts':>8s}  {'feasible':>8s}  {'best F [N]':>10s}  {'best z':>9s}"
          + (f"  {'MJX collisions':>14s}" if checked else "") + "  pushes resisted by best")
    for j, r in enumerate(result.results):
        b = int(r.best)
        coll = int(np.sum(r.grasp_status == GraspStatus.COLLISION)) if r.contact_check is not None else None
        best_f = f"{r.components[b, 0]:10.6f}" if b >= 0 else f"{'-':>10s}"
        best_z = f"{r.objective[b]:9.5f}" if b >= 0 else f"{'-':>9s}"
        pushes = ("all six" if r.unresisted[b] == 0 else f"{6 - int(r.unresisted[b])} of 6") if b >= 0 else "-"
        print(f"  {j:3d}  {names[j]:{width}s}  {len(r.objective):8d}  {int(r.feasible.sum()):8d}  {best_f}  {best_z}"
              + (f"  {coll:14d}" if checked else "") + f"  {pushes}")
    print(f"  {'':3s}  {'total':{width}s}  {result.restarts:8d}  {result.feasible:8d}")
    t = result.timings
    print("  time [s] (setup / compile / solve / total): "
          + " / ".join(f"{t.get(k, float('nan')):.1f}" for k in ("setup_s", "compile_s", "solve_s", "total_s"))
          + f"; chunk program traced {result.traces}x for {len(result.files)} meshes")
    print(f"\nwrote {paths['summary']} and one output directory per mesh: "
          + ", ".join(str(pathlib.Path(p['summary']).parent) for p in paths["objects"]))


def _incomplete(result, out: pathlib.Path) -> pathlib.Path:
    if result.results:
        summary = objects_summary(result)
    else:
        summary = {"config": config_to_dict(result.config), **environment_info(), "timings_s": result.timings,
                   "restarts": 0, "objects": []}
    summary["complete"] = False
    summary["restarts_requested"] = int(result.config.sweep.restarts)
    summary["resume"] = f"graspjax sweep --resume {out}"
    return write_json_atomic(out / "summary.json", summary)


def run_objects_sweep(args, cfg, chunk, history, out: pathlib.Path, devices, stop, writer, progress) -> int:
    """The sweep over several meshes of ``graspjax sweep`` (inside its output lock and signal handler)."""
    result = sweep_objects(cfg, history=history, chunk=chunk, progress=progress, checkpoint=out / "checkpoint",
                           stop=stop, devices=devices, sharding=args.sharding)
    if not writer:
        return 0
    stage = None
    results = list(result.results)
    if result.complete and not stop() and cfg.contact_check.enabled and not args.no_contact_check and tip_spheres(cfg):
        print(f"graspjax sweep: MJX contact check of every restart, each mesh with its own check model "
              f"({len(results)} models; includes their compilation)", file=sys.stderr)
        try:
            for j, r in enumerate(results):
                results[j] = call_stoppable(lambda r=r: apply_contact_check(r), stop)
        except Abandoned:
            stage = "during the MJX contact check"
    if args.validate and result.complete and not stop() and stage is None:
        params = cfg.physics if args.protocol is None else dataclasses.replace(cfg.physics, protocol=args.protocol)
        engine = resolve_engine(args.engine or params.engine)
        try:
            for j, r in enumerate(results):
                n_sim = int(np.sum(r.feasible))
                print(f"graspjax sweep: physics test of mesh {j}'s {n_sim} feasible grasps x 6 pushes", file=sys.stderr)
                if n_sim:
                    results[j] = call_stoppable(lambda r=r, n=n_sim: apply_physics_check(
                        r, params, engine=engine, progress=PhysicsProgress(n, engine)), stop)
        except Abandoned:
            stage = "during the physics test"
    result = result._replace(results=tuple(results))
    if not result.complete or stop() or stage is not None:
        path = _incomplete(result, out)
        done = result.restarts
        when = f"after all {done} restarts, {stage}" if stage else (
            f"after {done} of {cfg.sweep.restarts} restarts" if done else "before the first chunk finished")
        print(f"graspjax sweep: stopped by {stop.name} {when} (the finished chunks are saved in {out / 'checkpoint'}, "
              f"a summary of them in {path}); continue with: graspjax sweep --resume {out}", file=sys.stderr)
        return stop.exit_code
    paths = write_objects_outputs(out, result, plots=not args.no_plots)
    _clear_checkpoint(out, len(result.files))
    _print_objects_table(result, paths)
    if not args.no_plots:
        for p in paths["objects"]:
            if "best_scene" in p:
                _, msg = render_scene_png(p["best_scene"], pathlib.Path(p["best_scene"]).parent / "best_mujoco.png")
                print(msg if not msg.startswith("rendered") else f"{msg}: {pathlib.Path(p['best_scene']).parent / 'best_mujoco.png'}")
    held = [int(np.sum(np.asarray(r.physics["outcome"]) == HELD)) for r in result.results if r.physics is not None]
    if held:
        print(f"physics test: {sum(held)} grasps held over the meshes ({', '.join(map(str, held))} per mesh tested)")
    if getattr(args, "report", False):
        codes = [report_after_sweep(pathlib.Path(p["summary"]).parent) for p in paths["objects"]]
        return max(codes)
    return 0
