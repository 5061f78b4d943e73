"""Run the benchmark suite, regenerate the results table, or check for regressions.

    python -m benchmarks.run                  # the suite (see suite()), JSON in benchmarks/results/, then the table
    python -m benchmarks.run --only scipy_baseline
    python -m benchmarks.run --quick          # the quick subset (graspjax vs SLSQP, 4a and 4b, small batches)
    python -m benchmarks.run --table          # only regenerate benchmarks/results/TABLE.md (+ plot) from stored JSON
    python -m benchmarks.run --check          # re-measure the quick subset, compare with the stored baseline,
                                              # exit 1 when a figure regressed by more than the margins
    python -m benchmarks.run --check --update-baseline   # store this machine's quick figures as the baseline

The quick subset and the baseline are per backend (``results/baseline/check_<backend>.json``):
throughput is compared only as the ratio graspjax / SLSQP measured in the same run, so the check
is meaningful on a loaded or different CPU; quality (best F) and feasible fractions are compared
directly (same seeds, same starts). Margins: ``--margin-ratio`` (default 0.30: a ratio more than
30 % lower fails), ``--margin-feasible`` (default 0.10 absolute), ``--margin-quality`` (default 1e-3
relative on best F).

This module is the command line; the table is :mod:`benchmarks._table` (benchmarks/results/TABLE.md;
results/README.md is the folder's hand-written index), the check :mod:`benchmarks._regress`, the
plots :mod:`benchmarks._plots`.
"""
from __future__ import annotations

import argparse
import json
import pathlib
import subprocess
import sys
import tempfile

from benchmarks._regress import BASELINE_DIR, report
from benchmarks._table import write_table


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


def check(args) -> int:
    """``--check``: run the quick subset and compare it with this backend's stored baseline (or,
    with ``--update-baseline``, store it as the baseline)."""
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
        from graspjax.io.files import write_json_atomic

        base_path.parent.mkdir(parents=True, exist_ok=True)
        write_json_atomic(base_path, current)
        print(f"stored the baseline {base_path}")
        return 0
    if not base_path.exists():
        print(f"check: no stored baseline {base_path}; run with --update-baseline first")
        return 2
    baseline = json.loads(base_path.read_text())
    return report(baseline, current, base_path, margin_ratio=args.margin_ratio,
                  margin_feasible=args.margin_feasible, margin_quality=args.margin_quality)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="run only the quick subset")
    ap.add_argument("--only", default=None, help="comma-separated suite entries")
    ap.add_argument("--table", action="store_true",
                    help="only regenerate the Markdown table (results/TABLE.md) and plot")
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
