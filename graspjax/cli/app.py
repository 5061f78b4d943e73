"""The ``graspjax`` command line.

    graspjax                       evaluate the built-in (collision-free) grasp and print a table
    graspjax grasp [FILE.toml]     evaluate a grasp (hand posture, wrist, object) from a file
                                   (--reproduction: the thesis-mode built-in grasp)
    graspjax mjcf --out PATH       write the hand's MJCF (open it in the MuJoCo viewer)
    graspjax sweep [CONFIG.toml] [--restarts N] [--seed S] [--out DIR]
                                   batched random-restart grasp optimization (thesis ch. 4-6)
    graspjax improve DIR           sequential grasp improvement (ch. 7) from a sweep's best grasp
    graspjax evaluate DIR          physics validation (C MuJoCo or MJX, six pushes) of a sweep's grasps
    graspjax report DIR [--top K] [--out PATH]
                                   one self-contained HTML page of a sweep's results (docs/report.md)

Bad input exits with status 2 and one line on stderr (``--debug`` shows the traceback); options
are never abbreviated (``--restart 5`` is an error, not ``--restarts 5``).

Compiled programs are kept in JAX's persistent compilation cache, so that a second ``graspjax
sweep`` of the same problem and chunk size loads its solver instead of compiling it again
(:func:`enable_compile_cache`; ``--no-compile-cache`` or ``GRASPJAX_COMPILE_CACHE=off`` turn it
off, ``GRASPJAX_CACHE_DIR`` moves it, a ``JAX_COMPILATION_CACHE_DIR`` of the user's is used as is).
"""

from __future__ import annotations

import argparse
import json
import sys
import warnings

from graspjax.cli.compile_cache import enable_compile_cache
from graspjax.cli.grasp import (
    COLLISION_FREE_GRASP,
    REPRODUCTION_GRASP,
    UsageError,
    _load,
    _print_table,
    evaluate,
)
from graspjax.cli.outputs import _cmd_evaluate, _cmd_improve
from graspjax.cli.report import _cmd_report
from graspjax.cli.sweep import _cmd_sweep, _setup_devices
from graspjax.io.checkpoint import CheckpointNote
from graspjax.io.config import PHYSICS_ENGINES, PHYSICS_PROTOCOLS
from graspjax.model.hand import dlr_hit2
from graspjax.verify.mjcf import write_hand_mjcf


class _Parser(argparse.ArgumentParser):
    def __init__(self, *args, **kwargs):
        kwargs.setdefault("allow_abbrev", False)  # --restart 5 is a typo, not --restarts 5
        super().__init__(*args, **kwargs)

    def error(self, message):  # one line, exit 2
        if message.startswith("unrecognized arguments: "):  # a close option name: say which
            import difflib

            parsers, known = [self], []
            while parsers:
                parser = parsers.pop()
                for a in parser._actions:
                    known += [o for o in a.option_strings if o.startswith("--")]
                    if isinstance(a, argparse._SubParsersAction):
                        parsers += list(a.choices.values())
            for word in message.split(": ", 1)[1].split():
                close = difflib.get_close_matches(word.split("=")[0], known, n=1, cutoff=0.75) if word.startswith("--") else []
                if close:
                    message += f" (did you mean {close[0]}?)"
                    break
        self.exit(2, f"graspjax: error: {message}\n")


def _os_error_message(exc: OSError) -> str:
    """An OSError in one line naming its file, without Python's "[Errno N]" prefix."""
    what = exc.strerror or str(exc) or type(exc).__name__
    if exc.filename is not None:
        return f"{exc.filename}: {what}" + (f" ({exc.filename2})" if getattr(exc, "filename2", None) else "")
    return what


def _show_note(message, category, filename, lineno, file=None, line=None, _show=warnings.showwarning):
    """CheckpointNote warnings as one ``graspjax: note:`` line; others as Python shows them."""
    if issubclass(category, CheckpointNote):
        print(f"graspjax: note: {message}", file=sys.stderr, flush=True)
    else:
        _show(message, category, filename, lineno, file, line)


def _parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="graspjax", description="JAX-differentiable grasp synthesis for the DLR/HIT II hand.")
    ap.add_argument("--debug", action="store_true", help="show tracebacks")
    ap.add_argument("--no-compile-cache", action="store_true",
                    help="do not keep compiled programs in the persistent cache (default: $GRASPJAX_CACHE_DIR, "
                    "else ~/.cache/graspjax/jax)")
    sub = ap.add_subparsers(dest="cmd")
    g = sub.add_parser("grasp", help="evaluate a grasp and print a table (default command)")
    g.add_argument("file", nargs="?", help="TOML file with [hand], [object], [contact], [grasp] tables; missing "
                   "entries take the thesis-mode grasp's values (point fingertips); without a file: the built-in "
                   "collision-free grasp")
    g.add_argument("--reproduction", action="store_true",
                   help="the thesis-mode built-in grasp instead (point fingertips, the thesis' constraints only: "
                   "its links pass into the object, docs/model.md §5)")
    g.add_argument("--json", action="store_true", help="print the report as JSON")
    g.add_argument("--fingertip-radius", type=float, help="override hand.fingertip_radius [m]")
    g.add_argument("--mu", type=float, help="override contact.mu")
    sw = sub.add_parser("sweep", help="optimize grasps from many random restarts at once (thesis ch. 4-6)")
    sw.add_argument("config", nargs="?", help="sweep configuration (TOML, see configs/); default: the built-in "
                    "default sweep (DLR/HIT II, ⌀4 cm cylinder, joint-angle formulation, non-penetration on)")
    sw.add_argument("--restarts", type=int, help="number of random restarts (overrides sweep.restarts)")
    sw.add_argument("--seed", type=int, help="random seed (overrides sweep.seed)")
    sw.add_argument("--out", help="output directory (default: sweep_out)")
    sw.add_argument("--objects", metavar="GLOB", help="one sweep over every mesh file the glob matches (relative to "
                    "the working directory; sets object.type = \"mesh\" and object.files): the restarts split "
                    "between them, results per mesh in OUT/objects/ (docs/sweeps.md)")
    sw.add_argument("--resume", metavar="DIR", help="continue an interrupted sweep in DIR (its configuration, "
                    "restarts, seed and chunk size are the stored ones); ends with the same results as an "
                    "uninterrupted run")
    sw.add_argument("--chunk", type=int, help="restarts per compiled batch (default min(restarts, 256))")
    sw.add_argument("--lanes", type=int, help="stream each chunk's restarts through this many solver lanes, a "
                    "finished lane taking the next restart at once (overrides solver.lanes; 0: one lane per restart)")
    sw.add_argument("--devices", metavar="all|N", help="spread the chunks over N devices (or all) of a 1-D mesh, "
                    "one chunk per device per step; on a CPU, N devices are made with jax_num_cpu_devices")
    sw.add_argument("--sharding", choices=("replicas", "spmd"), default="replicas",
                    help="replicas (default): the one-device program on every device, bit-identical results "
                    "whatever the device count; spmd: one shard_map program")
    sw.add_argument("--distributed", action="store_true",
                    help="several hosts: jax.distributed.initialize from JAX_COORDINATOR_ADDRESS, "
                    "JAX_NUM_PROCESSES and JAX_PROCESS_ID (one command per host; process 0 writes --out)")
    sw.add_argument("--no-history", action="store_true", help="do not record the per-iteration history")
    sw.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    sw.add_argument("--report", action="store_true", help="also write OUT/report.html, the HTML report of the sweep "
                    "(graspjax report, docs/report.md)")
    sw.add_argument("--thesis-constraints", action="store_true",
                    help="reproduction mode: the thesis' constraints only (point fingertips, non-penetration off; "
                    "links may pass through the object, docs/model.md §5)")
    sw.add_argument("--print-config", action="store_true", help="print the effective configuration and exit")
    sw.add_argument("--no-contact-check", action="store_true",
                    help="skip the MJX contact check of the grasps (contact_check.enabled = false)")
    sw.add_argument("--validate", action="store_true",
                    help="run the physics test (six pushes, [physics] table) on every feasible grasp inside the "
                    "sweep (C MuJoCo on all cores by default, MJX in batches on the device with --engine mjx): per-grasp outcome in "
                    "grasps.npz, the best grasps ranked among those that hold, validated grasps/s in the summary")
    sw.add_argument("--engine", choices=PHYSICS_ENGINES, default=None,
                    help="with --validate: the physics engine (c, mjx or auto; default: [physics] engine)")
    sw.add_argument("--protocol", choices=tuple(PHYSICS_PROTOCOLS), default=None,
                    help="with --validate: graspjax or dexgraspbench (default: [physics] protocol)")
    im = sub.add_parser("improve", help="run SGI (thesis ch. 7) from the best grasp of a sweep's output directory")
    im.add_argument("dir", help="a directory written by graspjax sweep")
    im.add_argument("--method", choices=("sign", "line_search"), default=None,
                    help="sign (Alg. 2, the default) or line_search (backtracking steps); without it, line_search "
                    "when the grasp is within one sign step of a joint limit (sign would stop at once)")
    im.add_argument("--steps", type=int, default=240, help="maximum SGI iterations")
    ev = sub.add_parser("evaluate", help="physics validation of a sweep's grasps in MuJoCo (six pushes, [physics] "
                        "table); results go into DIR/summary.json")
    ev.add_argument("dir", help="a directory written by graspjax sweep")
    ev.add_argument("--all", action="store_true", help="simulate every restart, not only the analytically feasible ones")
    ev.add_argument("--engine", choices=PHYSICS_ENGINES, default=None,
                    help="physics engine: c (C MuJoCo, all cores), mjx (MuJoCo's JAX engine, batched on the GPU) or "
                    "auto (the engine measured faster for the device: c today, docs/checks-and-physics.md); default: the sweep's [physics] engine")
    ev.add_argument("--protocol", choices=tuple(PHYSICS_PROTOCOLS), default=None,
                    help="graspjax (the configured mass, μ 0.8) or dexgraspbench (0.1 kg, μ 0.6 and 0.02 torsional, "
                    "as published benchmarks); default: the sweep's [physics] protocol")
    rp = sub.add_parser("report", help="write one self-contained HTML page of a sweep's results: the top grasps in "
                        "3D, checks, physics outcome, convergence, histograms, every restart (docs/report.md)")
    rp.add_argument("dir", help="a directory written by graspjax sweep (after graspjax evaluate: with the physics outcome)")
    rp.add_argument("--top", type=int, default=12, help="how many of the best grasps to show in 3D (default 12)")
    rp.add_argument("--out", help="the HTML file to write (default DIR/report.html)")
    mj = sub.add_parser("mjcf", help="write the hand's MJCF model")
    mj.add_argument("--out", required=True, help="output path (.xml)")
    mj.add_argument("--fingertip-radius", type=float, default=0.0)
    for p in (g, mj, sw, im, ev, rp):
        p.error = _Parser.error.__get__(p)  # type: ignore[method-assign]
        # also after the command (graspjax sweep --no-compile-cache); SUPPRESS keeps the top-level value
        p.add_argument("--no-compile-cache", action="store_true", default=argparse.SUPPRESS,
                       help="do not keep compiled programs in the persistent cache")
    return ap


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    with warnings.catch_warnings():
        warnings.showwarning = _show_note
        return _main(args)


def _main(args) -> int:
    import jax

    jax.config.update("jax_enable_x64", True)  # the command line works in float64 throughout
    if not args.no_compile_cache:
        enable_compile_cache()
    if getattr(args, "cmd", None) == "sweep":
        try:
            _setup_devices(args)
        except (ValueError, RuntimeError) as e:
            print(f"graspjax: error: {e}", file=sys.stderr)
            return 2
    try:
        if args.cmd == "mjcf":
            if not args.fingertip_radius >= 0:
                raise UsageError(f"--fingertip-radius must be >= 0, got {args.fingertip_radius}")
            import pathlib

            target = pathlib.Path(args.out)
            if not args.out or target.is_dir():
                raise UsageError(f"--out {args.out!r}: expected a file path (.xml)")
            if not target.parent.is_dir():
                raise UsageError(f"--out {args.out}: no such directory {target.parent}")
            hand = dlr_hit2(args.fingertip_radius)
            try:
                path = write_hand_mjcf(target, hand)
            except OSError as exc:  # written atomically: nothing is left behind
                raise UsageError(f"--out {args.out}: cannot write it ({exc.strerror or exc})") from None
            print(f"wrote {path}  (view: python -m mujoco.viewer --mjcf={path})")
            return 0
        if args.cmd == "sweep":
            return _cmd_sweep(args)
        if args.cmd == "improve":
            return _cmd_improve(args)
        if args.cmd == "evaluate":
            return _cmd_evaluate(args)
        if args.cmd == "report":
            return _cmd_report(args)
        file = getattr(args, "file", None)
        reproduction = getattr(args, "reproduction", False)
        # a file's missing entries keep taking the thesis-mode grasp's values (point fingertips: what
        # configs/grasps/sgi_*.toml rely on); without a file, the collision-free grasp is shown
        cfg = _load(file, REPRODUCTION_GRASP if reproduction or file is not None else COLLISION_FREE_GRASP)
        overridden = False
        if getattr(args, "fingertip_radius", None) is not None:
            cfg["hand"]["fingertip_radius"] = args.fingertip_radius
            overridden = True
        if getattr(args, "mu", None) is not None:
            cfg["contact"]["mu"] = args.mu
            overridden = True
        rep = evaluate(cfg, source=file or "built-in grasp")
        if file is None and not overridden:
            rep["builtin"] = "reproduction" if reproduction else "collision-free"
        if getattr(args, "json", False):
            print(json.dumps(rep, indent=2))
        else:
            _print_table(rep)
        return 0
    except KeyboardInterrupt:
        print("graspjax: interrupted (files already written are complete)", file=sys.stderr)
        return 130
    except BrokenPipeError:  # stdout closed early (graspjax | head): quietly, as Unix tools do
        import os

        try:
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        except (OSError, ValueError):
            pass
        return 141
    except (UsageError, ValueError, OSError) as exc:
        if args.debug:
            raise
        msg = _os_error_message(exc) if isinstance(exc, OSError) else str(exc)
        msg = msg.splitlines()[0] if msg else type(exc).__name__
        print(f"graspjax: error: {msg}", file=sys.stderr)
        return 2
    except Exception as exc:  # noqa: BLE001 - a bug, not bad input: one line, exit 1, --debug for the traceback
        if args.debug:
            raise
        msg = str(exc).splitlines()[0] if str(exc) else ""
        print(f"graspjax: internal error: {type(exc).__name__}: {msg} (please report it; --debug shows the traceback)",
              file=sys.stderr)
        return 1
