"""``graspjax sweep``: the sweep with its progress bar, devices, output directory and its lock,
signals, resume and closing table (``improve`` and ``evaluate``, the commands on a sweep's
output directory, are in :mod:`graspjax.cli.outputs`).
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import pathlib
import sys

import numpy as np

from graspjax.cli.grasp import UsageError
from graspjax.cli.objects import objects_config, resume_objects_settings, run_objects_sweep
from graspjax.cli.outdir import OutputLock, prepare_output_dir
from graspjax.cli.progress import PhysicsProgress
from graspjax.cli.report import report_after_sweep
from graspjax.io.checkpoint import Abandoned, ChunkStore, StopOnSignals, call_stoppable
from graspjax.io.config import config_from_dict, config_to_dict, config_to_toml, load_config
from graspjax.io.config_checks import MAX_RESTARTS
from graspjax.io.files import (
    CheckpointError,
    write_json_atomic,
)
from graspjax.io.plots import render_scene_png
from graspjax.io.results import (
    environment_info,
    sweep_summary,
    write_sweep_outputs,
)
from graspjax.model.synergies import load_synergies
from graspjax.optimize.checks import CHECK_TOL
from graspjax.optimize.problem import COMPONENTS, finger_columns, hand_from_config, tip_spheres
from graspjax.optimize.objects_sweep import OBJECTS_RECORD
from graspjax.optimize.sharding import initialize_distributed, request_cpu_devices
from graspjax.optimize.sweep import GraspStatus, sweep
from graspjax.verify.contact_check import apply_contact_check
from graspjax.verify.physics_check import HELD, OUTCOME_NAMES, apply_physics_check
from graspjax.verify.physics_model import resolve_engine


class _Progress:
    """A one-line progress bar on stderr: restarts done, feasible so far, best objective."""

    def __init__(self, stream=None, width: int = 24):
        self.stream = sys.stderr if stream is None else stream
        self.width = width
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()

    def __call__(self, done, total, feasible, best):
        filled = int(round(self.width * done / max(total, 1)))
        bar = "#" * filled + "." * (self.width - filled)
        best_s = "-" if best == float("inf") else f"{best:.4f}"
        line = f"[{bar}] {done}/{total} restarts, {feasible} feasible, best z {best_s}"
        end = "" if (self.tty and done < total) else "\n"
        print(("\r" if self.tty else "") + line, end=end, file=self.stream, flush=True)


def _print_sweep_table(result, paths) -> None:
    cfg = result.config
    n = result.objective.shape[0]
    feas = result.feasible
    mode = "thesis constraints only (reproduction: links may enter the object)" if result.reproduction_only \
        else "non-penetration on"
    print(f"\ngraspjax sweep: {cfg.problem.label} ({cfg.problem.formulation} formulation, {cfg.object.type}, {mode})")
    counts = {m: int(np.sum(result.grasp_status == m)) for m in GraspStatus}
    rows = [("restarts", f"{n}"), ("feasible", f"{int(feas.sum())} ({100.0 * feas.mean():.1f} %)")]
    rows += [(f"  {m.name.lower()}", f"{c}") for m, c in counts.items()]
    rows += [("  (sum)", f"{sum(counts.values())}"), ("KKT test", f"stationarity and complementarity <= {result.kkt_tol:g}")]
    if feas.any():
        zf = result.objective[feas]
        Ff = result.components[feas, 0]
        rows += [("best objective z", f"{zf.min():.6f}"), ("median objective z (feasible)", f"{np.median(zf):.6f}"),
                 ("lowest F [N] (feasible)", f"{Ff.min():.6f}"), ("median F [N] (feasible)", f"{np.median(Ff):.6f}"),
                 ("resist all six test pushes", f"{int(np.sum(feas & (result.unresisted == 0)))} of the feasible")]
    if result.physics is not None:
        ph = result.physics
        oc = np.asarray(ph["outcome"])
        sim = int(np.sum(oc != -1))
        wall = ph["timings"]["physics_s"]
        held = int(np.sum(oc == HELD))
        rows += [(f"physics test ({ph['engine']}, {ph['params'].protocol})",
                  f"{held} of {sim} simulated hold ({100.0 * held / max(sim, 1):.1f} %); "
                  + ", ".join(f"{OUTCOME_NAMES[k]} {int(np.sum(oc == k))}" for k in (0, 2))),
                 ("validated grasps/s (physics step)", f"{sim / wall:.3g} ({sim} in {wall:.1f} s, compilation included)"),
                 ("holding grasps/s (end to end)", f"{held / result.timings['total_s']:.3g} "
                  f"({held} in {result.timings['total_s']:.1f} s)")]
    rows += [("iterations (median / max / bound)", f"{int(np.median(result.inner_iterations))} / "
              f"{int(result.inner_iterations.max())} / {cfg.solver.outer_iterations * cfg.solver.inner_iterations}"),
             ("time [s] (setup / compile / solve / total)",
              " / ".join(f"{result.timings.get(k, float('nan')):.1f}" for k in ("setup_s", "compile_s", "solve_s", "total_s"))
              + ("" if result.physics is None else f" (physics {result.timings['physics_s']:.1f} in the total)"))]
    width = max(len(a) for a, _ in rows)
    for a, b in rows:
        print(f"  {a:{width}s}  {b}")
    if result.best >= 0:
        b = result.best
        print(f"\nbest grasp (restart {b}): " + ", ".join(f"{name} {result.components[b, i]:.5g}"
                                                        for i, name in enumerate(COMPONENTS)))
        if result.physics is not None:
            oc = int(result.physics["outcome"][b])
            print("  held in all six pushes of the physics test; ranked first among the grasps that hold" if oc == HELD
                  else f"  no feasible grasp held in the physics test: this one was {OUTCOME_NAMES[oc]}")
        if result.unresisted[b]:
            print(f"  no feasible grasp resists all six test pushes: this one leaves {int(result.unresisted[b])} "
                  "unresisted (it cannot pass the physics test)")
        else:
            print(f"  resists all six test pushes (worst push's optimal F {result.F_worst_push[b]:.4f} N); "
                  "ranked first among those that do")
        columns = finger_columns(hand_from_config(cfg))
        width_q = max(len(cols) for _, cols in columns)
        print(f"  {'finger':8s} " + " ".join(f"{'q' + str(k):>8s}" for k in range(width_q))
              + f"   {'contact x':>9s} {'y':>9s} {'z':>9s}   {'fn [N]':>7s} {'|ft| [N]':>8s}")

        for i, (name, cols) in enumerate(columns):
            qq = result.q[b, cols]
            c = result.p_world_contact[b, i]
            f = result.f[b, i]
            print(f"  {name:8s} " + " ".join(f"{v:8.4f}" for v in qq) + " " * (9 * (width_q - len(cols)))
                  + f"   {c[0]:9.5f} {c[1]:9.5f} {c[2]:9.5f}   {f[0]:7.4f} {float(np.hypot(f[1], f[2])):8.4f}")
        w = result.wrist[b]
        print(f"  wrist (x, y, z [m], α, β, γ [rad]): {' '.join(f'{v:.5f}' for v in w)}")
        chk = result.checks
        print(f"  checks (violations: <= 0 or = 0 is satisfied, tolerance {CHECK_TOL:g}): joint limits "
              f"{chk.joint_limits[b]:.1e} rad, surface {chk.surface[b]:.1e} m, cones {chk.cone[b]:.1e} N, "
              f"equilibrium {chk.equilibrium[b]:.1e} N/N m, finger order {chk.finger_order[b]:.1e} m"
              + ("" if result.reproduction_only else f", clearance {chk.clearance[b]:.1e} m"))
        print(f"  forces: {'exact-cone GFO optimum at the contacts' if result.forces_resolved else 'the solver (synergy force model)'}"
              f"; the solver's own F {result.components_al[b, 0]:.6f} N; status {GraspStatus(int(result.grasp_status[b])).name.lower()}"
              f" (KKT stationarity {result.kkt_stationarity[b]:.1e})")
    else:
        print("\nno feasible grasp: try more restarts or iterations (see summary.json for the statuses)")
    print("\nwrote " + ", ".join(str(p) for p in paths.values()))
    if "best_scene" in paths:
        print(f"view: python -m mujoco.viewer --mjcf={paths['best_scene']}")


def _resume_settings(args):
    """(config, chunk, history, out) of ``graspjax sweep --resume DIR`` from DIR/checkpoint."""
    given = [flag for flag, v in (("CONFIG", args.config), ("--restarts", args.restarts), ("--seed", args.seed),
                                  ("--chunk", args.chunk), ("--lanes", args.lanes), ("--out", args.out),
                                  ("--objects", getattr(args, "objects", None))) if v is not None]
    given += [flag for flag, v in (("--thesis-constraints", args.thesis_constraints), ("--no-history", args.no_history)) if v]
    if given:
        raise UsageError(f"--resume uses the configuration, restarts, seed and chunk size stored in {args.resume}; "
                         f"drop {', '.join(given)}")
    out = pathlib.Path(args.resume)
    if not out.is_dir():
        raise UsageError(f"--resume {out}: no such directory")
    manifest = ChunkStore.read_manifest(out / "checkpoint")
    if manifest is None and (out / "checkpoint" / OBJECTS_RECORD).is_file():  # a sweep over several meshes
        return resume_objects_settings(out)
    if manifest is None:
        try:
            done = json.loads((out / "summary.json").read_text()).get("complete") is not False
        except (OSError, ValueError, AttributeError):
            done = False
        raise UsageError(f"--resume {out}: nothing to resume, the sweep there is complete" if done else
                         f"--resume {out}: no interrupted sweep there (no checkpoint/manifest.json)")
    fp = manifest["fingerprint"]
    where = str(out / "checkpoint" / "manifest.json")
    chunk, history = fp.get("chunk"), fp.get("history")
    if not (isinstance(chunk, int) and not isinstance(chunk, bool) and chunk >= 1 and isinstance(history, bool)):
        raise CheckpointError(f"{where}: corrupt fingerprint (chunk {chunk!r}, history {history!r})")
    cfg = config_from_dict(fp.get("config"), where)
    return cfg, chunk, history, out


def _setup_devices(args) -> None:
    """--devices and --distributed, before JAX starts its backends."""
    args.cpu_devices = None
    if args.devices is not None:
        # a CPU has one JAX device unless told otherwise: one per requested device, at most one
        # per usable core (more only compile and hold more copies of the program); GPUs are
        # unaffected, a device count set in XLA_FLAGS stands. The helper validates the count too,
        # before anything starts
        try:
            args.cpu_devices = request_cpu_devices(args.devices, cap_at_cores=True)
        except ValueError as e:
            raise UsageError(f"--{e}") from None
    if args.distributed:
        initialize_distributed()


def _devices_to_use(args, restarts: int, chunk: int | None):
    """The --devices value for sweep(), capped at the devices JAX sees (with a warning), and a note
    when there are fewer chunks than devices (the sweep then runs on as many devices as chunks)."""
    if args.devices is None:
        return None
    import jax

    from graspjax.optimize.sharding import usable_cores

    devices = jax.devices()
    platform = devices[0].platform
    if args.devices == "all":
        count = len(devices)
    else:
        count = int(args.devices)
        if count > len(devices):
            import os

            if platform != "cpu":
                why = f"JAX sees {len(devices)} {platform} device(s)"
            elif "xla_force_host_platform_device_count" in os.environ.get("XLA_FLAGS", ""):
                why = f"XLA_FLAGS makes {len(devices)} CPU devices"
            else:
                why = (f"this CPU has {usable_cores()} usable core(s), and it gets at most one JAX device per core (more "
                       "only compile and hold more copies of the program; XLA_FLAGS="
                       f"--xla_force_host_platform_device_count={count} makes {count})")
            print(f"graspjax sweep: warning: --devices {count}: {why}; using {len(devices)}", file=sys.stderr)
            count = len(devices)
    chunk = min(restarts, 256) if chunk is None else min(chunk, restarts)
    n_chunks = -(-restarts // chunk)
    if n_chunks < count and jax.process_count() == 1:
        print(f"graspjax sweep: note: {restarts} restarts make {n_chunks} chunk(s) of {chunk}: running on {n_chunks} "
              f"of {count} devices (--chunk sets the restarts per chunk and device)", file=sys.stderr)
    return "all" if args.devices == "all" else count


def _config_is_empty(path) -> bool:
    """True for a TOML file without a single table or key (empty, or only comments)."""
    import tomllib

    try:
        with open(path, "rb") as fh:
            return not tomllib.load(fh)
    except (OSError, ValueError):
        return False


def _load_sweep_config(path):
    """load_config, with a binary or unreadable file reported in one line naming it."""
    try:
        return load_config(path)
    except UnicodeDecodeError as exc:
        raise UsageError(f"{path}: not a text file (byte {exc.start} is not UTF-8; a TOML file is UTF-8 text)") from None
    except OSError as exc:
        raise UsageError(f"{path}: unreadable ({exc.strerror or exc})") from None


def _incomplete_summary(result, out: pathlib.Path) -> dict:
    """summary.json of a stopped sweep (``complete: false``, the restarts done, the command to
    resume); for zero restarts done, the configuration and the counts only."""
    if len(result.objective):
        summary = sweep_summary(result)
    else:
        summary = {"config": config_to_dict(result.config), **environment_info(), "timings_s": result.timings,
                   "restarts": 0, "restarts_requested": int(result.config.sweep.restarts)}
    summary["complete"] = False
    summary["resume"] = f"graspjax sweep --resume {out}"
    return summary


def _cmd_sweep(args) -> int:
    if args.resume is not None:
        cfg, chunk, history, out = _resume_settings(args)
        source = str(out / "checkpoint" / "manifest.json")
    else:
        cfg = _load_sweep_config(args.config)
        source = args.config
        if args.config is not None and _config_is_empty(args.config):
            print(f"graspjax sweep: note: {args.config} is empty (no tables): running the built-in default "
                  "configuration (graspjax sweep --print-config shows it)", file=sys.stderr)
        over = {}
        if args.restarts is not None:
            if args.restarts < 1:
                raise UsageError(f"--restarts must be >= 1, got {args.restarts}")
            if args.restarts > MAX_RESTARTS:
                raise UsageError(f"--restarts must be <= {MAX_RESTARTS:,} (split larger sweeps over seeds), got {args.restarts}")
            over["restarts"] = args.restarts
        if args.seed is not None:
            if args.seed < 0:
                raise UsageError(f"--seed must be >= 0, got {args.seed}")
            over["seed"] = args.seed
        if args.chunk is not None and args.chunk < 1:
            raise UsageError(f"--chunk must be >= 1, got {args.chunk}")
        if over:
            cfg = cfg.replace(sweep=over)
        if getattr(args, "objects", None) is not None:
            cfg = objects_config(cfg, args.objects)
        if args.lanes is not None:
            if not 0 <= args.lanes <= MAX_RESTARTS:
                raise UsageError(f"--lanes must be between 0 and {MAX_RESTARTS:,}, got {args.lanes}")
            cfg = cfg.replace(solver={"lanes": args.lanes})
        if args.thesis_constraints:
            cfg = cfg.replace(problem={"non_penetration": False, "label": (cfg.problem.label or cfg.problem.formulation)
                                       + " [thesis constraints]"}, hand={"fingertip_radius": 0.0})
        chunk, history = args.chunk, not args.no_history
        if args.out is not None and args.out == "":
            raise UsageError("--out '': expected a directory path")
        out = pathlib.Path("sweep_out" if args.out is None else args.out)
    if args.print_config:
        print(config_to_toml(cfg))
        return 0
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out}: exists and is not a directory")
    synergies = None
    if cfg.problem.formulation == "synergy":  # the posture CSV, before anything is announced or compiled
        try:
            synergies = load_synergies(cfg.hand.synergies, cfg.hand.n_synergies, hand_from_config(cfg).n_q)
        except ValueError as exc:
            raise UsageError(f"{source or 'the built-in default'}: {exc}") from None
    devices = _devices_to_use(args, cfg.sweep.restarts, chunk)
    import jax

    writer = jax.process_index() == 0  # several hosts: process 0 writes the outputs
    if writer:
        prepare_output_dir(out, "--resume" if args.resume is not None else "--out")
    lock = OutputLock(out, "sweep", "--resume" if args.resume is not None else "--out") if writer \
        else contextlib.nullcontext()
    # SIGINT/SIGTERM during the sweep: the chunk in flight is abandoned (it is recomputed on
    # resume), the finished ones are saved, the summary of those is written, exit 128 + signal;
    # graspjax sweep --resume DIR continues. The output directory is locked throughout
    with lock, StopOnSignals() as stop:
        if args.resume is None and any((out / "checkpoint" / name).exists() for name in ("manifest.json", OBJECTS_RECORD)):
            raise UsageError(f"--out {out}: holds an interrupted sweep; continue it with graspjax sweep --resume {out}, "
                             f"or remove {out / 'checkpoint'} to start over")
        what = f"the sweep in {out}" if args.resume is not None else (args.config or "the built-in default")
        print(f"graspjax sweep: {cfg.sweep.restarts} restarts of {what} "
              "(the first batch includes JAX compilation)", file=sys.stderr, flush=True)
        try:
            return _run_sweep(args, cfg, chunk, history, out, synergies, devices, stop, writer)
        except KeyboardInterrupt:
            print(f"graspjax sweep: stopped at once by a second signal; the finished chunks are in {out / 'checkpoint'}: "
                  f"continue with graspjax sweep --resume {out}", file=sys.stderr)
            raise


def _run_sweep(args, cfg, chunk, history, out, synergies, devices, stop, writer) -> int:
    if cfg.object.files:  # several meshes: graspjax/cli/objects.py
        return run_objects_sweep(args, cfg, chunk, history, out, devices, stop, writer, _Progress())
    result = sweep(cfg, history=history, chunk=chunk, progress=_Progress(), checkpoint=out / "checkpoint",
                   stop=stop, devices=devices, sharding=args.sharding, synergies=synergies)
    if not writer:
        return 0
    stage = None
    if result.complete and not stop() and cfg.contact_check.enabled and not args.no_contact_check \
            and tip_spheres(cfg):
        print("graspjax sweep: MJX contact check of every restart (includes its compilation)", file=sys.stderr)
        try:
            result = call_stoppable(lambda r=result: apply_contact_check(r), stop)
        except Abandoned:
            stage = "during the MJX contact check"
    if args.validate and result.complete and not stop() and stage is None:
        import jax

        params = cfg.physics if args.protocol is None else dataclasses.replace(cfg.physics, protocol=args.protocol)
        engine = resolve_engine(args.engine or params.engine)
        n_sim = int(np.sum(result.feasible))
        print(f"graspjax sweep: physics test of the {n_sim} feasible grasps x 6 pushes in "
              f"{'C MuJoCo' if engine == 'c' else 'MJX on ' + jax.default_backend()} ({params.protocol} protocol)",
              file=sys.stderr)
        try:
            result = call_stoppable(lambda r=result: apply_physics_check(
                r, params, engine=engine, progress=PhysicsProgress(n_sim, engine)), stop)
        except Abandoned:
            stage = "during the physics test"
    if not result.complete or stop():
        path = write_json_atomic(out / "summary.json", _incomplete_summary(result, out))
        done = len(result.objective)
        if stage is None and result.complete:
            stage = "before the outputs were written"
        when = f"after all {done} restarts, {stage}" if stage else (
            f"after {done} of {cfg.sweep.restarts} restarts" if done else "before the first chunk finished")
        saved = (f"the finished chunks are saved in {out / 'checkpoint'}, a summary of them in {path}" if done else
                 f"nothing was finished; {out / 'checkpoint'} holds the sweep's record")
        print(f"graspjax sweep: stopped by {stop.name} {when} ({saved}); continue with: graspjax sweep --resume {out}",
              file=sys.stderr)
        return stop.exit_code
    paths = write_sweep_outputs(out, result, plots=not args.no_plots)
    ChunkStore(out / "checkpoint", {}, 0).clear()  # the chunks are in grasps.npz now
    _print_sweep_table(result, paths)
    if result.contact_check is not None:
        cc = result.contact_check
        print(f"MJX contact check: {int(cc['collision'].sum())} of {len(cc['collision'])} restarts collide "
              f"(of them, {int(np.sum(result.grasp_status == GraspStatus.COLLISION))} feasible ones get the status "
              f"'collision'); {int(result.feasible.sum())} of {int(cc['feasible_analytic'].sum())} analytically "
              f"feasible pass" + (f"; pairs measured analytically (MJX lacks them): {cc['analytic_pairs']}"
                                  if cc["analytic_pairs"] else ""))
    if "best_scene" in paths and not args.no_plots:
        _, msg = render_scene_png(paths["best_scene"], out / "best_mujoco.png")
        print(f"{msg}: {out / 'best_mujoco.png'}" if msg.startswith("rendered") else msg)
    if getattr(args, "report", False):  # graspjax sweep --report: the HTML report (graspjax/cli/report.py)
        return report_after_sweep(out)
    return 0
