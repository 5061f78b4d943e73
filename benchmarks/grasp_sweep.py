"""The reproduction table of issue 4: every thesis experiment, under the thesis' constraints and
with non-penetration on, from many random restarts; and the bilevel formulation against the
thesis' single-level λ formulation.

    python -m benchmarks.grasp_sweep [--restarts 1024] [--experiments 4a,4b,4b6,5,6,6s]
                                     [--modes thesis,physical] [--bilevel-restarts 64] [--chunk N]
                                     [--physics-best 10] [--cpu-devices N]

"thesis" = the thesis' constraints only (point fingertips, links may pass through the object:
a reproduction, docs/model.md §5); "physical" = the configs as shipped (10 mm fingertip spheres, every
link, the palm and the other fingers clear). Each row's best ``--physics-best`` feasible grasps
(by objective) also go through the physics validation (:func:`graspjax.verify.physics.validate_grasps`:
C MuJoCo, the squeeze and the six pushes), in both modes: in thesis mode that measures how many
of the reproduction's grasps would hold with real links (where links pass through the object,
few do). Prints a table and writes benchmarks/results/grasp_sweep_<backend>.json with the
machine and versions. Speed figures are medians of one run per row (compile time separate);
compare rows of the same run only.
"""
from __future__ import annotations

import argparse
import json
import pathlib
import time

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import graspjax  # noqa: E402
from benchmarks._common import CONFIGS, FLOOR, RESULTS, machine_info, thesis_constraints  # noqa: E402
from benchmarks._table import physics_held  # noqa: E402
from graspjax.verify import physics  # noqa: E402
from graspjax.io.config import load_config  # noqa: E402
from graspjax.optimize.problem import build_problem  # noqa: E402
from graspjax.io.files import write_json_atomic  # noqa: E402

EXPERIMENTS = {
    "4a": ("ch4a_surface_cylinder_4cm.toml", "F ≈ 1.65 N after ~70 iterations (with an M term)"),
    "4b": ("ch4b_joint_cylinder_4cm.toml", "F ≈ 2.2 N after ~70 iterations"),
    "4b6": ("ch4b_joint_cylinder_6cm.toml", "(no thesis figure; the ⌀6 cm cylinder of ch. 5/7)"),
    "5": ("ch5_synergy_cylinder_6cm.toml", "F ≈ 1.5 N after ~90 iterations"),
    "6": ("ch6_task_cylinder_4cm.toml", "qualitative (Figs. 6.2-6.6)"),
    "6s": ("ch6_task_synergy_cylinder_4cm.toml", "qualitative: the synergistic hand converges more slowly"),
}


def physics_of_best(cfg, res, k: int) -> dict:
    """The physics validation of the ``k`` best feasible grasps of a sweep (by objective)."""
    idx = np.flatnonzero(res.feasible)
    if k <= 0 or idx.size == 0:
        return {"physics_best_k": 0}
    top = idx[np.argsort(res.objective[idx], kind="stable")[:k]]
    prob = build_problem(cfg)
    t0 = time.perf_counter()
    rep = physics.validate_grasps(prob.hand, prob.obj, cfg.object.mass, res.q[top], res.wrist[top], cfg.physics)
    t = time.perf_counter() - t0
    return {"physics_best_k": int(top.size), "physics_pass_best_k": float(rep.success.mean()),
            "physics_best_pass_F_N": (float(res.components[top[rep.success], 0].min()) if rep.success.any() else None),
            "physics_max_initial_penetration_m": float(np.max(rep.initial_penetration)),
            "physics_s": t, "physics_grasps_per_s": top.size / t}


def run_one(cfg, chunk, physics_best: int = 0, devices=None):
    res = graspjax.sweep(cfg, history=False, chunk=chunk, devices=devices)
    feas = res.feasible
    F = res.components[:, 0]
    row = {
        "restarts": int(feas.shape[0]),
        "feasible_fraction": float(feas.mean()),
        "best_F_N": float(F[feas].min()) if feas.any() else None,
        "median_F_N_feasible": float(np.median(F[feas])) if feas.any() else None,
        "best_objective": float(res.objective[feas].min()) if feas.any() else None,
        "median_iterations": float(np.median(res.inner_iterations)),
        "median_iterations_feasible": float(np.median(res.inner_iterations[feas])) if feas.any() else None,
        "iteration_bound": cfg.solver.outer_iterations * cfg.solver.inner_iterations,
        "status_counts": {n: int(np.sum(res.status == k)) for k, n in enumerate(graspjax.ALStatus.names())},
        "setup_s": res.timings["setup_s"],
        "compile_s": res.timings["compile_s"],
        "solve_s": res.timings["solve_s"],
        "restarts_per_s": float(feas.shape[0] / max(res.timings["solve_s"], 1e-9)),
    }
    if cfg.object.type == "cylinder" and abs(cfg.object.radius - 0.02) < 1e-12:
        row["fraction_at_floor_0.1pct"] = float(np.mean(feas & (F <= FLOOR * 1.001)))
    row.update(physics_of_best(cfg, res, physics_best))
    return row


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--restarts", type=int, default=1024)
    ap.add_argument("--experiments", default=",".join(EXPERIMENTS))
    ap.add_argument("--modes", default="thesis,physical")
    ap.add_argument("--bilevel-restarts", type=int, default=64, help="0 to skip the bilevel comparison")
    ap.add_argument("--chunk", type=int, default=None)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--physics-best", type=int, default=10,
                    help="physics-validate each row's best N feasible grasps (0: none)")
    ap.add_argument("--cpu-devices", default=None, metavar="all|N",
                    help="on a CPU, spread each sweep's chunks over N CPU devices (graspjax sweep --devices)")
    ap.add_argument("--out", default=None, help="JSON path (default benchmarks/results/grasp_sweep_<backend>.json)")
    args = ap.parse_args(argv)
    if args.physics_best < 0:
        ap.error("--physics-best must be >= 0")
    devices = None
    if args.cpu_devices is not None:
        from graspjax.optimize.sharding import request_cpu_devices

        try:
            request_cpu_devices(args.cpu_devices)
        except ValueError as exc:
            ap.error(f"--cpu-devices: {exc}")
        devices = "all"
    rows = []
    out = pathlib.Path(args.out) if args.out else RESULTS / f"grasp_sweep_{jax.default_backend()}.json"
    info = machine_info()

    def save():
        write_json_atomic(out, {"machine": info, "floor_N": FLOOR, "rows": rows})

    def mode_cfg(cfg, mode):
        return thesis_constraints(cfg) if mode == "thesis" else cfg

    for key in [k for k in args.experiments.split(",") if k]:
        fname, thesis_figure = EXPERIMENTS[key]
        for mode in args.modes.split(","):
            cfg = mode_cfg(load_config(CONFIGS / fname), mode).replace(sweep={"restarts": args.restarts, "seed": args.seed})
            row = {"experiment": key, "config": fname, "mode": mode, "thesis_figure": thesis_figure,
                   **run_one(cfg, args.chunk, args.physics_best, devices)}
            rows.append(row)
            print(json.dumps(row), flush=True)
            save()
    if args.bilevel_restarts > 0:
        for mode in args.modes.split(","):
            for fname in ("ch4a_surface_cylinder_4cm.toml", "bilevel_cylinder_4cm.toml"):
                cfg = mode_cfg(load_config(CONFIGS / fname), mode).replace(
                    sweep={"restarts": args.bilevel_restarts, "seed": args.seed + 1})
                row = {"experiment": "bilevel-vs-single", "config": fname, "mode": mode,
                       **run_one(cfg, args.chunk, args.physics_best, devices)}
                rows.append(row)
                print(json.dumps(row), flush=True)
                save()
    print(f"\n{'exp':5s} {'mode':9s} {'N':>5s} {'feasible':>8s} {'best F':>8s} {'median F':>8s} {'at floor':>8s} "
          f"{'med it':>6s} {'compile':>7s} {'solve':>7s} {'physics':>9s}")
    for r in rows:
        fl = r.get("fraction_at_floor_0.1pct")
        print(f"{r['experiment'][:5]:5s} {r['mode']:9s} {r['restarts']:5d} {r['feasible_fraction']:8.3f} "
              f"{(r['best_F_N'] or float('nan')):8.4f} {(r['median_F_N_feasible'] or float('nan')):8.4f} "
              f"{'' if fl is None else f'{fl:.3f}':>8s} {r['median_iterations']:6.0f} {r['compile_s']:7.1f} {r['solve_s']:7.1f}"
              f" {physics_held(r):>9s}"
              + ("  " + r["config"] if r["experiment"] == "bilevel-vs-single" else ""))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
