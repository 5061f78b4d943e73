"""Run the benchmark suite, regenerate the results table, or check for regressions.

    python -m benchmarks.run                  # the suite (see SUITE), JSON in benchmarks/results/, then the table
    python -m benchmarks.run --only scipy_baseline
    python -m benchmarks.run --quick          # the quick subset (graspjax vs SLSQP, 4a and 4b, small batches)
    python -m benchmarks.run --table          # only regenerate benchmarks/results/README.md (+ plot) from stored JSON
    python -m benchmarks.run --check          # re-measure the quick subset, compare with the stored baseline,
                                              # exit 1 when a figure regressed by more than the margins
    python -m benchmarks.run --check --update-baseline   # store this machine's quick figures as the baseline

The quick subset and the baseline are per backend (``results/baseline/check_<backend>.json``):
throughput is compared only as the ratio graspjax / SLSQP measured in the same run, so the check
is meaningful on a loaded or different CPU; quality (best F) and feasible fractions are compared
directly (same seeds, same starts). Margins: ``--margin-ratio`` (default 0.30: a ratio more than
30 % lower fails), ``--margin-feasible`` (default 0.10 absolute), ``--margin-quality`` (default 1e-3
relative on best F).
"""
from __future__ import annotations

import argparse
import glob
import json
import math
import pathlib
import subprocess
import sys
import tempfile

RESULTS = pathlib.Path(__file__).parent / "results"
BASELINE_DIR = RESULTS / "baseline"


def _batches_for(backend: str) -> str:
    return "1,4,16,64,256" if backend == "cpu" else "1,16,256,1024,4096,16384,65536"


def suite(backend: str) -> dict:
    """name -> module arguments of the full suite."""
    return {
        "scipy_baseline": ["--batches", _batches_for(backend), "--float32"],
        "scipy_baseline_physical": ["--mode", "physical", "--problems", "4b", "--batches", _batches_for(backend),
                                    "--trust-constr-restarts", "0"],
        "gfo": [],
        "kinematics": [],
        "grasp_sweep": [],
    }


QUICK_ARGS = ["--problems", "4a,4b", "--scipy-restarts", "6", "--trust-constr-restarts", "0", "--methods", "SLSQP",
              "--batches", "1,16", "--repeats", "1", "--quick", "--no-plot"]


def _backend() -> str:
    import graspjax  # noqa: F401  (before JAX initializes: graspjax sets its XLA flags)
    import jax

    return jax.default_backend()


def run_module(name: str, args: list[str]) -> int:
    module = "scipy_baseline" if name.startswith("scipy_baseline") else name
    cmd = [sys.executable, "-m", f"benchmarks.{module}", *args]
    print("$", " ".join(cmd), flush=True)
    return subprocess.call(cmd, cwd=pathlib.Path(__file__).parents[1])


# --- the regression check ----------------------------------------------------------------------------


def compare(baseline: dict, current: dict, *, margin_ratio: float = 0.30, margin_feasible: float = 0.10,
            margin_quality: float = 1e-3) -> tuple[list[str], list[str]]:
    """Regressions of ``current`` against ``baseline`` (two scipy_baseline payloads).

    Returns (regressions, notes). A regression: a feasible fraction lower by more than
    ``margin_feasible`` (absolute) and by more than one restart of the current run (the quick
    subset's 6 restarts move in steps of 1/6, and rounding alone can flip one), a best F higher
    by more than ``margin_quality`` (relative) or lost altogether, a graspjax/SciPy ratio of feasible grasps per second lower by more than
    ``margin_ratio`` (relative). Ratios are compared only when both runs used the same kind of
    device (they are measured within one run, so the host's load cancels, but not the device).
    """
    regressions, notes = [], []
    same_device = (baseline.get("device", {}).get("device_kind") == current.get("device", {}).get("device_kind")
                   and baseline.get("machine", {}).get("jax_backend") == current.get("machine", {}).get("jax_backend"))
    if not same_device:
        notes.append("baseline and current ran on different devices: throughput ratios not compared")

    def quality(where: str, b: dict, c: dict):
        bf, cf = b.get("feasible_fraction"), c.get("feasible_fraction")
        n = c.get("restarts")
        allowed = max(margin_feasible, 1.0 / n + 1e-9) if n else margin_feasible
        if bf is not None and (cf is None or cf < bf - allowed):
            regressions.append(f"{where}: feasible fraction {cf} < baseline {bf} - {allowed:.3g}")
        bF, cF = b.get("best_F_N"), c.get("best_F_N")
        if bF is not None and (cF is None or cF > bF * (1.0 + margin_quality)):
            regressions.append(f"{where}: best F {cF} > baseline {bF} (+{margin_quality:.0e})")

    for name, bp in baseline.get("problems", {}).items():
        cp = current.get("problems", {}).get(name)
        if cp is None:
            regressions.append(f"{name}: missing from the current run")
            continue
        for meth, bs in bp.get("scipy", {}).items():
            if meth in cp.get("scipy", {}):
                quality(f"{name} {meth}", bs, cp["scipy"][meth])
            else:
                notes.append(f"{name} {meth}: not in the current run")
        cur_rows = {(r["dtype"], r["batch"], r.get("lanes")): r for r in cp.get("graspjax", [])}
        for br in bp.get("graspjax", []):
            cr = cur_rows.get((br["dtype"], br["batch"], br.get("lanes")))
            if cr is None:
                notes.append(f"{name} graspjax {br['dtype']} batch {br['batch']}: not in the current run")
                continue
            quality(f"{name} graspjax {br['dtype']} B={br['batch']}", br, cr)
        if same_device:
            for key, bv in bp.get("ratios", {}).items():
                cv = cp.get("ratios", {}).get(key)
                if bv.get("ratio") is None:
                    continue
                if cv is None or cv.get("ratio") is None:
                    regressions.append(f"{name} {key}: ratio lost (baseline {bv['ratio']:.3g})")
                elif cv["ratio"] < bv["ratio"] * (1.0 - margin_ratio):
                    regressions.append(f"{name} {key}: ratio {cv['ratio']:.3g} < baseline {bv['ratio']:.3g} "
                                       f"- {100 * margin_ratio:.0f} %")
    return regressions, notes


def check(args) -> int:
    backend = _backend()
    base_path = BASELINE_DIR / f"check_{backend}.json"
    with tempfile.TemporaryDirectory() as tmp:
        out = pathlib.Path(tmp) / "quick.json"
        rc = run_module("scipy_baseline", QUICK_ARGS + ["--out", str(out)])
        if rc != 0:
            print(f"check: the quick benchmark failed (exit {rc})")
            return rc
        current = json.loads(out.read_text())
    if args.update_baseline:
        from graspjax.outputs import write_json_atomic

        base_path.parent.mkdir(parents=True, exist_ok=True)
        write_json_atomic(base_path, current)
        print(f"stored the baseline {base_path}")
        return 0
    if not base_path.exists():
        print(f"check: no stored baseline {base_path}; run with --update-baseline first")
        return 2
    baseline = json.loads(base_path.read_text())
    regressions, notes = compare(baseline, current, margin_ratio=args.margin_ratio,
                                 margin_feasible=args.margin_feasible, margin_quality=args.margin_quality)
    for n in notes:
        print("note:", n)
    for name, p in current["problems"].items():
        for key, v in p.get("ratios", {}).items():
            b = baseline["problems"].get(name, {}).get("ratios", {}).get(key, {})
            print(f"{name} {key}: {_x(v.get('ratio'))} (baseline {_x(b.get('ratio'))})")
    if regressions:
        print("REGRESSIONS:")
        for r in regressions:
            print("  " + r)
        return 1
    print(f"check passed against {base_path} (baseline from {baseline['machine']['date']})")
    return 0


# --- the Markdown table ------------------------------------------------------------------------------


def _x(v, fmt="{:.3g}x"):
    return "–" if v is None else fmt.format(v)


def _n(v, fmt="{:.4g}"):
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "–"
    return fmt.format(v)


def _machine_line(m: dict, dev: dict | None = None) -> str:
    d = dev["device_kind"] if dev else m.get("device")
    code = f", graspjax {m['graspjax_commit']}" if m.get("graspjax_commit") else ""
    scipy = f", scipy {m['scipy']}" if m.get("scipy") else ""
    return (f"{m.get('cpu')} ({m.get('cpu_count')} cores), device {d}, jax {m.get('jax')}{scipy}{code}, "
            f"x64 {m.get('x64')}, {m.get('date')}")


def _batch(ratio: dict) -> str:
    """A ratio's graspjax batch: B (every start in its own lane) or "B lanes, N streamed"."""
    if ratio.get("lanes"):
        return f"{ratio['lanes']} lanes, {ratio['graspjax_restarts']} streamed"
    return str(ratio["batch"])


def _program_memory(r: dict) -> str:
    """A graspjax row's compiled program (XLA's memory_analysis, per device): arguments + outputs +
    temporaries (XLA:CPU's own "peak" came out below its temporaries: not shown); – for runs that
    predate the figure."""
    parts = [r.get(k) for k in ("program_argument_mib", "program_output_mib", "program_temp_mib")]
    return _n(sum(parts), "{:.3g}") if all(v is not None for v in parts) else "–"


def table_scipy_baseline(path: pathlib.Path, d: dict) -> list[str]:
    lines = [f"### {path.name}: graspjax vs SciPy, {d['mode']} constraints", "",
             f"Machine: {_machine_line(d['machine'], d.get('device'))}." + (f" {d['note']}" if d.get("note") else ""), ""]
    lines += ["| problem | solver | restarts (batch) | feasible | best F [N] | median F [N] | time / restart [s] "
              "| compile [s] | median iterations | feasible grasps / s | program memory [MiB] |",
              "|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, p in d["problems"].items():
        cores = p.get("scipy_process", {}).get("cores")
        where = f", on core {cores[0]} alone" if cores and len(cores) == 1 else ""
        for meth, s in p.get("scipy", {}).items():
            lines.append(f"| {name} | SciPy {meth} (λ start: {s.get('lambda_start', 'GFO')}), one at a time{where} "
                         f"| {s['restarts']} | {_n(s['feasible_fraction'], '{:.2f}')} | {_n(s['best_F_N'])} "
                         f"| {_n(s['median_F_N'])} | {_n(s['time_per_restart_median_s'], '{:.3g}')} "
                         f"| {_n(s['compile_s'], '{:.1f}')} | {_n(s['median_nit'], '{:.0f}')} "
                         f"| {_n(s['feasible_per_s'], '{:.3g}')}"
                         + (f" ({s['retimed_after_graspjax']['feasible_per_s']:.3g} timed again after graspjax)"
                            if s.get("retimed_after_graspjax") else "") + " | – |")
        for r in p.get("graspjax", []):
            how = (f"batch 1, {r['restarts']} starts one after another" if r["batch"] == 1 and r["restarts"] > 1
                   else f"streamed through {r['lanes']} lanes" if r.get("lanes") else "batched")
            if r.get("devices", 1) > 1:
                how += f", on {r['devices']} devices ({r['batch'] // r['devices']} lanes each)"
            lines.append(f"| {name} | graspjax {r['dtype']}, {how} | {r['restarts']} ({r['batch']}) "
                         f"| {_n(r['feasible_fraction'], '{:.2f}')} | {_n(r['best_F_N'])} | {_n(r['median_F_N'])} "
                         f"| {_n(r['solve_s'] / r['restarts'], '{:.3g}')} (all {_n(r['solve_s'], '{:.3g}')}) "
                         f"| {_n(r['compile_s'], '{:.1f}')} | {_n(r['median_iterations'], '{:.0f}')} "
                         f"| {_n(r['feasible_per_s'], '{:.3g}')} | {_program_memory(r)} |")
        mo = p.get("multi_object")
        if mo:
            per = "; ".join(f"r = {r} m: {o['feasible']}/{o['restarts']} feasible, best F {_n(o['best_F_N'])}"
                            for r, o in zip(mo["radii_m"], mo["per_object"]))
            lines.append(f"| {name} | graspjax float64, one batch over {len(mo['radii_m'])} cylinders ({per}) "
                         f"| {mo['batch']} ({mo['batch']}) | {_n(sum(o['feasible'] for o in mo['per_object']) / mo['batch'], '{:.2f}')} "
                         f"| – | – | {_n(mo['solve_s'] / mo['batch'], '{:.3g}')} (all {_n(mo['solve_s'], '{:.3g}')}) "
                         f"| {_n(mo['compile_s'], '{:.1f}')} | {_n(mo['median_iterations'], '{:.0f}')} "
                         f"| {_n(mo['feasible_per_s'], '{:.3g}')} | – |")
    ratios = [(name, k, v) for name, p in d["problems"].items() for k, v in p.get("ratios", {}).items()]
    if ratios:
        lines += ["", "| problem | ratio of feasible grasps / s | value | graspjax batch |", "|---|---|---|---|"]
        lines += [f"| {n} | {k} | {_x(v['ratio'])} | {_batch(v)} |" for n, k, v in ratios]
    return lines + [""]


def physics_held(r: dict) -> str:
    """A reproduction row's physics result, "held/k" of its k best grasps; – where none was tested."""
    k = r.get("physics_best_k")
    return f"{round(r['physics_pass_best_k'] * k)}/{k}" if k else "–"


def table_grasp_sweep(path: pathlib.Path, d: dict) -> list[str]:
    lines = [f"### {path.name}: the reproduction table (graspjax sweep)", "",
             f"Machine: {_machine_line(d['machine'])}." + (f" {d['note']}" if d.get("note") else ""), "",
             "Mode *thesis* = the thesis' constraints only (a reproduction: links may pass through the object); "
             "*physical* = non-penetration on (the shipped configs). At floor: fraction of restarts feasible with F "
             "within 0.1 % of the 1.118 N floor (F-only problems). Physics: of the row's best k feasible grasps (by "
             "objective), how many held the C MuJoCo squeeze and six pushes (`graspjax.physics`; – where the run "
             "predates this column), and the lowest F among those that held.", "",
             "| experiment | mode | thesis figure | restarts | feasible | at floor | best F [N] | median F [N] | median it "
             "| compile [s] | solve [s] | restarts / s | physics: best k held | best F held [N] | physics grasps / s |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in d["rows"]:
        held = physics_held(r)
        lines.append(f"| {r['experiment']} ({r['config']}) | {r['mode']} | {r.get('thesis_figure', '')} | {r['restarts']} "
                     f"| {_n(r['feasible_fraction'], '{:.3f}')} | {_n(r.get('fraction_at_floor_0.1pct'), '{:.3f}')} "
                     f"| {_n(r['best_F_N'])} | {_n(r['median_F_N_feasible'])} "
                     f"| {_n(r['median_iterations'], '{:.0f}')} | {_n(r['compile_s'], '{:.1f}')} "
                     f"| {_n(r['solve_s'], '{:.1f}')} | {_n(r.get('restarts_per_s'), '{:.3g}')} "
                     f"| {held} | {_n(r.get('physics_best_pass_F_N'))} | {_n(r.get('physics_grasps_per_s'), '{:.3g}')} |")
    return lines + [""]


def table_sgi(path: pathlib.Path, d: dict) -> list[str]:
    """benchmarks.sgi_ch7: the thesis' ch. 7 sequential grasp improvement, one row per start and method."""
    lines = [f"### {path.name}: thesis ch. 7, sequential grasp improvement (SGI)", "",
             f"Machine: {_machine_line(d['machine'])}." + (f" {d['note']}" if d.get("note") else ""), "",
             "| start | method | iterations | stop | z initial → final | F [N] initial → final | 1/M initial → final "
             "| Q initial → final | wall [s] (incl. compile) |", "|---|---|---|---|---|---|---|---|---|"]
    for r in d.get("runs", []):
        a, b = r.get("initial", {}), r.get("final", {})

        def arrow(key, a=a, b=b):
            return f"{_n(a.get(key))} → {_n(b.get(key))}"

        lines.append(f"| {r.get('object')} | {r.get('method')} | {r.get('iterations')} | {r.get('stop_reason')} "
                     f"| {arrow('z')} | {arrow('F')} | {arrow('inv_M')} | {arrow('Q')} "
                     f"| {_n(r.get('seconds_incl_compile'), '{:.1f}')} |")
    return lines + [""]


def table_gfo(path: pathlib.Path, d: dict) -> list[str]:
    c = d["clarabel"]
    lines = [f"### {path.name}: solve_gfo vs Clarabel ({d['dtype']})", "", f"Machine: {_machine_line(d['machine'])}. "
             f"Clarabel: {_n(1e6 * c['seconds_per_problem'], '{:.0f}')} µs per problem, one at a time.", "",
             "| batch | compile [s] | median [s] | solves / s | × Clarabel |", "|---|---|---|---|---|"]
    for r in d["rows"]:
        lines.append(f"| {r['batch']} | {_n(r['compile_s'], '{:.2f}')} | {_n(r['median_s'], '{:.3g}')} "
                     f"| {_n(r['solves_per_s'], '{:.3g}')} | {_n(r['speedup_vs_clarabel'], '{:.3g}')} |")
    return lines + [""]


def table_kinematics(path: pathlib.Path, d: dict) -> list[str]:
    b = d["mujoco_c_baseline"]
    lines = [f"### {path.name}: kinematics vs MuJoCo C ({d['dtype']})", "", f"Machine: {_machine_line(d['machine'])}. "
             f"MuJoCo C: mj_kinematics {_n(1e6 * b['mj_kinematics_s'], '{:.3g}')} µs, + mj_jacSite "
             f"{_n(1e6 * b['mj_kinematics_jacSite_s'], '{:.3g}')} µs per posture, one at a time.", "",
             "| operation | batch | compile [s] | µs per item | items / s | × MuJoCo C |", "|---|---|---|---|---|---|"]
    for r in d["rows"]:
        lines.append(f"| {r['op']} | {r['batch']} | {_n(r['compile_s'], '{:.2f}')} | {_n(r['per_item_us'], '{:.3g}')} "
                     f"| {_n(r['items_per_s'], '{:.3g}')} | {_n(r.get('speedup_vs_mujoco_c'), '{:.3g}')} |")
    return lines + [""]


def table_contact_physics(path: pathlib.Path, d: dict) -> list[str]:
    lines = [f"### {path.name}: MJX contact check and MuJoCo physics test of the sweep's grasps", "",
             f"Machine: {_machine_line(d['machine'])}." + (f" {d['note']}" if d.get("note") else ""), "",
             "Modes: *penalty* = non-penetration constraints on (the shipped configs); *no_penalty* = the thesis' "
             "constraints only (a reproduction: links may pass through the object); *penalty_push* = non-penetration "
             "and the objective F + max_k F(f_k) over the six test pushes (`[objective] disturbance = 1`, not in the "
             "thesis). Fractions of the analytically feasible grasps; best-k = the k best by objective.", "",
             "| object | mode | restarts | analytically feasible | MJX pass | physics pass | both | best-k both "
             "| best F [N] | best F both pass [N] | feasible MJX-checked grasps / s | physics grasps / s "
             "| failures +x -x +y -y +z -z |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in d["rows"]:
        name = r["object"] + (f" ({', '.join(f'{k}.{kk}={vv}' for k, v in r['config_override'].items() for kk, vv in v.items())})"
                              if r.get("config_override") else "")
        if "skipped" in r:
            lines.append(f"| {name} | {r['mode']} | {r['restarts']} | skipped: {r['skipped']} |" + " |" * 9)
            continue
        fails = r.get("physics_failures_per_direction", {})
        restarts = f"{r['restarts']}" + (f" through {r['lanes']} lanes" if r.get("lanes") else "")
        lines.append(f"| {name} | {r['mode']} | {restarts} | {_n(r['analytically_feasible_fraction'], '{:.3f}')} "
                     f"| {_n(r.get('mjx_pass_of_feasible'), '{:.3f}')} | {_n(r.get('physics_pass_of_feasible'), '{:.3f}')} "
                     f"| {_n(r.get('both_pass_of_feasible'), '{:.3f}')} | {_n(r.get('best_k_both_pass'), '{:.2f}')} "
                     f"| {_n(r.get('best_F_N'))} | {_n(r.get('best_F_N_both_pass'))} "
                     f"| {_n(r.get('feasible_mjx_pass_per_s'), '{:.3g}')} | {_n(r.get('physics_grasps_per_s'), '{:.3g}')} | {' '.join(str(v) for v in fails.values())} |")
    return lines + [""]


def table_objects_scaling(path: pathlib.Path, d: dict) -> list[str]:
    lines = [f"### {path.name}: one batch of {d['args']['batch']} lanes over several objects", "",
             f"Machine: {_machine_line(d['machine'])}." + (f" {d['note']}" if d.get("note") else ""), "",
             "float64, thesis constraints. *shared problem*: the ordinary sweep path, one object for all lanes; "
             "*one problem per lane*: each lane carries its own cylinder (the same program for every count). "
             "Solve: median of the timed runs.", "",
             "| problem | objects | path | solve [s] | median (max) iterations | feasible grasps / s | per object: "
             "feasible, best F [N] |", "|---|---|---|---|---|---|---|"]
    for name, p in d["problems"].items():
        for r in p["rows"]:
            per = "; ".join(f"r = {rad * 100:.3g} cm: {o['feasible']}/{o['restarts']}, {_n(o['best_F_N'])}"
                            for rad, o in zip(r["radii_m"], r["per_object"]))
            lines.append(f"| {name} | {r['objects']} | {r['path']} | {_n(r['solve_s'], '{:.3g}')} "
                         f"| {_n(r['median_iterations'], '{:.0f}')} ({_n(r.get('max_iterations'), '{:.0f}')}) "
                         f"| {_n(r['feasible_per_s'], '{:.3g}')} | {per} |")
    return lines + [""]


def table_sharded_sweep(path: pathlib.Path, d: dict) -> list[str]:
    lines = [f"### {path.name}: graspjax sweep over a device mesh (issue 8)", "",
             f"Machine: {_machine_line(d['machine'])}." + (f" {d['note']}" if d.get("note") else ""), "",
             "| devices | sharding | restarts | per device per step | feasible | compile [s] | solve [s] | restarts / s "
             "| feasible / s |", "|---|---|---|---|---|---|---|---|---|"]
    for r in d["rows"]:
        lines.append(f"| {r['devices']} ({', '.join(r['device_names'])}) | {r['sharding']} | {r['restarts']} "
                     f"| {r['chunk_per_device']} | {r['feasible']} | {_n(r['compile_s'], '{:.1f}')} "
                     f"| {_n(r['solve_s'], '{:.1f}')} | {_n(r['restarts_per_s'], '{:.3g}')} | {_n(r['feasible_per_s'], '{:.3g}')} |")
    return lines + [""]


def table_generic(path: pathlib.Path, d: dict) -> list[str]:
    m = d.get("machine", {})
    return [f"### {path.name}", "", f"Machine: {_machine_line(m)}." if m else "", f"(see the JSON: {len(d.get('rows', []))} rows)", ""]


def write_table(results: pathlib.Path = RESULTS) -> pathlib.Path:
    """benchmarks/results/README.md from every stored JSON (and throughput_vs_batch.png)."""
    from graspjax.outputs import write_text_atomic

    lines = ["# Benchmark results", "",
             "Generated by `python -m benchmarks.run --table` from the JSON files in this folder; every figure was "
             "measured in the run named, on the machine named beside it (with the graspjax commit where the run "
             "recorded it), and every speed ratio against its baseline in the same run. Runs named "
             "`*_before_<date>_<change>.json` are superseded, kept for the record: the headline and the plot leave "
             "them out. Do not edit by hand.", ""]
    files = sorted(pathlib.Path(p) for p in glob.glob(str(results / "*.json")))
    sb = [f for f in files if f.name.startswith("scipy_baseline")]
    headline = []
    for f in sb:
        if "_before_" in f.name:  # superseded (kept in the Runs section)
            continue
        d = json.loads(f.read_text())
        if d.get("args", {}).get("scipy_restarts", 10) < 10:  # diagnostic runs with one SLSQP restart
            continue
        for name, p in d["problems"].items():
            v = p.get("ratios", {})
            for k, r in v.items():
                if k.endswith(("/SLSQP", "/SLSQP-lambda0")):
                    s = p.get("scipy", {}).get(k.split("/")[1], {})
                    sample = f"{s['feasible']}/{s['restarts']}" if "feasible" in s and "restarts" in s else ""
                    headline.append(f"| {f.name} | {d['machine'].get('date', '')[:16]} | {d['device']['device_kind']} "
                                    f"| {name} | {k} | {_x(r['ratio'])} "
                                    f"| {_batch(r)} | {_n(r['graspjax_feasible_per_s'], '{:.3g}')} "
                                    f"| {_n(r['baseline_feasible_per_s'], '{:.3g}')} | {sample} |")
    if headline:
        lines += ["## Headline: feasible grasps per second, graspjax (batched) / SciPy SLSQP (one restart at a time)",
                  "", "Issue 6's goal: ≥ 100× on the 2-core CPU, ≥ 10 000× on one GPU (SLSQP on one CPU core). The best "
                  "batch per dtype is shown, among rows over at least as many restarts as SLSQP's (runs with fewer than 10 "
                  "SLSQP restarts are left out). SLSQP starts λ at the GFO optimum of the initial contacts (the issue's baseline); "
                  "SLSQP-lambda0 from graspjax's own start, λ = 0, which is the faster baseline on 4b. float32 rows at 0x "
                  "on the H200 predate the full-precision fix (TF32). SLSQP feasible/restarts is the sample its rate rests on: a "
                  "ratio over a few feasible SLSQP restarts is uncertain by a factor of about two.",
                  "", "| run | date (UTC) | device | problem | ratio | value | graspjax batch | graspjax feasible/s "
                  "| SLSQP feasible/s | SLSQP feasible/restarts |", "|---|---|---|---|---|---|---|---|---|---|", *headline,
                  ""]
    if (results / "throughput_vs_batch.png").exists() or sb:
        lines += ["![feasible grasps per second vs batch size](throughput_vs_batch.png)", ""]
    lines += ["## Runs", ""]
    for f in files:
        d = json.loads(f.read_text())
        if f.name.startswith("scipy_baseline"):
            lines += table_scipy_baseline(f, d)
        elif f.name.startswith("grasp_sweep"):
            lines += table_grasp_sweep(f, d)
        elif f.name.startswith("gfo"):
            lines += table_gfo(f, d)
        elif f.name.startswith("kinematics"):
            lines += table_kinematics(f, d)
        elif f.name.startswith("sharded_sweep"):
            lines += table_sharded_sweep(f, d)
        elif f.name.startswith("objects_scaling"):
            lines += table_objects_scaling(f, d)
        elif f.name.startswith("sgi_ch7"):
            lines += table_sgi(f, d)
        elif f.name.startswith(("contact_physics", "contact_mjx")):
            lines += table_contact_physics(f, d)
        else:
            lines += table_generic(f, d)
    path = write_text_atomic(results / "README.md", "\n".join(lines) + "\n")
    if sb:
        plot_all(sb, results / "throughput_vs_batch.png")
    return path


def plot_all(files, path) -> None:
    """Feasible grasps/s vs batch size, one panel per problem, a line per (device, dtype) over the
    stored scipy_baseline runs in thesis mode (quick runs excluded), SLSQP as dashed lines."""
    from benchmarks.scipy_baseline import baseline_feasible_per_s

    from matplotlib.figure import Figure

    from graspjax.outputs import savefig_atomic

    # superseded runs (kept as *_before_<date>_<change>.json for the record) stay in the tables only
    paths = [pathlib.Path(f) for f in files]
    runs = [json.loads(f.read_text()) for f in paths if "quick" not in f.name and "_before_" not in f.name]
    runs = [d for d in runs if d.get("args", {}).get("scipy_restarts", 10) >= 10]  # not the diagnostic runs
    runs = [r for r in runs if r["mode"] == "thesis"]
    if not runs:
        return
    names = sorted({n for r in runs for n in r["problems"]})
    fig = Figure(figsize=(5.5 * len(names), 7.0))
    colors: dict = {}  # one colour per label, the same in every panel

    def style(label):
        return colors.setdefault(label, f"C{len(colors) % 10}")

    for i, name in enumerate(names):
        ax = fig.add_subplot(1, len(names), i + 1)
        seen: set = set()

        def once(label, seen=seen):  # one legend entry per label and panel
            first = label not in seen
            seen.add(label)
            return label if first else None

        def plot(xs, ys, fmt, label, ax=ax):
            ax.plot(xs, ys, fmt, color=style(label), label=once(label))

        for r in runs:
            p = r["problems"].get(name)
            if not p:
                continue
            dev = r["device"]["device_kind"]
            for dt in sorted({g["dtype"] for g in p["graspjax"]}):
                rows = [g for g in p["graspjax"] if g["dtype"] == dt and g["feasible_per_s"] > 0 and not g.get("lanes")]
                if rows:  # batches without a feasible grasp are left out (see the table)
                    plot([g["batch"] for g in rows], [g["feasible_per_s"] for g in rows],
                         "o-" if dt == "float64" else "s--", f"graspjax {dt}, {dev}")
                streamed = [g for g in p["graspjax"] if g["dtype"] == dt and g["feasible_per_s"] > 0 and g.get("lanes")]
                if streamed:
                    plot([g["lanes"] for g in streamed], [g["feasible_per_s"] for g in streamed],
                         "o:" if dt == "float64" else "s:", f"graspjax {dt}, {dev}, starts streamed through the lanes")
            s = p["scipy"].get("SLSQP")
            if s and s["feasible_per_s"] > 0:
                label = f"SLSQP one at a time ({r['machine']['cpu_count']}-core host of {dev})"
                ax.axhline(baseline_feasible_per_s(s), ls="--", color=style(label), lw=1, label=once(label))
        ax.set_xscale("log", base=2)
        ax.set_yscale("log")
        ax.set_xlabel("batch size / lanes")
        ax.set_ylabel("feasible grasps / s")
        ax.set_title(f"{name}, thesis constraints")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=6, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=1, frameon=False)
    fig.subplots_adjust(left=0.07, right=0.98, top=0.95, bottom=0.42, wspace=0.25)
    savefig_atomic(fig, path, dpi=110)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="run only the quick subset")
    ap.add_argument("--only", default=None, help="comma-separated suite entries")
    ap.add_argument("--table", action="store_true", help="only regenerate the Markdown table and plot")
    ap.add_argument("--check", action="store_true", help="re-measure the quick subset and compare with the baseline")
    ap.add_argument("--update-baseline", action="store_true", help="with --check: store the figures as the baseline")
    ap.add_argument("--margin-ratio", type=float, default=0.30)
    ap.add_argument("--margin-feasible", type=float, default=0.10)
    ap.add_argument("--margin-quality", type=float, default=1e-3)
    args = ap.parse_args(argv)
    if args.check:
        return check(args)
    if not args.table:
        if args.quick:
            rc = run_module("scipy_baseline", QUICK_ARGS)
            if rc:
                return rc
        else:
            entries = suite(_backend())
            only = [e for e in args.only.split(",") if e] if args.only else list(entries)
            for name in only:
                rc = run_module(name, entries[name])
                if rc:
                    print(f"{name} failed (exit {rc})")
                    return rc
    path = write_table()
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
