"""``graspjax report DIR [--top K] [--out PATH]``: the HTML report of a sweep's output directory
(:func:`graspjax.io.report.write_report`, docs/report.md), by default ``DIR/report.html``; and
:func:`report_after_sweep`, the end of ``graspjax sweep --report``.

Bad input exits with status 2 and one line: DIR missing or not a directory, a missing or corrupt
summary.json, grasps.npz or physics.npz, ``--top`` < 1, an ``--out`` that is a directory or
whose directory does not exist. Writing into DIR takes its lock (:class:`OutputLock`), so a
report is never built from a directory that a sweep or ``graspjax evaluate`` is writing.
"""

from __future__ import annotations

import contextlib
import pathlib
import sys
import time

from graspjax.cli.grasp import UsageError
from graspjax.cli.outdir import OutputLock
from graspjax.io.report import write_report


def _target(d: pathlib.Path, out) -> pathlib.Path:
    if out is None:
        return d / "report.html"
    target = pathlib.Path(out)
    if out == "" or target.is_dir():
        raise UsageError(f"--out {out!r}: expected a file path (.html)")
    if not target.parent.is_dir():
        raise UsageError(f"--out {out}: no such directory {target.parent}")
    return target


def _cmd_report(args) -> int:
    d = pathlib.Path(args.dir)
    if not d.exists():
        raise UsageError(f"{d}: no such directory (expected the output directory of graspjax sweep)")
    if not d.is_dir():
        raise UsageError(f"{d}: not a directory (expected the output directory of graspjax sweep)")
    if args.top < 1:
        raise UsageError(f"--top must be >= 1, got {args.top}")
    target = _target(d, args.out)
    inside = target.resolve().parent == d.resolve()
    t0 = time.perf_counter()
    with OutputLock(d, "report", "") if inside else contextlib.nullcontext():
        path = write_report(d, args.top, target)
    print(
        f"wrote {path} ({path.stat().st_size / 1e6:.1f} MB, {time.perf_counter() - t0:.1f} s; opens without a network)"
    )
    return 0


def report_after_sweep(out: pathlib.Path) -> int:
    """``graspjax sweep --report``: the report of the sweep just written (inside the sweep's lock).
    Returns the exit status: 0, or 1 when the report cannot be written (the sweep's own files
    stand; the line on stderr says why)."""
    t0 = time.perf_counter()
    try:
        path = write_report(out)
    except (ValueError, OSError) as exc:
        print(
            f"graspjax sweep: report not written (the sweep's files are complete): {str(exc).splitlines()[0]}",
            file=sys.stderr,
        )
        return 1
    print(f"wrote {path} ({path.stat().st_size / 1e6:.1f} MB, {time.perf_counter() - t0:.1f} s)")
    return 0
