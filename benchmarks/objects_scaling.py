"""How a batch's time grows with the number of objects in it (issue 6, "Scaling").

One graspjax batch of ``--batch`` lanes, float64, spread evenly over 1, 2, 4, … cylinders of
different radii (``--counts``; radii evenly from 2 cm to 3.5 cm), under the thesis' constraints
(4a, 4b: the same problems as :mod:`benchmarks.scipy_baseline`). Each lane carries its own
problem (``al_solve(..., batched_data=True)``), so the program is the same for every count:
it is compiled once, and what changes is only which radius each lane holds. The timed runs go
round-robin over the rows (``--repeats`` rounds). Per count: median solve time, feasible grasps
per second, median iterations, and per object its feasible fraction and best F (the solver's own F:
an upper bound of the exact-cone GFO optimum at its contacts, which is not re-solved here). A batch runs
until its slowest lane stops, so the largest iteration count (``max_iterations``) sets its
time. For reference the first row per problem is the ordinary one-object sweep path (one
problem shared by all lanes, ``batched_data=False``), as ``scipy_baseline`` times it.

Writes ``benchmarks/results/objects_scaling_<backend>_<batch>.json`` and a PNG beside it.

    python -m benchmarks.objects_scaling                        # 4a,4b, batch 64, counts 1,2,4,8
    python -m benchmarks.objects_scaling --batch 16384 --counts 1,2,4,8,16,64   # on a GPU
"""

from __future__ import annotations

import argparse
import time

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

from benchmarks._common import machine_info, write_json  # noqa: E402


def radii_for(count: int, lo: float = 0.02, hi: float = 0.035) -> list[float]:
    """``count`` cylinder radii [m], evenly from ``lo`` to ``hi`` (``lo`` alone for one)."""
    return [lo] if count == 1 else [float(r) for r in np.linspace(lo, hi, count)]


def shared_problem_program(cfg):
    """The one-object path: one GraspProblem shared by every lane (:func:`graspjax.solve_grasps`),
    with the same outputs as :func:`benchmarks._graspjax_runs.multi_object_program`."""
    from graspjax.optimize.checks import check_grasps
    from graspjax.optimize.solve import settings_from_config, solve_grasps

    settings = settings_from_config(cfg, history=False)

    def run(prob, xs):
        res, ev = solve_grasps(prob, xs, settings)
        chk = check_grasps(prob, ev.q, ev.wrist, ev.R_world_contact, ev.f).feasible
        return res.status, res.inner_iterations, ev.components[:, 0], chk

    return jax.jit(run)


def measure(cfg, batch: int, counts: list[int], seed: int, repeats: int, log=print) -> list[dict]:
    """The rows of one problem: the shared-problem path, then one row per object count. Both
    programs are compiled first; the timed runs then go round-robin over all rows, ``repeats``
    rounds, so that this machine's drift over minutes falls on every row alike."""
    import jax.numpy as jnp

    from benchmarks._graspjax_runs import multi_object_inputs, multi_object_program, multi_object_row
    from graspjax.optimize.problem import build_problem
    from graspjax.optimize.starts import initial_guesses

    prob = build_problem(cfg, dtype=jnp.float64)
    cases = [("shared problem", [float(cfg.object.radius)], shared_problem_program(cfg), prob,
              jnp.asarray(initial_guesses(prob, cfg, batch, seed)[0]), batch)]
    multi = multi_object_program(cfg)
    for c in counts:
        stacked, xs, per = multi_object_inputs(cfg, radii_for(c), batch, seed)
        cases.append(("one problem per lane", radii_for(c), multi, stacked, xs, per))
    compiled, compile_s, outputs = [], [], []
    for _, _, program, data, xs, _ in cases:
        t0 = time.perf_counter()
        compiled.append(program.lower(data, xs).compile())  # the second and later lowerings hit the cache
        compile_s.append(time.perf_counter() - t0)
        outputs.append(jax.block_until_ready(compiled[-1](data, xs)))  # untimed first run
    samples = [[] for _ in cases]
    for _ in range(max(1, repeats)):
        for k, (_, _, _, data, xs, _) in enumerate(cases):
            t0 = time.perf_counter()
            jax.block_until_ready(compiled[k](data, xs))
            samples[k].append(time.perf_counter() - t0)
    rows = []
    for k, (path, radii, _, _, _, per) in enumerate(cases):
        r = {"objects": len(radii), "path": path, **multi_object_row(radii, per, outputs[k], samples[k]),
             "compile_s": compile_s[k]}
        rows.append(r)
        log(f"{r['objects']:3d} objects, {path:21s}: compile {r['compile_s']:5.1f} s, solve {r['solve_s']:.3f} s "
            f"(median of {len(samples[k])}), iterations median {r['median_iterations']:.0f} max {r['max_iterations']:.0f}, "
            f"{r['feasible_per_s']:.3g} feasible/s; per object "
            + ", ".join(f"{o['feasible']}/{o['restarts']}" for o in r["per_object"]))
    return rows


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--problems", default="4a,4b")
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--counts", default="1,2,4,8", help="numbers of objects in the batch")
    ap.add_argument("--repeats", type=int, default=3, help="timed rounds over all rows (median per row)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=None, help="folder for the JSON and PNG (default benchmarks/results)")
    ap.add_argument("--no-plot", action="store_true")
    args = ap.parse_args(argv)
    counts = [int(c) for c in args.counts.split(",") if c.strip()]
    if not counts or min(counts) < 1:
        ap.error("--counts: positive integers, e.g. 1,2,4,8")
    bad = [c for c in counts if args.batch % c]
    if bad:
        ap.error(f"--counts: {bad} do not divide --batch {args.batch}")
    problems = [p for p in args.problems.split(",") if p]
    from benchmarks._common import PROBLEMS, problem_config

    unknown = [p for p in problems if p not in PROBLEMS]
    if unknown:
        ap.error(f"--problems: unknown {unknown}; expected some of {sorted(PROBLEMS)}")
    payload = {"benchmark": "objects_scaling", "machine": machine_info(), "mode": "thesis", "args": vars(args),
               "F": "the solver's own F per object (an upper bound of the GFO optimum at the contacts; not re-solved)",
               "problems": {}}
    name = f"objects_scaling_{jax.default_backend()}_{args.batch}"
    path = None
    for prob_name in problems:
        cfg = problem_config(prob_name, "thesis")
        rows = measure(cfg, args.batch, counts, args.seed, args.repeats, log=lambda m: print(f"[{prob_name}] {m}",
                                                                                                flush=True))
        payload["problems"][prob_name] = {"config": cfg.problem.label, "rows": rows}
        path = write_json(name, payload, args.out)
    print(f"wrote {path}")
    if not args.no_plot:
        plot(payload, path.with_suffix(".png"))
    return payload


def plot(payload: dict, path) -> None:
    try:
        from matplotlib.figure import Figure
    except ImportError:
        print("no matplotlib: no plot")
        return
    from graspjax.io.files import savefig_atomic

    fig = Figure(figsize=(6.0, 4.0))
    ax = fig.add_subplot(1, 1, 1)
    for name, p in payload["problems"].items():
        rows = [r for r in p["rows"] if r["path"] == "one problem per lane"]
        line, = ax.plot([r["objects"] for r in rows], [r["feasible_per_s"] for r in rows], "o-",
                        label=f"{name}, one problem per lane")
        shared = [r for r in p["rows"] if r["path"] == "shared problem"]
        if shared:
            ax.plot([1], [shared[0]["feasible_per_s"]], "s", color=line.get_color(), label=f"{name}, shared problem")
    m = payload["machine"]
    ax.set_xscale("log", base=2)
    ax.set_xlabel(f"objects in one batch of {payload['args']['batch']} lanes")
    ax.set_ylabel("feasible grasps / s")
    where = m.get("cpu") if m.get("jax_backend") == "cpu" else m.get("device")
    ax.set_title(f"{where}, float64, thesis constraints", fontsize=9)
    ax.set_ylim(bottom=0)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    savefig_atomic(fig, path)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
