"""``graspjax improve`` and ``graspjax evaluate``, the commands on a sweep's output directory:
sequential grasp improvement (thesis ch. 7) from its best grasp, and the physics validation of its
grasps. Each locks the directory while it writes there (:class:`graspjax.cli.outdir.OutputLock`).
"""

from __future__ import annotations

import dataclasses
import pathlib
import sys
import time

import jax
import numpy as np

from graspjax.cli.grasp import UsageError
from graspjax.cli.outdir import OutputLock
from graspjax.cli.progress import PhysicsProgress
from graspjax.io.config import config_from_dict
from graspjax.io.files import savez_atomic, to_jsonable, write_json_atomic
from graspjax.io.plots import render_scene_png
from graspjax.io.results import load_sweep_outputs
from graspjax.model.hand import FINGER_NAMES
from graspjax.model.surfaces import surface_coordinates
from graspjax.optimize.improvement import default_steps, grasp_state, improve
from graspjax.optimize.problem import build_problem, hand_from_config, tip_spheres
from graspjax.optimize.sweep import rank_grasps
from graspjax.verify import mjx_check, mjx_model, physics


def _joints_near_limits(hand, obj, p0) -> list[tuple[int, float, float]]:
    """(joint, distance to its nearer limit [rad], how far one sign step of Alg. 2 can move it
    [rad]) of every joint that step could push out of its limits, to first order: the step moves
    each parameter p_i by ±ε_i (:func:`graspjax.optimize.improvement.default_steps`), so joint j
    moves by at most Σ_i |q_j(p0 + ε_i e_i) - q_j(p0)|. One compiled IK, about a second."""
    import jax
    import jax.numpy as jnp

    eps = default_steps(obj, hand.n_fingers)
    P = jnp.asarray(np.concatenate([p0[None], p0[None] + np.diag(eps)]))
    q = np.asarray(jax.jit(jax.vmap(lambda p: grasp_state(hand, obj, p).q))(P))
    move = np.abs(q[1:] - q[0]).sum(axis=0)
    margin = np.minimum(q[0] - np.asarray(hand.q_min), np.asarray(hand.q_max) - q[0])
    return [(int(k), float(margin[k]), float(move[k])) for k in np.flatnonzero(margin < move)]


def _sweep_dir(name: str) -> pathlib.Path:
    """The directory argument of improve and evaluate; a file there is named as such."""
    d = pathlib.Path(name)
    if d.exists() and not d.is_dir():
        raise UsageError(f"{d}: not a directory (expected the output directory of graspjax sweep)")
    return d


def _cmd_improve(args) -> int:
    d = _sweep_dir(args.dir)
    if args.steps < 1:
        raise UsageError(f"--steps must be >= 1, got {args.steps}")
    summary, _ = load_sweep_outputs(d)
    if not summary.get("best"):
        raise UsageError(f"{d}: the sweep found no feasible grasp to improve")
    cfg = config_from_dict(summary["config"], str(d / "summary.json"))
    if cfg.object.type not in ("cylinder", "sphere", "ellipsoid"):
        raise UsageError(f"object.type {cfg.object.type!r}: SGI needs surface coordinates (cylinder, sphere, ellipsoid)")
    if cfg.hand.mjcf:
        raise UsageError(f"hand.mjcf {cfg.hand.mjcf}: SGI (thesis ch. 7) moves contacts through the built-in hand's "
                         "closed-form inverse kinematics, which a hand from a file has not")
    best = summary["best"]
    try:
        restart = int(best["restart"])
        contacts = np.asarray(best["p_world_contact_m"], dtype=np.float64)
        wrist = np.asarray(best["wrist"], dtype=np.float64)
    except (KeyError, TypeError, ValueError) as exc:
        raise UsageError(f"{d / 'summary.json'}: best: not a grasp ({type(exc).__name__}: {exc})") from None
    if contacts.shape != (len(FINGER_NAMES), 3) or wrist.shape != (6,) or not (
            np.all(np.isfinite(contacts)) and np.all(np.isfinite(wrist))):
        raise UsageError(f"{d / 'summary.json'}: best: expected finite p_world_contact_m (5, 3) and wrist (6,), got "
                         f"shapes {contacts.shape} and {wrist.shape}")
    with OutputLock(d, "improve", ""):
        prob = build_problem(cfg)
        coords = np.asarray(surface_coordinates(prob.obj, contacts))
        p0 = np.concatenate([coords[:, 0], coords[:, 1], wrist])
        # Alg. 2's sign steps move every parameter by a fixed ε: from a grasp within one step of a
        # joint limit (an optimum usually is: the default sweep's best is 9 mrad from one) the
        # first step leaves the limits and SGI stops there. Say so now, not after compiling
        method, note = args.method or "sign", None
        near = _joints_near_limits(prob.hand, prob.obj, p0) if method == "sign" else []
        if near:
            k, margin, move = min(near, key=lambda t: t[1])  # the joint nearest its limit
            where = (f"restart {restart}'s {FINGER_NAMES[k // 3]} q{k % 3} is {1e3 * margin:.1f} mrad from its limit, and "
                     f"one sign step of Alg. 2 can move it by up to {1e3 * move:.0f} mrad")
            if args.method is None:
                method = "line_search"
                note = (f"{where}: the sign method would stop at its first step ('joint limit'); using "
                        "--method line_search, whose backtracking steps shrink near the limits (--method sign runs "
                        "Alg. 2 anyway)")
            else:
                note = f"{where}: the sign method may stop at its first step ('joint limit'; --method line_search shrinks its steps)"
            print(f"graspjax improve: note: {note}", file=sys.stderr, flush=True)
        print(f"graspjax improve: SGI ({method}) from restart {restart} (the first step includes JAX compilation)",
              file=sys.stderr, flush=True)
        res = improve(prob.hand, prob.obj, p0, mu=cfg.contact.mu, weights=(1.0, 0.3, 0.3), method=method,
                      max_iterations=args.steps, gravity=cfg.contact.gravity)
        h = res.history
        rep = {"method": res.method, "from_restart": restart, "iterations": res.iterations,
               "stop_reason": res.stop_reason, "p_initial": p0, "p_final": res.p, "q_final_rad": res.q,
               "history": h, "log_m_ref": res.log_m_ref,
               "note": "SGI (thesis ch. 7, z = F + 0.3 M_ref/M + 0.3 Q) keeps the thesis' constraints (IK limits, finger "
                       "order, force closure); it does not re-check non-penetration: a reproduction of ch. 7"}
        if note:
            rep["method_note"] = note
        path = write_json_atomic(d / "improve.json", rep)
    why = {"joint limit": " (its next step would leave the joint limits)",
           "force closure lost": " (its next step would lose force closure)",
           "finger collision": " (its next step would make neighbouring fingers collide)"}.get(res.stop_reason, "")
    print(f"SGI ({res.method}) from restart {restart}: {res.iterations} steps, stopped: {res.stop_reason}"
          + (why if res.iterations == 0 else ""))
    print(f"  F {h['F'][0]:.5f} -> {h['F'][-1]:.5f} N,  M_ref/M {h['inv_M'][0]:.4f} -> {h['inv_M'][-1]:.4f},  "
          f"Q {h['Q'][0]:.4f} -> {h['Q'][-1]:.4f}")
    print(f"wrote {path}")
    return 0


def _cmd_evaluate(args) -> int:
    """``graspjax evaluate DIR``: physics validation of a sweep's grasps, into DIR/summary.json."""
    d = _sweep_dir(args.dir)
    if not (d / "summary.json").is_file():
        load_sweep_outputs(d)  # says what is missing, before anything is locked
    with OutputLock(d, "evaluate", ""):
        return _evaluate(args, d)


def _evaluate(args, d: pathlib.Path) -> int:
    summary, grasps = load_sweep_outputs(d)
    missing = [k for k in ("feasible", "q", "wrist", "objective") if k not in grasps]
    if missing:
        raise UsageError(f"{d / 'grasps.npz'}: not a sweep's grasps (no {', '.join(missing)})")
    n = len(grasps["objective"])
    cfg = config_from_dict(summary["config"], str(d / "summary.json"))
    nq = hand_from_config(cfg).n_q
    if grasps["q"].shape != (n, nq) or grasps["wrist"].shape != (n, 6) or grasps["feasible"].shape != (n,):
        raise UsageError(f"{d / 'grasps.npz'}: not a sweep's grasps (q {grasps['q'].shape}, wrist "
                         f"{grasps['wrist'].shape}, feasible {grasps['feasible'].shape} for {n} restarts)")
    prob = build_problem(cfg)
    feasible_analytic = np.asarray(grasps.get("feasible_analytic", grasps["feasible"]), bool)
    passed = grasps.get("contact_passed")
    if passed is None and tip_spheres(cfg):
        cc = cfg.contact_check
        hm = mjx_model.make_hand_mjx(prob.hand, prob.obj, unsupported=cc.unsupported, report_range=cc.report_range,
                                     penetration_tol=cc.penetration_tol, tip_gap_tol=cc.tip_gap_tol)
        passed = np.asarray(mjx_check.check_contacts(hm, prob.obj, grasps["q"], grasps["wrist"]).passed)
    selected = np.arange(len(feasible_analytic)) if args.all else np.flatnonzero(feasible_analytic)
    if selected.size == 0:
        raise UsageError(f"{d}: no analytically feasible grasp to simulate (use --all to simulate every restart)")
    params = cfg.physics
    if getattr(args, "protocol", None):
        params = dataclasses.replace(params, protocol=args.protocol)
    engine = physics.resolve_engine(getattr(args, "engine", None) or params.engine)
    mass = physics.protocol_mass(params, cfg.object.mass)
    print(f"graspjax evaluate: simulating {selected.size} grasps x 6 pushes in "
          f"{'C MuJoCo' if engine == 'c' else 'MJX on ' + jax.default_backend()} ({params.protocol} protocol)",
          file=sys.stderr)
    t0 = time.perf_counter()
    rep = physics.validate_grasps(prob.hand, prob.obj, mass, grasps["q"][selected], grasps["wrist"][selected],
                                  params, engine=engine, progress=PhysicsProgress(selected.size, engine))
    wall = time.perf_counter() - t0
    # best first, positions in `selected`: as the sweep ranks (graspjax.optimize.sweep.rank_grasps); an
    # output written before grasps.npz had "unresisted" ranks by objective alone
    unresisted = grasps["unresisted"][selected] if "unresisted" in grasps else np.zeros(selected.size, int)
    order = rank_grasps(np.ones(selected.size, bool), grasps["objective"][selected], unresisted)
    block = physics.physics_summary(rep, params, order=order)
    block["engine"], block["object_mass_kg"] = engine, mass
    block["validated_grasps_per_s"] = {"value": selected.size / wall, "wall_s": wall, "grasps": int(selected.size),
                                       "includes": "model build, squeeze targets and compilation (this call)"}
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
        print(f"  MJX check and physics: {block['mjx_and_physics_pass']} of {selected.size}; best {bk['k']} (ranked as the sweep ranks): "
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
