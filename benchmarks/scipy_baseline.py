"""Feasible grasps per second: batched graspjax vs SciPy SLSQP / trust-constr, one restart at a time.

The thesis solved 4a and 4b with MATLAB fmincon (active set); the open equivalent is SciPy's
``minimize(method="SLSQP")`` (and the interior-point ``trust-constr``). Both baselines here solve
**the same formulation** as graspjax -- the objective and the constraint vectors h = 0, g <= 0 of
:func:`graspjax.optimize.formulations.evaluate_grasp`, with the smooth null-space projector
(I - G†G) λ for the forces (eq. 4.1), in the same scaled variables u = x / scale
(:func:`variable_bounds_and_scale`; the joint limits of 4b as simple bounds) -- with exact
gradients and Jacobians (and, for trust-constr, exact Hessians of the objective and of the
constraint Lagrangian) from JAX, jitted once on the CPU and reused for every restart. The
restarts are the same random starts graspjax uses (:func:`initial_guesses`, one array drawn for
the largest batch; SciPy gets its first rows), except that the baselines start λ from the convex
GFO's optimal forces at the initial contacts (a feasible start for equilibrium and cones;
graspjax starts from λ = 0). Every result, SciPy's and graspjax's, is re-checked by the same
independent :func:`check_grasps` in float64.

Figures per method: feasible fraction, best and median F (of feasible restarts), time per
restart (median, compile excluded and reported separately), feasible grasps per second
(feasible restarts / solve time). graspjax is timed per batch size and dtype with compile time
separately; feasible grasps/s of graspjax over those of SLSQP in the same run is the headline
ratio. The baselines are timed twice, before and after graspjax's runs (same starts, the same
iterates: checked), and the ratios use the faster of the two timings: this machine's speed drifts
by up to 2x within minutes, and a baseline timed only in a slow spell would flatter graspjax.
Memory: per graspjax row, XLA's own account of the row's compiled program
(``Compiled.memory_analysis()``: arguments, outputs, temporaries and their peak, per device; on
several devices each runs its share with the same program); beside it the device's
``memory_stats()`` peak where the backend has them (GPU) and the process' peak RSS (both
monotone over the run: read them as "up to this row").

Cores. Issue 6 compares graspjax on the whole machine with SLSQP on one CPU core. The SciPy
baselines therefore run in a child process confined to one core from its start
(:func:`scipy_section_one_core`; ``--scipy-cores all`` runs them in this process instead): on
the 2-core machine, unconfined, XLA spread each of their small jitted evaluations over both
cores and SLSQP took ~1.8x longer than on one core of its own. On a CPU host graspjax runs on
``--cpu-devices`` CPU devices (default: one per core; the sweep's ``--devices N``), each with
its share of the lanes: one CPU device kept ~1.2 of the 2 cores busy.

    python -m benchmarks.scipy_baseline                               # 4a, 4b, thesis constraints
    python -m benchmarks.scipy_baseline --batches 1,16,256,4096,65536 --float32   # on a GPU
    python -m benchmarks.scipy_baseline --problems 4b --scipy-restarts 4 --batches 1,16 --quick
    python -m benchmarks.scipy_baseline --mode physical               # with non-penetration
    python -m benchmarks.scipy_baseline --cpu-devices 1 --scipy-cores all   # as measured before 2026-12-18

Writes ``benchmarks/results/scipy_baseline_<backend>_<mode>.json`` and a PNG of feasible grasps
per second against batch size beside it.

The program is this module; the SciPy side lives in :mod:`benchmarks._scipy_problem` (the
problem as SciPy sees it) and :mod:`benchmarks._scipy_runs` (the runs, their one-core child
process and their checks), graspjax's side in :mod:`benchmarks._graspjax_runs`, the plot in
:mod:`benchmarks._plots`.
"""
from __future__ import annotations

import argparse
import pathlib

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402

import graspjax  # noqa: E402,F401  (sets the XLA flags before anything runs)
from benchmarks._common import (  # noqa: E402
    FLOOR,
    PROBLEMS,
    RESULTS,
    baseline_feasible_per_s,
    device_info,
    log,
    machine_info,
    problem_config,
    summarize,
)
from benchmarks._graspjax_runs import run_graspjax, run_multi_object  # noqa: E402
from benchmarks._scipy_runs import (  # noqa: E402
    METHODS,
    scipy_section,
    scipy_section_one_core,
    scipy_worker,
)
from graspjax.io.files import write_json_atomic  # noqa: E402
from graspjax.optimize.problem import build_problem  # noqa: E402
from graspjax.optimize.sharding import request_cpu_devices  # noqa: E402
from graspjax.optimize.starts import initial_guesses  # noqa: E402


def parse_args(argv=None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--problems", default="4a,4b")
    ap.add_argument("--mode", default="thesis", choices=("thesis", "physical"),
                    help="thesis = the thesis' constraints (reproduction); physical = with non-penetration")
    ap.add_argument("--scipy-restarts", type=int, default=10, help="SLSQP restarts per problem (both λ starts)")
    ap.add_argument("--trust-constr-restarts", type=int, default=4, help="0 skips trust-constr")
    ap.add_argument("--methods", default=",".join(METHODS), help="SciPy variants: " + ", ".join(METHODS))
    ap.add_argument("--maxiter", type=int, default=200, help="SciPy iteration limit per restart")
    ap.add_argument("--batches", default="1,4,16,64,256", help="graspjax batch sizes")
    ap.add_argument("--max-batch", type=int, default=None, help="drop batch sizes above this")
    ap.add_argument("--float32", action="store_true", help="also run graspjax in float32")
    ap.add_argument("--float32-batches", default=None, help="batch sizes for float32 (default: --batches)")
    ap.add_argument("--float32-tol", type=float, default=1e-5,
                    help="graspjax solver tolerance in float32 (1 cm units; the configs' 1e-7 is for float64)")
    ap.add_argument("--repeats", type=int, default=3, help="timed graspjax runs per batch (median) ...")
    ap.add_argument("--min-time", type=float, default=10.0, help="... while they take less than this [s]")
    ap.add_argument("--objects", default=None,
                    help="cylinder radii [m] for one mixed-object graspjax batch (float64), e.g. 0.02,0.025,0.03")
    ap.add_argument("--objects-batch", type=int, default=48, help="lanes of the mixed-object batch (all objects)")
    ap.add_argument("--stream", type=int, default=0,
                    help="also run every batch size B >= 2 as B lanes streaming STREAM x B starts ([solver] lanes)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--scipy-cores", default="one", choices=("one", "all"),
                    help="one (default): the SciPy baselines run in a child process confined to one core; "
                         "all: in this process, on every core")
    ap.add_argument("--scipy-worker", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--cpu-devices", type=int, default=None,
                    help="on a CPU host, graspjax runs on this many CPU devices at once (jax_num_cpu_devices; "
                         "default: one per core, so both of a 2-core machine's cores work), each with batch/N "
                         "lanes; 1 = one device (XLA's threads)")
    ap.add_argument("--quick", action="store_true", help="label the run as a quick check (stored as *_quick.json)")
    ap.add_argument("--out", default=None, help="JSON path (default benchmarks/results/scipy_baseline_<backend>_<mode>.json)")
    ap.add_argument("--no-plot", action="store_true")
    return ap.parse_args(argv)


def set_cpu_devices(n: int | None) -> int:
    """Ask for ``n`` CPU devices (default: one per core this process may use) before JAX starts
    its backends; returns the count JAX will see on a CPU-only host. One CPU device runs a batch on
    XLA's thread pool, which leaves a 2-core machine's second core mostly idle for the lane
    programs here (4a, 16 lanes: 1.2 cores busy, and as fast on one core); D devices run D
    batches at once, one thread each. An accelerator host ignores it (graspjax runs on the GPU).
    As in ``graspjax sweep --devices`` (the same :func:`graspjax.optimize.sharding.request_cpu_devices`), a
    device count the user set in ``XLA_FLAGS`` (``--xla_force_host_platform_device_count``) stands
    unless ``n`` is given."""
    if n is not None and n < 1:
        raise ValueError(f"cpu_devices: must be >= 1, got {n}")
    request_cpu_devices("all" if n is None else n, override_xla_flags=n is not None)
    return len(jax.devices("cpu"))


def batch_sizes(args) -> tuple[list[int], list[int], int]:
    """graspjax's float64 and float32 batch sizes, and how many starts to draw (enough for every
    batch, streamed run and baseline; SciPy gets the first rows)."""
    batches = [int(b) for b in args.batches.split(",") if b]
    if args.max_batch:
        batches = [b for b in batches if b <= args.max_batch]
    b32 = [int(b) for b in (args.float32_batches or args.batches).split(",") if b] if args.float32 else []
    if args.max_batch:
        b32 = [b for b in b32 if b <= args.max_batch]
    n_all = max(batches + b32 + [args.scipy_restarts, args.trust_constr_restarts]
                + [b * args.stream for b in batches + b32 if b >= 2])
    return batches, b32, n_all


def main(argv=None) -> dict:
    args = parse_args(argv)
    if args.scipy_worker:  # the one-core child of scipy_section_one_core
        scipy_worker(args.scipy_worker)
        return {}
    set_cpu_devices(args.cpu_devices)
    batches, b32, n_all = batch_sizes(args)
    backend = jax.default_backend()
    suffix = "_quick" if args.quick else ""
    out = pathlib.Path(args.out) if args.out else RESULTS / f"scipy_baseline_{backend}_{args.mode}{suffix}.json"
    payload = {"benchmark": "scipy_baseline", "mode": args.mode, "machine": machine_info(), "device": device_info(),
               "graspjax_devices": [str(d) for d in jax.devices()], "scipy_cores": args.scipy_cores,
               "args": vars(args), "floor_N": FLOOR, "problems": {}}
    for name in [p for p in args.problems.split(",") if p]:
        run_problem(name, args, batches, b32, n_all, payload, out)
    if not args.no_plot and payload["problems"]:
        from benchmarks._plots import plot_throughput

        plot_throughput(payload, out.with_suffix(".png"))
    print_table(payload)
    print(f"wrote {out}")
    return payload


def run_problem(name: str, args, batches: list[int], b32: list[int], n_all: int, payload: dict,
                out: pathlib.Path) -> None:
    """One problem: the SciPy baselines, graspjax at every batch size and dtype, the baselines
    timed again, the mixed-object batch, the ratios; ``payload["problems"][name]``."""
    cfg = problem_config(name, args.mode).replace(sweep={"seed": args.seed})
    prob64 = build_problem(cfg, dtype=jnp.float64)
    x0_all, _, _ = initial_guesses(prob64, cfg, n_all, args.seed)
    entry = {"config": PROBLEMS[name], "formulation": cfg.problem.formulation,
             "non_penetration": cfg.problem.non_penetration, "n_x": int(x0_all.shape[1]),
             "starts": "initial_guesses(prob, cfg, %d, seed=%d); SciPy: the first rows" % (n_all, args.seed),
             "scipy": {}, "graspjax": []}
    # SciPy, one restart at a time, CPU, float64, on one core
    n_sp = max(args.scipy_restarts, args.trust_constr_restarts)
    spec = {"problem": name, "mode": args.mode, "seed": args.seed, "methods": args.methods,
            "scipy_restarts": args.scipy_restarts, "trust_constr_restarts": args.trust_constr_restarts,
            "maxiter": args.maxiter}
    run_section = scipy_section if args.scipy_cores == "all" else scipy_section_one_core
    if n_sp > 0:
        sec = run_section(spec, x0_all[:n_sp], log=log)
        entry["gfo_lambda_start_solved"] = sec["gfo_lambda_start_solved"]
        entry.update(m_eq=sec["m_eq"], m_in=sec["m_in"])
        entry["scipy"] = sec["scipy"]
        entry["scipy_process"] = sec["process"]

    def save():  # after every graspjax row: a run cut short keeps its finished rows
        payload["problems"][name] = entry
        write_json_atomic(out, payload)

    graspjax_rows(name, args, prob64, cfg, x0_all, batches, b32, entry, save)
    # the baselines once more, after graspjax: this machine's speed drifts by up to 2x within
    # minutes, so each baseline is timed on both sides of graspjax's runs and the ratios use
    # the faster of the two timings
    if n_sp > 0:
        again = run_section(spec, x0_all[:n_sp], log=log, retime_of=entry["scipy"])
        for label, r in again["scipy"].items():
            entry["scipy"][label]["retimed_after_graspjax"] = r
            log(f"[{name}] {label} again: {r['feasible_per_s']:.3g} feasible/s")
    if args.objects:
        entry["multi_object"] = multi_object(name, cfg, args)
    entry["ratios"] = ratios(entry)
    save()


def graspjax_rows(name, args, prob64, cfg, x0_all, batches, b32, entry: dict, save) -> None:
    """graspjax, all lanes at once: a row per dtype and batch size (and per streamed run), each
    appended to ``entry["graspjax"]`` and saved as it finishes."""
    runs = [(dtype, b, k) for dtype, bs in ((jnp.float64, batches), (jnp.float32, b32)) for b in bs
            for k in ((0, args.stream) if args.stream > 1 and b >= 2 else (0,))]
    for dtype, b, k in runs:
        log(f"[{name}] graspjax {jnp.dtype(dtype).name} batch {b}" + (f", {k * b} starts streamed" if k else "") + " ...")
        row = run_graspjax(prob64, cfg, x0_all, b, dtype, args.repeats, args.min_time, args.float32_tol,
                           sequential=max(1, args.scipy_restarts) if b == 1 else 1, stream=k)
        F, feas = row.pop("_F"), row.pop("_feasible")
        if row["restarts"] >= args.scipy_restarts > 0:  # quality on exactly the SciPy starts (first rows)
            row["on_scipy_starts"] = summarize(feas[:args.scipy_restarts], F[:args.scipy_restarts])
        entry["graspjax"].append(row)
        log(f"[{name}]   compile {row['compile_s']:.1f} s, solve {row['solve_s']:.2f} s, feasible "
            f"{row['feasible']}/{row['restarts']}, {row['feasible_per_s']:.3g} feasible/s, best F {row['best_F_N']}")
        save()


def multi_object(name: str, cfg, args) -> dict:
    """``--objects``: one graspjax batch of ``--objects-batch`` lanes over cylinders of those radii."""
    radii = [float(r) for r in args.objects.split(",") if r]
    log(f"[{name}] graspjax, one batch over cylinders of radii {radii} ...")
    mo = run_multi_object(cfg, radii, args.objects_batch, args.seed)
    log(f"[{name}]   compile {mo['compile_s']:.1f} s, solve {mo['solve_s']:.2f} s, "
        f"{mo['feasible_per_s']:.3g} feasible/s; per object: "
        + ", ".join(f"{o['feasible']}/{o['restarts']} best F {o['best_F_N']}" for o in mo["per_object"]))
    return mo


def ratios(entry: dict) -> dict:
    """Feasible grasps/s of graspjax over each SciPy method, per batch and for the best batch per
    dtype; "best" counts only graspjax rows over at least as many restarts as the baseline's (a
    batch-1 row over one start says nothing about throughput)."""
    out = {}
    for method, s in entry["scipy"].items():
        base = baseline_feasible_per_s(s)
        for dt in sorted({r["dtype"] for r in entry["graspjax"]}):
            rows = [r for r in entry["graspjax"] if r["dtype"] == dt]
            eligible = [r for r in rows if r["restarts"] >= s["restarts"]] or rows
            best = max(eligible, key=lambda r: r["feasible_per_s"])
            key = f"graspjax_{dt}/{method}"
            out[key] = {"ratio": best["feasible_per_s"] / base if base > 0 else None, "batch": best["batch"],
                        "lanes": best.get("lanes"),
                        "graspjax_restarts": best["restarts"],
                        "graspjax_feasible_per_s": best["feasible_per_s"], "baseline_feasible_per_s": base,
                        "per_batch": {(f"{r['lanes']} lanes ({r['restarts']} restarts streamed)" if r.get("lanes") else f"{r['batch']} ({r['restarts']} restarts)"):
                                      (r["feasible_per_s"] / base if base > 0 else None) for r in rows},
                        "note": None if base > 0 else f"{method} found no feasible grasp: ratio unbounded"}
    return out


def print_table(payload: dict) -> None:
    m = payload["machine"]
    print(f"\nmachine: {m['cpu']} ({m['cpu_count']} cores), {payload['device']['device_kind']}, jax {m['jax']}, "
          f"{m['date']}; mode {payload['mode']}")
    for name, p in payload["problems"].items():
        print(f"\n{name} ({p['config']}, n_x = {p['n_x']}, m_eq = {p.get('m_eq')}, m_in = {p.get('m_in')})")
        print(f"  {'solver':24s} {'N':>5s} {'feas':>6s} {'best F':>8s} {'med F':>8s} {'s/restart':>9s} "
              f"{'compile':>7s} {'med it':>6s} {'feas/s':>9s}")
        for meth, s in p["scipy"].items():
            print(f"  {meth + ' (1 at a time)':24s} {s['restarts']:5d} {s['feasible_fraction']:6.2f} "
                  f"{_f(s['best_F_N'])} {_f(s['median_F_N'])} {s['time_per_restart_median_s']:9.3f} "
                  f"{s['compile_s']:7.1f} {s['median_nit']:6.0f} {s['feasible_per_s']:9.3g}"
                  + (f" (again after graspjax: {s['retimed_after_graspjax']['feasible_per_s']:.3g})"
                     if s.get("retimed_after_graspjax") else ""))
        for r in p["graspjax"]:
            lanes = f" L={r['lanes']}" if r.get("lanes") else f" B={r['batch']}"
            print(f"  {'graspjax ' + r['dtype'] + lanes:24s} {r['restarts']:5d} "
                  f"{r['feasible_fraction']:6.2f} {_f(r['best_F_N'])} {_f(r['median_F_N'])} "
                  f"{r['solve_s'] / r['restarts']:9.3f} {r['compile_s']:7.1f} {r['median_iterations']:6.0f} "
                  f"{r['feasible_per_s']:9.3g}")
        for k, v in p.get("ratios", {}).items():
            rv = "n/a" if v["ratio"] is None else f"{v['ratio']:.1f}x"
            how = f"{v['lanes']} lanes, {v['graspjax_restarts']} restarts streamed" if v.get("lanes") else f"batch {v['batch']}"
            print(f"  ratio {k}: {rv} (graspjax {how})")


def _f(v):
    return f"{v:8.4f}" if v is not None else f"{'-':>8s}"


if __name__ == "__main__":
    main()
