"""Issue 36: the solver's levers on the default collision-free sweep, one at a time, same starts.

    python -m benchmarks.solver_levers [--restarts 32] [--levers base,bfgs,...] [--config FILE]
                                       [--chunk N] [--repeats K] [--out DIR]

On a GPU give the whole batch as one chunk (``--restarts 16384 --chunk 16384``): the default chunk
is 256 restarts, run one after another.

Each lever is one change of the ``[solver]`` table against the shipped default (``base``); every
variant solves the same random starts (seed 0) in one process, after a warm-up solve that takes the
compilation out of the timing. Per variant the JSON and the table give: feasible restarts (the
sweep's checks, analytically, without the MJX check), how many of those passed the KKT test
(``converged``: relative stationarity and complementarity <= ``kkt_tol``, docs/solver.md), the
distribution of L-BFGS/BFGS steps per restart (median, 90th percentile, largest: the work that a
batch waits for is the largest), the median KKT stationarity of the feasible restarts, the best F,
and the solve time (median of ``--repeats`` solves). A lever that does not move a figure is kept in
the file as measured (the issue asks for both). JSON:
benchmarks/results/solver_levers_<backend>_<restarts>[_<config file's stem>].json.

Levers (``--levers``, comma-separated):
  base        the shipped [solver] table
  bfgs        direction = "bfgs": dense BFGS inner steps instead of L-BFGS (memory 10)
  bfgs_long   dense BFGS with twice the inner steps (the work bound 2 x 1 200)
  long        L-BFGS with twice the inner steps
"""

from __future__ import annotations

import argparse
import pathlib
import statistics
import time

import jax
import numpy as np

from benchmarks._common import device_info, log, machine_info, write_json

LEVERS = {
    "base": {},
    "bfgs": {"direction": "bfgs"},
    "bfgs_long": {"direction": "bfgs", "inner_iterations": 600},
    "long": {"inner_iterations": 600},
}


def _row(res, solve_s: list[float]) -> dict:
    feas = np.asarray(res.feasible, bool)
    steps = np.asarray(res.inner_iterations)
    conv = feas & (np.asarray(res.kkt_stationarity) <= res.kkt_tol) & (np.asarray(res.kkt_complementarity) <= res.kkt_tol)
    F = np.asarray(res.objective)
    stat = np.asarray(res.kkt_stationarity)[feas]
    return {
        "restarts": int(feas.size), "feasible": int(feas.sum()), "kkt_converged": int(conv.sum()),
        "steps": {"median": float(np.median(steps)), "p90": float(np.percentile(steps, 90)), "max": int(steps.max())},
        "steps_converged_median": float(np.median(steps[conv])) if conv.any() else None,
        "kkt_stationarity_median_feasible": float(np.median(stat)) if stat.size else None,
        "best_F": float(np.min(F[feas])) if feas.any() else None,
        "solve_s": statistics.median(solve_s), "solve_s_all": solve_s,
        "feasible_per_s": float(feas.sum()) / statistics.median(solve_s),
    }


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--restarts", type=int, default=32)
    ap.add_argument("--levers", default="base,bfgs")
    ap.add_argument("--config", default=None, help="a configuration file (default: the built-in default sweep)")
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--chunk", type=int, default=None, help="restarts per compiled batch (default: graspjax.sweep's, 256)")
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    jax.config.update("jax_enable_x64", True)
    import graspjax as gj
    from graspjax.io.config import load_config

    base = gj.SweepConfig() if args.config is None else load_config(args.config)
    base = base.replace(contact_check={"enabled": False})
    rows = {}
    for name in args.levers.split(","):
        if name not in LEVERS:
            raise SystemExit(f"--levers: unknown lever {name!r} (known: {', '.join(LEVERS)})")
        cfg = base.replace(solver=LEVERS[name])
        t0 = time.perf_counter()
        kw = {"restarts": args.restarts, "seed": 0, "history": False, "chunk": args.chunk}
        gj.sweep(cfg, **kw)  # compiles
        warm_s = time.perf_counter() - t0
        times, res = [], None
        for _ in range(args.repeats):
            res = gj.sweep(cfg, **kw)
            times.append(res.timings["solve_s"])
        rows[name] = {"solver": LEVERS[name], "first_run_s": warm_s, **_row(res, times)}
        r = rows[name]
        log(f"{name}: feasible {r['feasible']}/{r['restarts']}, KKT-converged {r['kkt_converged']}, steps median "
            f"{r['steps']['median']:.0f} p90 {r['steps']['p90']:.0f} max {r['steps']['max']}, stationarity "
            f"{r['kkt_stationarity_median_feasible']}, best F {r['best_F']}, solve {r['solve_s']:.2f} s")
        payload = {"benchmark": "solver_levers", "machine": machine_info(), "device": device_info(),
                   "config": args.config or "default", "restarts": args.restarts, "chunk": args.chunk, "seed": 0,
                   "levers": rows}
        stem = "" if args.config is None else "_" + pathlib.Path(args.config).stem
        path = write_json(f"solver_levers_{jax.default_backend()}_{args.restarts}{stem}", payload, args.out)
    print(f"{'lever':<10} {'feasible':>8} {'KKT':>5} {'steps med/p90/max':>20} {'stationarity':>12} {'best F':>10} {'solve s':>8}")
    for name, r in rows.items():
        st = r["steps"]
        print(f"{name:<10} {r['feasible']:>8} {r['kkt_converged']:>5} {st['median']:>8.0f}/{st['p90']:.0f}/{st['max']:<6} "
              f"{r['kkt_stationarity_median_feasible'] or float('nan'):>12.2e} {r['best_F'] or float('nan'):>10.6f} {r['solve_s']:>8.2f}")
    log(f"wrote {path}")
    return payload


if __name__ == "__main__":
    main()
