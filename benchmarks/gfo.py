"""Grasp-force optimization throughput: batched ``solve_gfo`` vs Clarabel, one problem at a time.

The reference is Clarabel through its own Python API (no cvxpy in the loop), on the same
random 5-contact cylinder grasps, one core, in the same run; graspjax is timed per batch with
compile time separately. In float64 the rows time the opt-in block-elimination Newton solve
(``graspjax.solvers.socp.NEWTON_SOLVE = "structured"``) and, in the same run, the default dense LU
of the 43 × 43 scaled KKT system as its baseline (``dense_*`` fields; docs/solver.md). Writes
``benchmarks/results/gfo_<backend>_<dtype>.json``.

    python -m benchmarks.gfo                       # batches 1 ... 65536, float64
    python -m benchmarks.gfo --float32 --batches 1,4096
"""
from __future__ import annotations

import argparse
import sys
import time

import jax

from benchmarks._common import machine_info, time_jitted, write_json


def _clarabel_solve_all(G_all, w, mu):
    """Seconds per problem and the optimal F of each, by Clarabel's Python API."""
    import clarabel
    import numpy as np
    from scipy import sparse

    nc = G_all.shape[-1] // 3
    n = 3 * nc + 1
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = 1e-10
    cones = [clarabel.ZeroConeT(6), clarabel.SecondOrderConeT(nc + 1)] + [clarabel.SecondOrderConeT(3)] * nc
    P = sparse.csc_matrix((n, n))
    q = np.zeros(n)
    q[-1] = 1.0
    rows_obj = np.zeros((nc + 1, n))
    rows_obj[0, -1] = -1.0
    rows_obj[1 + np.arange(nc), 3 * np.arange(nc)] = -1.0
    rows_cone = np.zeros((3 * nc, n))
    idx = np.arange(nc)
    rows_cone[3 * idx, 3 * idx] = -mu
    rows_cone[3 * idx + 1, 3 * idx + 1] = -1.0
    rows_cone[3 * idx + 2, 3 * idx + 2] = -1.0
    b = np.concatenate([-w, np.zeros(4 * nc + 1)])
    F = np.full(len(G_all), np.nan)
    t0 = time.perf_counter()
    for k, G in enumerate(G_all):
        A = sparse.csc_matrix(np.concatenate([np.concatenate([G, np.zeros((6, 1))], 1), rows_obj, rows_cone]))
        sol = clarabel.DefaultSolver(P, q, A, b, cones, settings).solve()
        if str(sol.status) in ("Solved", "AlmostSolved"):
            F[k] = np.linalg.norm(np.asarray(sol.x)[: 3 * nc : 3])
    return (time.perf_counter() - t0) / len(G_all), F


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batches", default="1,16,256,4096,65536")
    ap.add_argument("--float32", action="store_true")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--reference-problems", type=int, default=500)
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    if not args.float32:
        jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp
    import numpy as np

    import graspjax as gj
    from graspjax.solvers import socp as _socp

    dtype = jnp.float32 if args.float32 else jnp.float64
    obj = gj.cylinder(0.02, 0.15)
    w = np.asarray(gj.weight_wrench(obj), np.float64)
    rng = np.random.default_rng(0)

    def grasps(B):
        coords = np.stack([rng.uniform(-0.06, 0.06, (B, 5)), rng.uniform(-np.pi, np.pi, (B, 5))], -1)
        p, R = gj.surface_frame(obj, coords)
        return np.asarray(gj.grasp_matrix(p, None, obj.position, frames=R))

    G_ref = grasps(args.reference_problems)
    ref_s, F_ref = _clarabel_solve_all(G_ref, w, 0.8)
    res = gj.solve_gfo(G_ref, w, 0.8)
    both = np.isfinite(F_ref) & (np.asarray(res.status) == gj.GFOStatus.CONVERGED)
    agreement = float(np.max(np.abs(np.asarray(res.F)[both] - F_ref[both]) / F_ref[both])) if both.any() else None
    rows = []
    for B in [int(b) for b in args.batches.split(",")]:
        G = jnp.asarray(grasps(B), dtype)
        if not args.float32:  # the block-elimination Newton solve (opt-in), against the dense default below
            _socp.NEWTON_SOLVE = "structured"
        fn = jax.jit(lambda G: gj.solve_gfo(G, jnp.asarray(w, dtype), jnp.asarray(0.8, dtype)))
        print(f"  solve_gfo batch {B} ...", file=sys.stderr, flush=True)
        t = time_jitted(fn, G, repeats=args.repeats)
        out = fn(G)
        # reverse mode: F*'s gradient with respect to G (one VJP through the implicit KKT system);
        # timed as solve + VJP, reported as the VJP's extra cost relative to one solve
        def total_force(G):
            res = gj.solve_gfo(G, jnp.asarray(w, dtype), jnp.asarray(0.8, dtype))
            return jnp.sum(jnp.where(gj.GFOStatus.ok(res.status), res.F, 0.0))

        vjp_fn = jax.jit(jax.grad(total_force))
        tv = time_jitted(vjp_fn, G, repeats=args.repeats)
        base = {}
        if not args.float32:  # the dense-LU Newton solve, same problems, same process
            _socp.NEWTON_SOLVE = "dense"  # the package default, left set for the next batch's reference
            fn_d = jax.jit(lambda G: gj.solve_gfo(G, jnp.asarray(w, dtype), jnp.asarray(0.8, dtype)))
            td = time_jitted(fn_d, G, repeats=args.repeats)
            out_d = fn_d(G)
            ok = np.isfinite(np.asarray(out.F)) & np.isfinite(np.asarray(out_d.F))
            base = {"dense_compile_s": td["compile_s"], "dense_median_s": td["median_s"],
                    "speedup_vs_dense": td["median_s"] / t["median_s"],
                    "same_status_as_dense": bool(np.array_equal(np.asarray(out.status), np.asarray(out_d.status))),
                    "same_iterations_as_dense": bool(np.array_equal(np.asarray(out.iterations), np.asarray(out_d.iterations))),
                    "max_rel_F_difference_vs_dense": float(np.max(np.abs(np.asarray(out.F)[ok] - np.asarray(out_d.F)[ok])
                                                                  / np.asarray(out_d.F)[ok])) if ok.any() else None}
        rows.append({"batch": B, **t, "solve_plus_vjp_median_s": tv["median_s"],
                     "vjp_cost_in_solves": (tv["median_s"] - t["median_s"]) / t["median_s"], "solves_per_s": B / t["median_s"], "speedup_vs_clarabel": ref_s / (t["median_s"] / B),
                     "converged": int(np.sum(np.asarray(out.status) == 0)), "infeasible": int(np.sum(np.asarray(out.status) == 1)),
                     "max_iterations": int(np.max(np.asarray(out.iterations))), **base})
    payload = {"benchmark": "gfo", "dtype": str(jnp.dtype(dtype)), "machine": machine_info(),
               "clarabel": {"seconds_per_problem": ref_s, "problems": args.reference_problems,
                            "max_rel_F_difference_vs_graspjax": agreement, "solved": int(np.isfinite(F_ref).sum())},
               "rows": rows}
    path = write_json(f"gfo_{jax.default_backend()}_{jnp.dtype(dtype).name}", payload, args.out)
    print(f"Clarabel (Python API, one core): {1e6 * ref_s:.0f} us/problem = {1 / ref_s:.0f} solves/s; "
          f"max relative F difference to graspjax {agreement:.1e} on {int(both.sum())} problems")
    print(f"{'batch':>6s} {'compile s':>9s} {'median s':>10s} {'solves/s':>10s} {'x Clarabel':>10s} {'VJP/solve':>9s} {'conv':>6s} {'infeas':>6s} {'max it':>6s}")
    for r in rows:
        print(f"{r['batch']:6d} {r['compile_s']:9.2f} {r['median_s']:10.3g} {r['solves_per_s']:10.3g} {r['speedup_vs_clarabel']:10.2f} {r['vjp_cost_in_solves']:9.2f} "
              f"{r['converged']:6d} {r['infeasible']:6d} {r['max_iterations']:6d}"
              + (f"  dense LU {r['dense_median_s']:.3g} s ({r['speedup_vs_dense']:.2f}x; same status "
                 f"{r['same_status_as_dense']}, max rel F diff {r['max_rel_F_difference_vs_dense']:.1e})"
                 if "dense_median_s" in r else ""))
    print(f"wrote {path}")
    return payload


if __name__ == "__main__":
    main()
