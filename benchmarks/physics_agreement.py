"""Issue 35: does the MJX physics test give C MuJoCo's verdict? Several objects, both modes.

    python -m benchmarks.physics_agreement [--sets default,cyl6,sphere,box] [--modes free,thesis]
                                           [--restarts 1024] [--max-grasps 400] [--batch W]
                                           [--force-time S] [--squeeze-time S] [--mjx-pairs P]
                                           [--mjx-iterations N] [--mjx-tolerance T] [--out DIR]
    python -m benchmarks.physics_agreement --merge A.json B.json ... [--out DIR]

For each object (``default``: the ⌀4 cm cylinder of the default sweep; ``cyl6``: configs/
ch4b_joint_cylinder_6cm.toml; ``sphere``: configs/sphere_4cm_push.toml; ``box``:
configs/box_4x6x8cm.toml) and mode (``free``: the configuration as shipped, non-penetration on,
10 mm fingertip spheres, after the MJX contact check; ``thesis``: the thesis' constraints only,
point fingertips, links may enter the object -- grasps that often fail the physics test, so that
both verdicts are in the set), a sweep of ``--restarts`` restarts (seed 0) gives its feasible
grasps (at most ``--max-grasps``, the first by restart index). Every grasp is simulated with the
six-push protocol (docs/checks-and-physics.md) by both engines on this host in this run
(:func:`graspjax.verify.physics.validate_grasps`: ``engine="c"`` on all cores, ``"mjx"`` in
batches of ``--batch`` worlds on JAX's device), and the verdicts compared: outcome (held /
dropped / unstable) per grasp and pass/fail per push. Every disagreeing grasp is listed with
both engines' displacements and rotations per push, its initial penetration (C, full model) and
the squeeze's friction use, so that the classes can be told apart (docs/checks-and-physics.md,
"Engines"). Every set carries the machine, device and commit it ran on. JSON:
benchmarks/results/physics_agreement_<backend>.json.

``--merge`` joins the sets of several such files (runs cut short by a GPU lease, say) into one,
each set keeping its own machine and commit, and recounts the totals from the sets (a set named
twice is an error).
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import jax
import numpy as np

from benchmarks._common import CONFIGS, device_info, log, machine_info, peak_memory, thesis_constraints, write_json

SETS = {"default": None, "cyl6": "ch4b_joint_cylinder_6cm.toml", "sphere": "sphere_4cm_push.toml",
        "box": "box_4x6x8cm.toml"}


def _outcome(rep) -> np.ndarray:
    """"held" / "dropped" / "unstable" per grasp (graspjax.verify.physics_check's outcome classes)."""
    from graspjax.verify.physics_check import OUTCOME_NAMES, outcomes

    return np.array([OUTCOME_NAMES[int(k)] for k in outcomes(rep)])


def _grasp_set(name: str, mode: str, restarts: int, max_grasps: int):
    """(config, problem, q, wrist, p_world_contact, R_world_contact, restarts, feasible count)."""
    import graspjax as gj
    from graspjax.io.config import load_config
    from graspjax.optimize.problem import build_problem
    from graspjax.verify.contact_check import apply_contact_check

    cfg = gj.SweepConfig() if SETS[name] is None else load_config(CONFIGS / SETS[name])
    if mode == "thesis":
        cfg = thesis_constraints(cfg)
    elif mode != "free":
        raise SystemExit(f"--modes: expected free or thesis, got {mode!r}")
    res = gj.sweep(cfg, restarts=restarts, seed=0, history=False)
    if mode == "free" and cfg.contact_check.enabled:
        res = apply_contact_check(res)
    idx = np.flatnonzero(res.feasible)[:max_grasps]
    prob = build_problem(res.config)
    return (res.config, prob, res.q[idx], res.wrist[idx], res.p_world_contact[idx], res.R_world_contact[idx], idx,
            int(np.sum(res.feasible)))


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sets", default="default,cyl6,sphere,box")
    ap.add_argument("--modes", default="free,thesis")
    ap.add_argument("--restarts", type=int, default=1024)
    ap.add_argument("--max-grasps", type=int, default=400)
    ap.add_argument("--batch", type=int, default=None, help="MJX worlds per chunk (default: the set's, at most 6144)")
    ap.add_argument("--force-time", type=float, default=None, help="[s] push duration (default: the protocol's)")
    ap.add_argument("--squeeze-time", type=float, default=None)
    ap.add_argument("--mjx-pairs", default=None, help="[physics] mjx_pairs for MJX: grasp or object (default: the config's)")
    ap.add_argument("--mjx-iterations", type=int, default=None, help="[physics] mjx_iterations (default: the config's)")
    ap.add_argument("--mjx-tolerance", type=float, default=None, help="[physics] mjx_tolerance (default: the config's)")
    ap.add_argument("--out", default=None)
    ap.add_argument("--merge", nargs="+", default=None, metavar="JSON", help="join these result files' sets")
    args = ap.parse_args(argv)
    if args.merge:
        return merge(args.merge, args.out)
    jax.config.update("jax_enable_x64", True)
    from graspjax.verify import physics

    rows = []
    t_run = time.perf_counter()
    for name in args.sets.split(","):
        for mode in args.modes.split(","):
            t0 = time.perf_counter()
            cfg, prob, q, wrist, pc, Rc, idx, n_feasible = _grasp_set(name, mode, args.restarts, args.max_grasps)
            sweep_s = time.perf_counter() - t0
            n = len(idx)
            if n == 0:
                log(f"{name}/{mode}: no feasible grasp in {args.restarts} restarts")
                rows.append({"set": name, "mode": mode, "grasps": 0, "feasible": n_feasible})
                continue
            params = cfg.physics
            for key, value in (("force_time", args.force_time), ("squeeze_time", args.squeeze_time),
                               ("mjx_pairs", args.mjx_pairs), ("mjx_iterations", args.mjx_iterations),
                               ("mjx_tolerance", args.mjx_tolerance)):
                if value is not None:
                    params = dataclasses.replace(params, **{key: value})
            mass = cfg.object.mass
            kw = {"p_world_contact": pc, "R_world_contact": Rc}
            rep_c = physics.validate_grasps(prob.hand, prob.obj, mass, q, wrist, params, engine="c", **kw)
            batch = args.batch or min(6 * n, 6144)
            rep_m = physics.validate_grasps(prob.hand, prob.obj, mass, q, wrist, params, engine="mjx", batch=batch,
                                            **kw)
            oc, om = _outcome(rep_c), _outcome(rep_m)
            disagree = np.flatnonzero(oc != om)
            row = {
                "set": name, "mode": mode, "label": cfg.problem.label, "restarts": args.restarts,
                "machine": machine_info(), "device": device_info(),
                "feasible": n_feasible, "grasps": n, "sweep_s": sweep_s,
                "c": {"outcomes": {k: int(np.sum(oc == k)) for k in ("held", "dropped", "unstable")},
                      "simulate_s": rep_c.timings["simulate_s"], "total_s": rep_c.timings["total_s"],
                      "threads": rep_c.timings["threads"]},
                "mjx": {"outcomes": {k: int(np.sum(om == k)) for k in ("held", "dropped", "unstable")},
                        "simulate_s": rep_m.timings["simulate_s"], "total_s": rep_m.timings["total_s"],
                        "compile_s": rep_m.timings["compile_s"], "batch": rep_m.timings["batch"],
                        "dtype": rep_m.timings["dtype"], "pairs": params.mjx_pairs,
                        "iterations": params.mjx_iterations, "tolerance": params.mjx_tolerance},
                "agreement": {"outcome": float(np.mean(oc == om)), "success": float(np.mean(rep_c.success == rep_m.success)),
                              "per_push": float(np.mean(rep_c.direction_ok == rep_m.direction_ok))},
                "disagreeing": [{"restart": int(idx[i]), "c": str(oc[i]), "mjx": str(om[i]),
                                 "c_displacement_m": rep_c.displacement[i].tolist(),
                                 "mjx_displacement_m": rep_m.displacement[i].tolist(),
                                 "c_rotation_rad": rep_c.rotation[i].tolist(),
                                 "mjx_rotation_rad": rep_m.rotation[i].tolist(),
                                 "initial_penetration_m": float(rep_c.initial_penetration[i]),
                                 "c_squeeze_friction_use": float(rep_c.squeeze_friction_use[i]),
                                 "mjx_squeeze_friction_use": float(rep_m.squeeze_friction_use[i]),
                                 "squeeze_clipped": (None if rep_c.squeeze_clipped is None
                                                     else bool(np.any(rep_c.squeeze_clipped[i])))}
                                for i in disagree],
            }
            rows.append(row)
            log(f"{name}/{mode}: {n} grasps, C {row['c']['outcomes']}, MJX {row['mjx']['outcomes']}, outcome agreement "
                f"{row['agreement']['outcome']:.3f} (C {rep_c.timings['simulate_s']:.1f} s, MJX "
                f"{rep_m.timings['simulate_s']:.1f} s of which compile {rep_m.timings['compile_s']:.1f} s)")
            payload = _payload(args, rows, time.perf_counter() - t_run)
            write_json(f"physics_agreement_{jax.default_backend()}", payload, args.out)  # as it goes
    payload = _payload(args, rows, time.perf_counter() - t_run)
    path = write_json(f"physics_agreement_{jax.default_backend()}", payload, args.out)
    print(_summary(payload))
    log(f"wrote {path}")
    return payload


def _totals(rows) -> tuple[dict, dict]:
    """(counts summed over the sets, {disagreement class: grasps}); a set's counts are its agreement
    fractions times its grasps and pushes."""
    total = {"grasps": 0, "outcome_equal": 0, "success_equal": 0, "pushes": 0, "push_equal": 0}
    classes: dict[str, int] = {}
    for row in rows:
        n = row.get("grasps", 0)
        if not n:
            continue
        a = row["agreement"]
        for k, v in (("grasps", n), ("outcome_equal", round(a["outcome"] * n)), ("success_equal", round(a["success"] * n)),
                     ("pushes", 6 * n), ("push_equal", round(a["per_push"] * 6 * n))):
            total[k] += v
        for d in row["disagreeing"]:
            key = f"C {d['c']}, MJX {d['mjx']}"
            classes[key] = classes.get(key, 0) + 1
    return total, classes


def _summary(payload) -> str:
    a = payload["agreement"]
    return (f"{payload['grasps']} grasps over {len(payload['sets'])} sets: outcome agreement {a['outcome']:.4f}, "
            f"success {a['success']:.4f}, per push {a['per_push']:.4f}; disagreements {payload['disagreement_classes']}")


def merge(paths, out=None) -> dict:
    """One result file from the sets of several (:func:`main`'s ``--merge``)."""
    import json

    rows, seen, wall = [], set(), 0.0
    for path in paths:
        data = json.loads(open(path).read())
        wall += float(data.get("wall_s") or 0.0)
        for row in data["sets"]:
            key = (row["set"], row["mode"])
            if key in seen:
                raise SystemExit(f"--merge: set {key[0]}/{key[1]} is in more than one file ({path})")
            seen.add(key)
            rows.append({**row, "machine": row.get("machine") or data["machine"], "device": row.get("device") or data["device"]})
    args = argparse.Namespace(restarts=sorted({r.get("restarts") for r in rows if r.get("restarts")}),
                              max_grasps=None, force_time=None, squeeze_time=None)
    payload = _payload(args, rows, wall)
    # the sets ran elsewhere: each row has its machine, device and commit; this host only merged
    for key in ("machine", "device", "memory"):
        payload.pop(key)
    payload["merged_on"] = machine_info()
    payload["merged_from"] = sorted({r["machine"]["graspjax_commit"] + " " + r["device"]["device_kind"] for r in rows})
    path = write_json("physics_agreement_" + rows[0]["device"]["platform"], payload, out)
    print(_summary(payload))
    log(f"wrote {path}")
    return payload


def _payload(args, rows, wall):
    total, classes = _totals(rows)
    g = max(total["grasps"], 1)
    return {"benchmark": "physics_agreement", "machine": machine_info(), "device": device_info(),
            "restarts_per_set": args.restarts, "max_grasps_per_set": args.max_grasps,
            "force_time_s": args.force_time, "squeeze_time_s": args.squeeze_time,
            "grasps": total["grasps"], "agreement": {"outcome": total["outcome_equal"] / g,
                                                     "success": total["success_equal"] / g,
                                                     "per_push": total["push_equal"] / max(total["pushes"], 1)},
            "disagreement_classes": classes, "sets": rows, "wall_s": wall, "memory": peak_memory()}


if __name__ == "__main__":
    main()
