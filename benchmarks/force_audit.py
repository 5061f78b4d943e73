"""Audit of what a sweep reports (issue 33): the statuses, the KKT test, and every feasible
restart's force against Clarabel at the same contacts.

    python -m benchmarks.force_audit [--config PATH] [--restarts 16384] [--chunk N] [--seed 0]
                                     [--no-contact-check] [--out PATH]

One sweep (:func:`graspjax.sweep`, the configuration's own settings), then the MJX contact check
of every restart (:func:`graspjax.apply_contact_check`, as ``graspjax sweep`` does), then, for
every feasible restart, the exact-cone grasp-force problem at the returned contacts solved again
by Clarabel through its own API (tolerances 1e-10): the fraction of feasible restarts whose
reported F lies within 1e-6 (relative) of Clarabel's is the figure issue 33 asks for (goal 100 %).
Also stored: the count of each :class:`graspjax.optimize.sweep.GraspStatus` (they must add up to
the restarts), the KKT stationarity and complementarity quantiles of the feasible restarts, the
solver's own F (``f_al``) against the re-solved one, and the solve time. JSON with machine,
device and versions in ``benchmarks/results/force_audit_<backend>_<restarts>.json``.
"""

from __future__ import annotations

import argparse
import time

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import graspjax  # noqa: E402
from benchmarks._common import device_info, log, machine_info, write_json  # noqa: E402
from benchmarks.gfo import _clarabel_solve_all  # noqa: E402
from graspjax.optimize.sweep import GraspStatus  # noqa: E402

REL_TOL = 1e-6


def _quantiles(x) -> dict | None:
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    if not x.size:
        return None
    q = np.quantile(x, [0.0, 0.5, 0.9, 1.0])
    return dict(zip(("min", "median", "p90", "max"), map(float, q)))


def audit(result) -> dict:
    """Status counts, KKT quantiles and the Clarabel comparison of one finished sweep."""
    prob = graspjax.build_problem(result.config)
    st = np.asarray(result.grasp_status)
    counts = {s.name.lower(): int(np.sum(st == s)) for s in GraspStatus}
    feas = np.flatnonzero(np.asarray(result.feasible))
    out = {"restarts": int(st.size), "status_counts": counts, "status_sum": int(sum(counts.values())),
           "feasible": int(feas.size), "kkt_tol": float(result.kkt_tol)}
    if not feas.size:
        return out
    p = np.asarray(result.p_world_contact)[feas]
    R = np.asarray(result.R_world_contact)[feas]
    c = np.asarray(prob.obj.position)
    G = np.stack([np.asarray(graspjax.grasp_matrix(p[k], None, c, frames=R[k])) for k in range(len(feas))])
    t0 = time.perf_counter()
    _, F_ref = _clarabel_solve_all(G, np.asarray(prob.w_ext), float(prob.mu))
    F_rep = np.sqrt(np.sum(np.asarray(result.f)[feas][..., 0] ** 2, axis=-1))
    F_al = np.sqrt(np.sum(np.asarray(result.f_al)[feas][..., 0] ** 2, axis=-1))
    rel = np.abs(F_rep - F_ref) / np.maximum(F_ref, 1e-12)
    rel_al = np.abs(F_al - F_ref) / np.maximum(F_ref, 1e-12)
    out.update({
        "clarabel_seconds": time.perf_counter() - t0,
        "clarabel_solved": int(np.sum(np.isfinite(F_ref))),
        "within_rel_1e-6": int(np.sum(rel <= REL_TOL)),
        "fraction_within_rel_1e-6": float(np.mean(rel <= REL_TOL)),
        "rel_diff_reported": _quantiles(rel),
        "al_forces_within_rel_1e-6": int(np.sum(rel_al <= REL_TOL)),
        "al_forces_above_by_1e-4_N": int(np.sum(F_al - F_ref > 1e-4)),
        "al_forces_above_by_1e-3_N": int(np.sum(F_al - F_ref > 1e-3)),
        "al_forces_max_excess_N": float(np.nanmax(F_al - F_ref)),
        "kkt_stationarity_feasible": _quantiles(np.asarray(result.kkt_stationarity)[feas]),
        "kkt_complementarity_feasible": _quantiles(np.asarray(result.kkt_complementarity)[feas]),
        "outer_iterations_feasible": _quantiles(np.asarray(result.outer_iterations)[feas]),
        "inner_iterations_feasible": _quantiles(np.asarray(result.inner_iterations)[feas]),
    })
    return out


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default=None, help="a sweep TOML (default: the built-in default sweep)")
    ap.add_argument("--restarts", type=int, default=256)
    ap.add_argument("--chunk", type=int, default=None)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-contact-check", action="store_true")
    ap.add_argument("--out", default=None, help="folder for the JSON (default benchmarks/results/)")
    args = ap.parse_args(argv)
    cfg = graspjax.load_config(args.config) if args.config else graspjax.SweepConfig()
    t0 = time.perf_counter()
    result = graspjax.sweep(cfg, restarts=args.restarts, seed=args.seed, chunk=args.chunk, history=False)
    solve_s = time.perf_counter() - t0
    if not args.no_contact_check:
        result = graspjax.apply_contact_check(result)
    rep = audit(result)
    rep.update({"config": args.config or "built-in default", "seed": args.seed, "chunk": args.chunk,
                "sweep_wall_s_incl_compile": solve_s, "timings_s": {k: float(v) for k, v in result.timings.items()}})
    log(f"restarts {rep['restarts']}: {rep['status_counts']} (sum {rep['status_sum']}); "
        f"feasible within 1e-6 of Clarabel: {rep.get('within_rel_1e-6')}/{rep['feasible']}")
    backend = jax.default_backend()
    payload = {"machine": machine_info(), "device": device_info(), "audit": rep}
    path = write_json(f"force_audit_{backend}_{args.restarts}", payload, folder=args.out)
    log(f"wrote {path}")
    return payload


if __name__ == "__main__":
    main()
