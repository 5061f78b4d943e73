"""Issue 38: hands from MJCF files through the whole sweep.

    python -m benchmarks.file_hands [--restarts 1024] [--chunk N] [--best-k 10] [--parts dlr,allegro] [--out DIR]

``dlr``: the default sweep (4b, collision-free, ⌀4 cm cylinder) with the built-in DLR/HIT II and with
the same hand loaded from the MJCF file ``graspjax mjcf`` writes (``[hand] mjcf``), same seed and
restarts: feasible counts, best F, how many restarts end with the same status and feasibility, and the
largest differences of objective, q and wrist between the two (the arithmetic differs: closed-form
planar chain against a product of rotations, so the lanes' iterates drift apart at rounding level and
may end in different local optima).

``allegro``: ``configs/allegro_cylinder_4cm.toml``, ``allegro_cylinder_6cm.toml``, ``allegro_sphere_4cm.toml``:
feasible fraction (after the MJX contact check), best F, MJX pass of the analytically feasible, and the
C physics test (six pushes, the configuration's protocol) of the best ``--best-k`` feasible grasps
as the product ranks them (those resisting all six test pushes first). JSON: benchmarks/results/file_hands_<backend>_<restarts>.json with the machine block.
"""

from __future__ import annotations

import argparse
import pathlib
import tempfile

import numpy as np

from benchmarks._common import (
    CONFIGS,
    best_k_physics,
    checked_sweep,
    device_info,
    log,
    machine_info,
    sweep_row,
    write_json,
)

ALLEGRO = ("allegro_cylinder_4cm.toml", "allegro_cylinder_6cm.toml", "allegro_sphere_4cm.toml")


def _dlr(restarts: int, chunk: int | None) -> dict:
    import graspjax as gj
    from graspjax.verify.mjcf import write_hand_mjcf

    base = gj.SweepConfig()
    with tempfile.TemporaryDirectory() as tmp:
        path = write_hand_mjcf(pathlib.Path(tmp) / "dlr_hit2.xml", gj.dlr_hit2(base.hand.fingertip_radius))
        runs = {}
        for name, cfg in (("builtin", base), ("file", base.replace(hand={"mjcf": str(path)}))):
            log(f"dlr {name}: {restarts} restarts")
            runs[name] = checked_sweep(cfg, restarts, chunk)
    a, b = runs["builtin"][0], runs["file"][0]
    out = {name: sweep_row(r, w) for name, (r, w) in runs.items()}

    def diff(x, y):
        x, y = np.asarray(x, np.float64), np.asarray(y, np.float64)
        both = np.isfinite(x) & np.isfinite(y)
        return float(np.max(np.abs(x - y)[both])) if both.any() else 0.0

    same_status = np.asarray(a.grasp_status) == np.asarray(b.grasp_status)
    out["compare"] = {"same_status": int(same_status.sum()), "same_feasible": int(np.sum(a.feasible == b.feasible)),
                      "bit_identical_x": int(np.sum(np.all(np.asarray(a.x) == np.asarray(b.x), axis=1))),
                      "max_abs_objective_diff": diff(a.objective, b.objective),
                      "max_abs_q_diff_rad": diff(a.q, b.q), "max_abs_wrist_diff": diff(a.wrist, b.wrist),
                      "same_best": bool(a.best == b.best)}
    both = np.asarray(a.feasible, bool) & np.asarray(b.feasible, bool)
    if both.any():
        out["compare"]["max_abs_objective_diff_both_feasible"] = diff(np.asarray(a.objective)[both],
                                                                       np.asarray(b.objective)[both])
    return out


def _allegro(restarts: int, chunk: int | None, best_k: int, save=lambda part: None, configs=ALLEGRO) -> dict:
    from graspjax.io.config import load_config
    from graspjax.optimize.problem import build_problem
    from graspjax.optimize.sweep import rank_grasps

    out = {}
    for name in configs:
        cfg = load_config(CONFIGS / name)
        log(f"{name}: {restarts} restarts")
        res, wall = checked_sweep(cfg, restarts, chunk)
        row = sweep_row(res, wall)
        cc = res.contact_check
        fa = np.asarray(cc["feasible_analytic"], bool)
        row["mjx_pass_of_feasible_analytic"] = int(np.sum(fa & ~np.asarray(cc["collision"], bool)))
        # the best ten as the product ranks them (graspjax.optimize.sweep.rank_grasps): those whose
        # contacts resist all six test pushes first, each group by objective
        top = rank_grasps(res.feasible, res.objective, res.unresisted)[:best_k]
        row["resist_all_six_of_feasible"] = int(np.sum(np.asarray(res.feasible, bool) & (np.asarray(res.unresisted) == 0)))
        if top.size:
            row["physics_best_k"] = best_k_physics(cfg, build_problem(cfg), res, top)
        out[name] = row
        save(out)  # each object's row as soon as it is measured
    return out


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--restarts", type=int, default=1024)
    ap.add_argument("--chunk", type=int, default=None)
    ap.add_argument("--best-k", type=int, default=10)
    ap.add_argument("--parts", default="dlr,allegro")
    ap.add_argument("--configs", default=",".join(ALLEGRO), help="the Allegro configurations (configs/)")
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    import jax

    jax.config.update("jax_enable_x64", True)  # as every benchmark (graspjax.sweep runs in float64 anyway)
    payload = {"machine": machine_info(), "device": device_info(), "restarts": args.restarts, "seed": 0}
    parts = args.parts.split(",")
    name = f"file_hands_{jax.default_backend()}_{args.restarts}"
    if "allegro" in parts:
        payload["allegro"] = _allegro(args.restarts, args.chunk, args.best_k,
                                      save=lambda part: write_json(name, {**payload, "allegro": part}, args.out),
                                      configs=tuple(args.configs.split(",")))
    if "dlr" in parts:
        payload["dlr_builtin_vs_file"] = _dlr(args.restarts, args.chunk)
    path = write_json(name, payload, args.out)
    log(f"wrote {path}")
    return payload


if __name__ == "__main__":
    main()
