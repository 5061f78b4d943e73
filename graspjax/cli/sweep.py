"""``graspjax sweep``, ``graspjax improve`` and ``graspjax evaluate``: the sweep with its progress
bar, resume and closing table, sequential grasp improvement from a sweep's best grasp, and the
physics validation of a sweep's grasps.
"""

from __future__ import annotations

import json
import pathlib
import sys

import numpy as np

from graspjax.cli.grasp import UsageError
from graspjax.io.checkpoint import ChunkStore, StopOnSignals
from graspjax.io.config import (
    MAX_RESTARTS,
    config_from_dict,
    config_to_toml,
    load_config,
)
from graspjax.io.files import (
    CheckpointError,
    savez_atomic,
    to_jsonable,
    write_json_atomic,
)
from graspjax.io.plots import render_scene_png
from graspjax.io.results import load_sweep_outputs, sweep_summary, write_sweep_outputs
from graspjax.model.hand import FINGER_NAMES
from graspjax.model.objects import surface_coordinates
from graspjax.optimize.checks import CHECK_TOL
from graspjax.optimize.improvement import improve
from graspjax.optimize.problem import COMPONENTS, build_problem
from graspjax.optimize.sharding import initialize_distributed, request_cpu_devices
from graspjax.optimize.sweep import GraspStatus, sweep
from graspjax.verify import mjx_check, physics
from graspjax.verify.contact_check import apply_contact_check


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
                 ("best F [N]", f"{result.components[result.best, 0]:.6f}"), ("median F [N] (feasible)", f"{np.median(Ff):.6f}")]
    rows += [("iterations (median / max / bound)", f"{int(np.median(result.inner_iterations))} / "
              f"{int(result.inner_iterations.max())} / {cfg.solver.outer_iterations * cfg.solver.inner_iterations}"),
             ("time [s] (setup / compile / solve / total)",
              " / ".join(f"{result.timings.get(k, float('nan')):.1f}" for k in ("setup_s", "compile_s", "solve_s", "total_s")))]
    width = max(len(a) for a, _ in rows)
    for a, b in rows:
        print(f"  {a:{width}s}  {b}")
    if result.best >= 0:
        b = result.best
        print(f"\nbest grasp (restart {b}): " + ", ".join(f"{name} {result.components[b, i]:.5g}"
                                                        for i, name in enumerate(COMPONENTS)))
        print(f"  {'finger':8s} {'q0':>8s} {'q1':>8s} {'q2':>8s}   {'contact x':>9s} {'y':>9s} {'z':>9s}   {'fn [N]':>7s} {'|ft| [N]':>8s}")

        for i, name in enumerate(FINGER_NAMES):
            qq = result.q[b, 3 * i: 3 * i + 3]
            c = result.p_world_contact[b, i]
            f = result.f[b, i]
            print(f"  {name:8s} {qq[0]:8.4f} {qq[1]:8.4f} {qq[2]:8.4f}   {c[0]:9.5f} {c[1]:9.5f} {c[2]:9.5f}   "
                  f"{f[0]:7.4f} {float(np.hypot(f[1], f[2])):8.4f}")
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
                                  ("--chunk", args.chunk), ("--lanes", args.lanes), ("--out", args.out)) if v is not None]
    given += [flag for flag, v in (("--thesis-constraints", args.thesis_constraints), ("--no-history", args.no_history)) if v]
    if given:
        raise UsageError(f"--resume uses the configuration, restarts, seed and chunk size stored in {args.resume}; "
                         f"drop {', '.join(given)}")
    out = pathlib.Path(args.resume)
    if not out.is_dir():
        raise UsageError(f"--resume {out}: no such directory")
    manifest = ChunkStore.read_manifest(out / "checkpoint")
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
    if args.devices is not None:
        # a CPU has one JAX device unless told otherwise: one per requested device (per usable
        # core for "all"); GPUs are unaffected, a device count set in XLA_FLAGS stands. The
        # helper validates the count too, before anything starts

        try:
            request_cpu_devices(args.devices)
        except ValueError as e:
            raise UsageError(f"--{e}") from None
    if args.distributed:
        initialize_distributed()


def _cmd_sweep(args) -> int:
    if args.resume is not None:
        cfg, chunk, history, out = _resume_settings(args)
    else:
        cfg = load_config(args.config)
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
        if args.lanes is not None:
            if not 0 <= args.lanes <= MAX_RESTARTS:
                raise UsageError(f"--lanes must be between 0 and {MAX_RESTARTS:,}, got {args.lanes}")
            cfg = cfg.replace(solver={"lanes": args.lanes})
        if args.thesis_constraints:
            cfg = cfg.replace(problem={"non_penetration": False, "label": (cfg.problem.label or cfg.problem.formulation)
                                       + " [thesis constraints]"}, hand={"fingertip_radius": 0.0})
        chunk, history = args.chunk, not args.no_history
        out = pathlib.Path("sweep_out" if args.out is None else args.out)
    if args.print_config:
        print(config_to_toml(cfg))
        return 0
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out}: exists and is not a directory")

    if args.resume is None and (out / "checkpoint" / "manifest.json").exists():
        raise UsageError(f"--out {out}: holds an interrupted sweep; continue it with graspjax sweep --resume {out}, "
                         f"or remove {out / 'checkpoint'} to start over")
    # SIGINT/SIGTERM during the sweep: finish the chunk in flight (it is saved), write the summary
    # of the restarts done, exit 128 + signal; graspjax sweep --resume DIR continues
    with StopOnSignals() as stop:
        what = f"the sweep in {out}" if args.resume is not None else (args.config or "the built-in default")
        print(f"graspjax sweep: {cfg.sweep.restarts} restarts of {what} "
              "(the first batch includes JAX compilation)", file=sys.stderr, flush=True)
        result = sweep(cfg, history=history, chunk=chunk, progress=_Progress(), checkpoint=out / "checkpoint",
                       stop=stop, devices=args.devices, sharding=args.sharding)
    import jax

    if jax.process_index() != 0:  # several hosts: process 0 writes the outputs
        return 0
    if not result.complete:
        summary = sweep_summary(result)
        summary["resume"] = f"graspjax sweep --resume {out}"
        path = write_json_atomic(out / "summary.json", summary)
        print(f"graspjax sweep: stopped by {stop.name} after {len(result.objective)} of {cfg.sweep.restarts} restarts "
              f"(saved in {out / 'checkpoint'}, summary of those in {path}); continue with: graspjax sweep --resume {out}",
              file=sys.stderr)
        return stop.exit_code
    if cfg.contact_check.enabled and not args.no_contact_check and cfg.hand.fingertip_radius > 0:
        print("graspjax sweep: MJX contact check of every restart (includes its compilation)", file=sys.stderr)
        result = apply_contact_check(result)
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
    return 0


def _cmd_improve(args) -> int:
    d = pathlib.Path(args.dir)
    summary, _ = load_sweep_outputs(d)
    if not summary.get("best"):
        raise UsageError(f"{d}: the sweep found no feasible grasp to improve")
    if args.steps < 1:
        raise UsageError(f"--steps must be >= 1, got {args.steps}")
    cfg = config_from_dict(summary["config"], str(d / "summary.json"))
    if cfg.object.type not in ("cylinder", "sphere", "ellipsoid"):
        raise UsageError(f"object.type {cfg.object.type!r}: SGI needs surface coordinates (cylinder, sphere, ellipsoid)")
    prob = build_problem(cfg)
    best = summary["best"]
    try:
        restart = int(best["restart"])
        contacts = np.asarray(best["p_world_contact_m"], dtype=np.float64)
        wrist = np.asarray(best["wrist"], dtype=np.float64)
    except (KeyError, TypeError, ValueError) as exc:
        raise UsageError(f"{d / 'summary.json'}: best: not a grasp ({type(exc).__name__}: {exc})") from None
    if contacts.shape != (prob.hand.n_fingers, 3) or wrist.shape != (6,) or not (
            np.all(np.isfinite(contacts)) and np.all(np.isfinite(wrist))):
        raise UsageError(f"{d / 'summary.json'}: best: expected finite p_world_contact_m (5, 3) and wrist (6,), got "
                         f"shapes {contacts.shape} and {wrist.shape}")
    best["restart"] = restart
    coords = np.asarray(surface_coordinates(prob.obj, contacts))
    p0 = np.concatenate([coords[:, 0], coords[:, 1], wrist])
    res = improve(prob.hand, prob.obj, p0, mu=cfg.contact.mu, weights=(1.0, 0.3, 0.3), method=args.method,
                     max_iterations=args.steps, gravity=cfg.contact.gravity)
    h = res.history
    rep = {"method": res.method, "from_restart": best["restart"], "iterations": res.iterations,
           "stop_reason": res.stop_reason, "p_initial": p0, "p_final": res.p, "q_final_rad": res.q,
           "history": h, "log_m_ref": res.log_m_ref,
           "note": "SGI (thesis ch. 7, z = F + 0.3 M_ref/M + 0.3 Q) keeps the thesis' constraints (IK limits, finger "
                   "order, force closure); it does not re-check non-penetration: a reproduction of ch. 7"}
    path = write_json_atomic(d / "improve.json", rep)
    print(f"SGI ({res.method}) from restart {best['restart']}: {res.iterations} steps, stopped: {res.stop_reason}")
    print(f"  F {h['F'][0]:.5f} -> {h['F'][-1]:.5f} N,  M_ref/M {h['inv_M'][0]:.4f} -> {h['inv_M'][-1]:.4f},  "
          f"Q {h['Q'][0]:.4f} -> {h['Q'][-1]:.4f}")
    print(f"wrote {path}")
    return 0


def _cmd_evaluate(args) -> int:
    """``graspjax evaluate DIR``: physics validation of a sweep's grasps, into DIR/summary.json."""
    d = pathlib.Path(args.dir)
    summary, grasps = load_sweep_outputs(d)
    missing = [k for k in ("feasible", "q", "wrist", "objective") if k not in grasps]
    if missing:
        raise UsageError(f"{d / 'grasps.npz'}: not a sweep's grasps (no {', '.join(missing)})")
    n = len(grasps["objective"])
    if grasps["q"].shape != (n, 15) or grasps["wrist"].shape != (n, 6) or grasps["feasible"].shape != (n,):
        raise UsageError(f"{d / 'grasps.npz'}: not a sweep's grasps (q {grasps['q'].shape}, wrist "
                         f"{grasps['wrist'].shape}, feasible {grasps['feasible'].shape} for {n} restarts)")
    cfg = config_from_dict(summary["config"], str(d / "summary.json"))
    prob = build_problem(cfg)
    feasible_analytic = np.asarray(grasps.get("feasible_analytic", grasps["feasible"]), bool)
    passed = grasps.get("contact_passed")
    if passed is None and cfg.hand.fingertip_radius > 0:
        cc = cfg.contact_check
        hm = mjx_check.make_hand_mjx(prob.hand, prob.obj, unsupported=cc.unsupported, report_range=cc.report_range,
                                     penetration_tol=cc.penetration_tol, tip_gap_tol=cc.tip_gap_tol)
        passed = np.asarray(mjx_check.check_contacts(hm, prob.obj, grasps["q"], grasps["wrist"]).passed)
    selected = np.arange(len(feasible_analytic)) if args.all else np.flatnonzero(feasible_analytic)
    if selected.size == 0:
        raise UsageError(f"{d}: no analytically feasible grasp to simulate (use --all to simulate every restart)")
    print(f"graspjax evaluate: simulating {selected.size} grasps x 6 pushes in C MuJoCo", file=sys.stderr)
    rep = physics.validate_grasps(prob.hand, prob.obj, cfg.object.mass, grasps["q"][selected], grasps["wrist"][selected],
                                  cfg.physics)
    order = np.argsort(grasps["objective"][selected], kind="stable")  # best first, positions in `selected`
    block = physics.physics_summary(rep, cfg.physics, order=order)
    block["selection"] = "every restart" if args.all else "analytically feasible restarts"
    block["restarts"] = selected
    if passed is not None:
        mjx_ok = np.asarray(passed, bool)[selected]
        both = mjx_ok & rep.success
        k = min(cfg.physics.best_k, selected.size)
        block["mjx_pass"] = int(mjx_ok.sum())
        block["mjx_and_physics_pass"] = int(both.sum())
        block["mjx_and_physics_rate"] = float(both.mean())
        block["best_k"]["mjx_and_physics_success"] = int(both[order[:k]].sum())
        block["best_k"]["mjx_and_physics_rate"] = float(both[order[:k]].mean())
    summary["physics"] = to_jsonable(block)
    savez_atomic(d / "physics.npz", restarts=selected, displacement=rep.displacement, rotation=rep.rotation,
                 direction_ok=rep.direction_ok, success=rep.success, squeeze_displacement=rep.squeeze_displacement,
                 initial_penetration=rep.initial_penetration, squeeze_penetration=rep.squeeze_penetration,
                 max_speed=rep.max_speed, unstable=rep.unstable, directions=np.asarray(physics.DIRECTIONS))
    path = write_json_atomic(d / "summary.json", summary)
    print(f"physics validation: {int(rep.success.sum())} of {selected.size} grasps hold in all six pushes "
          f"({100.0 * rep.success.mean():.1f} %), {block['outcomes']['dropped']} dropped, "
          f"{block['outcomes']['unstable']} unstable simulations; failures per direction "
          + ", ".join(f"{k} {v}" for k, v in block["failures_per_direction"].items()))
    if "mjx_and_physics_pass" in block:
        bk = block["best_k"]
        print(f"  MJX check and physics: {block['mjx_and_physics_pass']} of {selected.size}; best {bk['k']} by objective: "
              f"{bk['mjx_and_physics_success']} pass both")
    pen = block["penetration_m"]
    print(f"  deepest penetration: initial {1e3 * pen['initial_max']:.3f} mm, after the squeeze "
          f"{1e3 * pen['after_squeeze_max']:.3f} mm;  {rep.timings['simulate_s']:.1f} s simulated on "
          f"{rep.timings['threads']} threads")
    if (d / "best.xml").exists() and not (d / "best_mujoco.png").exists():
        _, msg = render_scene_png(d / "best.xml", d / "best_mujoco.png")
        print(msg)
    print(f"wrote {path}, {d / 'physics.npz'}")
    return 0
