"""Issue 5's study: how many analytically feasible grasps also pass the MJX contact check and the
MuJoCo physics test, with and without the optimizer's non-penetration constraints.

    python -m benchmarks.contact_physics [--restarts 1024] [--objects cyl4,cyl6,sph4] [--no-physics]
                                         [--modes penalty,no_penalty] [--chunk N] [--lanes L] [--out PATH]

For each object (⌀4 cm and ⌀6 cm cylinders, ⌀4 cm sphere; 4b joint-angle formulation, F alone,
10 mm fingertip spheres) and mode ("penalty" = non-penetration constraints on, the default;
"no_penalty" = the thesis' constraints with the same fingertip spheres; "penalty_push" = non-penetration
and the objective F + max_k F(f_k) over the six test pushes, ``[objective] disturbance = 1``): a sweep, the MJX check of
every restart (:func:`graspjax.verify.contact_check.apply_contact_check`) and the physics validation
(:func:`graspjax.verify.physics.validate_grasps`, C MuJoCo, six pushes) of every analytically feasible
restart. Reported: the fractions of analytically feasible grasps that pass MJX, physics and both,
and the same for the best k (by objective; the issue's goal: >= 90 % of the best k pass both).
JSON with machine and versions in benchmarks/results/contact_physics_<backend>.json.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import time

import jax

jax.config.update("jax_enable_x64", True)  # as every benchmark (graspjax.sweep runs in float64 anyway)

import numpy as np  # noqa: E402

from benchmarks._common import RESULTS, machine_info  # noqa: E402
from graspjax.io.files import write_json_atomic  # noqa: E402
from graspjax.verify import mjx_model, physics  # noqa: E402
from graspjax.io.config import load_config
from graspjax.io.config_checks import MAX_RESTARTS, ConfigError
from graspjax.verify.contact_check import apply_contact_check  # noqa: E402
from graspjax.optimize.problem import build_problem  # noqa: E402
from graspjax.optimize.sweep import sweep  # noqa: E402

CONFIGS = pathlib.Path(__file__).resolve().parents[1] / "configs"
OBJECTS = {
    "cyl4": ("ch4b_joint_cylinder_4cm.toml", {}, {}),
    "cyl6": ("ch4b_joint_cylinder_6cm.toml", {}, {}),
    # the ⌀4 cm sphere: the default 16 mm finger succession (eq. 4.5) spans 48 mm, more than the
    # sphere; 12 mm (36 mm in all) fits, as in the ch. 7 sphere experiment
    "sph4": ("ch4b_joint_cylinder_4cm.toml", {"type": "sphere", "radius": 0.02}, {"constraints": {"finger_gap": 0.012}}),
}


# mode "penalty_push": non-penetration on and z = F + wD max_k F(f_k) over the physics test's six
# pushes ([objective] disturbance, graspjax's addition to the thesis' objective)
PUSH_WEIGHT = 1.0
MODES = ("penalty", "no_penalty", "penalty_push")


def run_one(key: str, mode: str, restarts: int, seed: int, chunk: int | None, physics_test: bool = True,
            lanes: int = 0) -> dict:
    fname, obj, extra = OBJECTS[key]
    cfg = load_config(CONFIGS / fname)
    tables = {"sweep": {"restarts": restarts, "seed": seed}, "hand": {"fingertip_radius": 0.010},
              "problem": {"non_penetration": mode != "no_penalty"}}
    if lanes:  # stream the chunk's starts through this many lanes ([solver] lanes)
        tables["solver"] = {"lanes": lanes}
    if mode == "penalty_push":
        tables["objective"] = {"disturbance": PUSH_WEIGHT, "disturbance_accel": cfg.physics.force_accel}
    if obj:
        tables["object"] = obj
    tables.update(extra)
    try:
        cfg = cfg.replace(**tables)
    except ConfigError as exc:  # the ⌀4 cm sphere: the finger succession (eq. 4.5) does not fit on it
        return {"object": key, "config": fname, "object_override": obj, "config_override": extra, "mode": mode,
                "restarts": restarts, "seed": seed, "skipped": str(exc)}
    t0 = time.perf_counter()
    res = sweep(cfg, history=False, chunk=chunk)
    t_sweep = time.perf_counter() - t0
    ccfg = cfg.contact_check
    prob = build_problem(cfg)
    hm = mjx_model.make_hand_mjx(prob.hand, prob.obj, unsupported=ccfg.unsupported, report_range=ccfg.report_range,
                                 penetration_tol=ccfg.penetration_tol, tip_gap_tol=ccfg.tip_gap_tol)
    t0 = time.perf_counter()
    apply_contact_check(res, hand_mjx=hm)
    t_check_first = time.perf_counter() - t0  # includes compiling the MJX check
    t0 = time.perf_counter()
    res = apply_contact_check(res, hand_mjx=hm)  # the same HandMJX: compiled, the steady-state cost
    t_check = time.perf_counter() - t0
    cc = res.contact_check
    feas = cc["feasible_analytic"]
    mjx_ok = ~cc["collision"]
    row = {"object": key, "config": fname, "object_override": obj, "config_override": extra, "mode": mode,
           # main() admits only lanes below the chunk, so lanes > 0 means the starts were streamed
           "restarts": restarts, "seed": seed, "lanes": lanes or None,
           "analytically_feasible": int(feas.sum()), "analytically_feasible_fraction": float(feas.mean()),
           "sweep_s": t_sweep, "sweep_setup_s": res.timings["setup_s"], "sweep_compile_s": res.timings["compile_s"],
           "sweep_solve_s": res.timings["solve_s"],
           "mjx_check_s": t_check, "mjx_check_first_s": t_check_first, "analytic_pairs": cc["analytic_pairs"],
           "feasible_mjx_pass": int((feas & mjx_ok).sum()),
           "mjx_pass_of_feasible": float(mjx_ok[feas].mean()) if feas.any() else None,
           # feasible, MJX-checked grasps per second of solve + check, compilation excluded; the
           # sweep's setup (problem arrays, the random starts' rejection sampling, and the first
           # call's compilation of those helpers) separately, and in the second figure
           "feasible_mjx_pass_per_s": float((feas & mjx_ok).sum() / (res.timings["solve_s"] + t_check)),
           "feasible_mjx_pass_per_s_with_setup": float((feas & mjx_ok).sum()
                                                       / (res.timings["setup_s"] + res.timings["solve_s"] + t_check))}
    idx = np.flatnonzero(feas)
    if idx.size and physics_test:
        t0 = time.perf_counter()
        rep = physics.validate_grasps(prob.hand, prob.obj, cfg.object.mass, res.q[idx], res.wrist[idx], cfg.physics)
        t_phys = time.perf_counter() - t0
        both = mjx_ok[idx] & rep.success
        order = np.argsort(res.objective[idx], kind="stable")
        k = min(cfg.physics.best_k, idx.size)
        F = res.components[idx, 0]
        row.update({
            "physics_pass_of_feasible": float(rep.success.mean()),
            "both_pass_of_feasible": float(both.mean()), "best_k": k, "best_k_both_pass": float(both[order[:k]].mean()),
            "best_F_N": float(F.min()), "best_F_N_both_pass": float(F[both].min()) if both.any() else None,
            "median_F_N_feasible": float(np.median(F)),
            "physics_failures_per_direction": {d: int((~rep.direction_ok[:, j]).sum()) for j, d in enumerate(physics.DIRECTIONS)},
            "max_initial_penetration_m": float(np.max(rep.initial_penetration)),
            "physics_s": t_phys, "physics_grasps_per_s": idx.size / t_phys,
        })
    return row


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--restarts", type=int, default=1024)
    ap.add_argument("--objects", default="cyl4,cyl6,sph4")
    ap.add_argument("--modes", default="penalty,no_penalty")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--chunk", type=int, default=None)
    ap.add_argument("--no-physics", action="store_true", help="skip the physics test (sweep + MJX check only)")
    ap.add_argument("--lanes", type=int, default=0,
                    help="stream each chunk's starts through this many lanes ([solver] lanes; 0: one lane per start)")
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    if not 0 <= args.lanes <= MAX_RESTARTS:  # here, not in run_one, whose ConfigError means "skip this object"
        ap.error(f"--lanes must be between 0 and {MAX_RESTARTS:,}, got {args.lanes}")
    chunk = min(args.restarts, 256) if args.chunk is None else args.chunk  # sweep's default chunk
    if args.lanes and args.lanes >= chunk:  # al_solve streams only when 0 < lanes < the chunk
        ap.error(f"--lanes {args.lanes} streams nothing: it must be below the chunk ({chunk}; set --chunk)")
    bad = [m for m in args.modes.split(",") if m not in MODES] + [o for o in args.objects.split(",") if o not in OBJECTS]
    if bad:
        ap.error(f"unknown mode or object {bad[0]!r}: modes {', '.join(MODES)}; objects {', '.join(OBJECTS)}")
    out = pathlib.Path(args.out) if args.out else RESULTS / f"contact_physics_{jax.default_backend()}.json"
    rows, info = [], machine_info()
    for key in args.objects.split(","):
        for mode in args.modes.split(","):
            row = run_one(key, mode, args.restarts, args.seed, args.chunk, physics_test=not args.no_physics,
                          lanes=args.lanes)
            rows.append(row)
            print(json.dumps(row), flush=True)
            write_json_atomic(out, {"machine": info, "rows": rows})
    print(f"\n{'object':6s} {'mode':12s} {'N':>5s} {'feasible':>8s} {'MJX ok':>7s} {'phys ok':>7s} {'both':>6s} "
          f"{'best-k':>6s} {'best F':>7s}")
    for r in rows:
        if "skipped" in r:
            print(f"{r['object']:6s} {r['mode']:12s} skipped: {r['skipped']}")
            continue
        g = lambda k: float("nan") if r.get(k) is None else r[k]  # noqa: E731
        print(f"{r['object']:6s} {r['mode']:12s} {r['restarts']:5d} {r['analytically_feasible_fraction']:8.3f} "
              f"{g('mjx_pass_of_feasible'):7.3f} {g('physics_pass_of_feasible'):7.3f} {g('both_pass_of_feasible'):6.3f} "
              f"{g('best_k_both_pass'):6.3f} {g('best_F_N'):7.4f}")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
