"""Run-to-run reproducibility of one sweep on this device: the same sweep in separate processes.

Runs the 4b sweep with the non-penetration constraints (⌀4 cm cylinder, 10 mm fingertips, the
``contact_physics`` set-up) ``--runs`` times, each in a fresh Python process with no compile
cache, and compares the final decision vectors bit for bit. On a CPU they agree; on a GPU a
scatter-add with repeated indices, or a kernel that autotuning picks differently in another
process, sums in another order and the restarts drift apart. With ``--deterministic-ops`` the
runs are repeated with ``XLA_FLAGS=--xla_gpu_deterministic_ops=true`` as well.

Per variant the JSON row has, for every run, the feasible count and the best objective, and
against the first run the number of restarts whose ``x`` differs in any bit, the largest
|Δx| and the number whose feasibility flips. Writes
``benchmarks/results/reproducibility_<backend>_<restarts>.json``.

    python -m benchmarks.reproducibility                       # 256 restarts, 2 runs
    python -m benchmarks.reproducibility --restarts 4096 --deterministic-ops
"""

from __future__ import annotations

import argparse
import os
import pathlib
import subprocess
import sys
import tempfile
import time

import numpy as np

CONFIG = pathlib.Path(__file__).resolve().parents[1] / "configs" / "ch4b_joint_cylinder_4cm.toml"
DETERMINISTIC = "--xla_gpu_deterministic_ops=true"


def _child(path: str, restarts: int, chunk: int, seed: int) -> None:
    import graspjax as gj
    from graspjax.io.config import load_config

    cfg = load_config(CONFIG).replace(sweep={"restarts": restarts, "seed": seed},
                                      hand={"fingertip_radius": 0.010}, problem={"non_penetration": True})
    res = gj.sweep(cfg, chunk=chunk, history=False)
    tmp = path + ".tmp.npz"
    np.savez(tmp, x=res.x, feasible=res.feasible, objective=res.objective,
             compile_s=res.timings["compile_s"], solve_s=res.timings["solve_s"])
    os.replace(tmp, path)


def _compare(runs: list[dict]) -> dict:
    first = runs[0]
    out = []
    for r in runs:
        differ = np.any(r["x"].view(np.uint64) != first["x"].view(np.uint64), axis=1)
        feas = r["feasible"].astype(bool)
        obj = np.where(feas, r["objective"], np.inf)
        out.append({
            "feasible": int(feas.sum()),
            "best_objective": float(obj.min()) if feas.any() else None,
            "compile_s": float(r["compile_s"]), "solve_s": float(r["solve_s"]),
            "restarts_differing_from_run0": int(differ.sum()),
            "max_abs_dx_from_run0": float(np.max(np.abs(r["x"] - first["x"]))),
            "feasibility_flips_from_run0": int(np.sum(feas != first["feasible"].astype(bool))),
        })
    return {"runs": out, "bit_identical": all(o["restarts_differing_from_run0"] == 0 for o in out)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--restarts", type=int, default=256)
    ap.add_argument("--chunk", type=int, default=None, help="restarts per compiled batch (default: all)")
    ap.add_argument("--runs", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--deterministic-ops", action="store_true",
                    help=f"also repeat the runs with XLA_FLAGS={DETERMINISTIC}")
    ap.add_argument("--out", default=None, help="folder for the JSON (default benchmarks/results)")
    ap.add_argument("--child", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    chunk = args.chunk or args.restarts
    if args.restarts < 1 or chunk < 1 or args.runs < 2:
        ap.error("--restarts and --chunk must be >= 1 and --runs >= 2")
    if args.child:
        _child(args.child, args.restarts, chunk, args.seed)
        return 0

    import jax

    from benchmarks._common import machine_info, write_json

    variants = [("default", os.environ.get("XLA_FLAGS", ""))]
    if args.deterministic_ops:
        variants.append(("deterministic_ops", (os.environ.get("XLA_FLAGS", "") + " " + DETERMINISTIC).strip()))
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name, flags in variants:
            runs = []
            for i in range(args.runs):
                path = os.path.join(tmp, f"{name}_{i}.npz")
                env = dict(os.environ, XLA_FLAGS=flags)
                # no persistent compile cache (sweep() itself turns none on): each run compiles
                # and autotunes anew instead of loading run 0's executable
                env.pop("JAX_COMPILATION_CACHE_DIR", None)
                t0 = time.perf_counter()
                cmd = [sys.executable, "-m", "benchmarks.reproducibility", "--child", path,
                       "--restarts", str(args.restarts), "--chunk", str(chunk), "--seed", str(args.seed)]
                proc = subprocess.run(cmd, env=env, capture_output=True, text=True)
                if proc.returncode != 0:
                    print(proc.stderr[-2000:], file=sys.stderr)
                    raise SystemExit(f"run {i} of {name} failed with exit {proc.returncode}")
                with np.load(path) as z:
                    runs.append({k: z[k] for k in z.files})
                print(f"{name} run {i}: {int(runs[-1]['feasible'].sum())}/{args.restarts} feasible "
                      f"({time.perf_counter() - t0:.1f} s)", flush=True)
            row = {"variant": name, "xla_flags": flags, **_compare(runs)}
            print(f"{name}: bit-identical {row['bit_identical']}; differing restarts "
                  f"{[r['restarts_differing_from_run0'] for r in row['runs']]}", flush=True)
            rows.append(row)
    payload = {"machine": machine_info(), "restarts": args.restarts, "chunk": chunk, "seed": args.seed,
               "problem": "4b, non-penetration, cylinder d=4 cm, fingertip r=10 mm", "rows": rows}
    path = write_json(f"reproducibility_{jax.default_backend()}_{args.restarts}", payload, args.out)
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
