"""Non-penetration by graspjax's analytic distances vs MJX's own collision distances (issue 5).

The same sweep (thesis 4b on the ⌀4 cm cylinder, 10 mm fingertips, non-penetration on) is run
twice from the same random starts: with ``problem.clearance = "analytic"`` (the default: exact
capsule/box distances, graspjax.grasp.clearance) and with ``"mjx"`` (the distances of MuJoCo MJX's
collision functions on the check model, graspjax.verify.mjx_check.clearance_distances). Every grasp is
judged by the same independent checks (analytic clearances, check_grasps) and by the MJX contact
check; the JSON gives compile and solve time, feasible fractions, the MJX pass rate and F.

    python -m benchmarks.mjx_constraint [--restarts 8] [--chunk N] [--out FILE]
"""
from __future__ import annotations

import argparse
import json
import pathlib
import time

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

from benchmarks._common import RESULTS, machine_info  # noqa: E402
from graspjax.io.config import load_config  # noqa: E402
from graspjax.verify.contact_check import apply_contact_check  # noqa: E402
from graspjax.optimize.sweep import sweep  # noqa: E402
from graspjax.io.files import write_json_atomic  # noqa: E402

CONFIG = pathlib.Path(__file__).resolve().parents[1] / "configs" / "ch4b_joint_cylinder_4cm.toml"


def run_one(clearance: str, restarts: int, seed: int, chunk: int | None) -> dict:
    cfg = load_config(CONFIG).replace(sweep={"restarts": restarts, "seed": seed}, hand={"fingertip_radius": 0.010},
                                      problem={"non_penetration": True, "clearance": clearance})
    t0 = time.perf_counter()
    res = sweep(cfg, history=False, chunk=chunk)
    wall = time.perf_counter() - t0
    checked = apply_contact_check(res)
    feas = checked.contact_check["feasible_analytic"]
    mjx_ok = ~checked.contact_check["collision"]
    F = res.components[:, 0]
    return {"clearance": clearance, "config": CONFIG.name, "restarts": restarts, "seed": seed,
            "compile_s": res.timings["compile_s"], "solve_s": res.timings["solve_s"], "wall_s": wall,
            "solve_s_per_restart": res.timings["solve_s"] / restarts,
            "feasible_fraction": float(feas.mean()), "feasible_and_mjx_pass_fraction": float((feas & mjx_ok).mean()),
            "mjx_pass_of_feasible": float(mjx_ok[feas].mean()) if feas.any() else None,
            "best_F_N": float(F[feas].min()) if feas.any() else None,
            "median_F_N_feasible": float(np.median(F[feas])) if feas.any() else None,
            "median_iterations": float(np.median(res.inner_iterations)),
            "status_counts": {k: int(v) for k, v in zip(("converged", "infeasible", "max_iterations", "nan"),
                                                        np.bincount(res.status, minlength=4)[:4])}}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--restarts", type=int, default=8)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--chunk", type=int, default=None)
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    out = pathlib.Path(args.out) if args.out else RESULTS / f"mjx_constraint_{jax.default_backend()}.json"
    rows, info = [], machine_info()
    for clearance in ("analytic", "mjx"):
        rows.append(run_one(clearance, args.restarts, args.seed, args.chunk))
        print(json.dumps(rows[-1]), flush=True)
        write_json_atomic(out, {"machine": info, "rows": rows})
    print(f"\n{'clearance':9s} {'N':>5s} {'feasible':>8s} {'+MJX ok':>8s} {'best F':>8s} {'compile':>8s} {'solve':>8s}")
    for r in rows:
        print(f"{r['clearance']:9s} {r['restarts']:5d} {r['feasible_fraction']:8.3f} {r['feasible_and_mjx_pass_fraction']:8.3f} "
              f"{(r['best_F_N'] or float('nan')):8.4f} {r['compile_s']:8.1f} {r['solve_s']:8.1f}")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
