"""The ``graspjax`` command line.

    graspjax                       evaluate the built-in grasp and print a table
    graspjax grasp [FILE.toml]     evaluate a grasp (hand posture, wrist, object) from a file
    graspjax mjcf --out PATH       write the hand's MJCF (open it in the MuJoCo viewer)
    graspjax sweep [CONFIG.toml] [--restarts N] [--seed S] [--out DIR]
                                   batched random-restart grasp optimization (thesis ch. 4-6)
    graspjax improve DIR           sequential grasp improvement (ch. 7) from a sweep's best grasp
    graspjax evaluate DIR          physics validation (C MuJoCo, six pushes) of a sweep's grasps

Bad input exits with status 2 and one line on stderr (``--debug`` shows the traceback).

Compiled programs are kept in JAX's persistent compilation cache, so that a second ``graspjax
sweep`` of the same problem and chunk size loads its solver instead of compiling it again
(:func:`enable_compile_cache`; ``--no-compile-cache`` or ``GRASPJAX_COMPILE_CACHE=off`` turn it
off, ``GRASPJAX_CACHE_DIR`` moves it, a ``JAX_COMPILATION_CACHE_DIR`` of the user's is used as is).
"""

from __future__ import annotations

import argparse
import json
import sys

from graspjax.cli.compile_cache import enable_compile_cache
from graspjax.cli.grasp import UsageError, _load, _print_table, evaluate
from graspjax.cli.sweep import _cmd_evaluate, _cmd_improve, _cmd_sweep, _setup_devices
from graspjax.model.hand import dlr_hit2
from graspjax.verify.mjcf import write_hand_mjcf


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2
        self.exit(2, f"graspjax: error: {message}\n")


def _parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="graspjax", description="JAX-differentiable grasp synthesis for the DLR/HIT II hand.")
    ap.add_argument("--debug", action="store_true", help="show tracebacks")
    ap.add_argument("--no-compile-cache", action="store_true",
                    help="do not keep compiled programs in the persistent cache (default: $GRASPJAX_CACHE_DIR, "
                    "else ~/.cache/graspjax/jax)")
    sub = ap.add_subparsers(dest="cmd")
    g = sub.add_parser("grasp", help="evaluate a grasp and print a table (default command)")
    g.add_argument("file", nargs="?", help="TOML file with [hand], [object], [contact], [grasp] tables; "
                   "missing entries take the built-in grasp's values")
    g.add_argument("--json", action="store_true", help="print the report as JSON")
    g.add_argument("--fingertip-radius", type=float, help="override hand.fingertip_radius [m]")
    g.add_argument("--mu", type=float, help="override contact.mu")
    sw = sub.add_parser("sweep", help="optimize grasps from many random restarts at once (thesis ch. 4-6)")
    sw.add_argument("config", nargs="?", help="sweep configuration (TOML, see configs/); default: the built-in "
                    "default sweep (DLR/HIT II, ⌀4 cm cylinder, joint-angle formulation, non-penetration on)")
    sw.add_argument("--restarts", type=int, help="number of random restarts (overrides sweep.restarts)")
    sw.add_argument("--seed", type=int, help="random seed (overrides sweep.seed)")
    sw.add_argument("--out", help="output directory (default: sweep_out)")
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
    sw.add_argument("--thesis-constraints", action="store_true",
                    help="reproduction mode: the thesis' constraints only (point fingertips, non-penetration off; "
                    "links may pass through the object, docs/model.md §5)")
    sw.add_argument("--print-config", action="store_true", help="print the effective configuration and exit")
    sw.add_argument("--no-contact-check", action="store_true",
                    help="skip the MJX contact check of the grasps (contact_check.enabled = false)")
    im = sub.add_parser("improve", help="run SGI (thesis ch. 7) from the best grasp of a sweep's output directory")
    im.add_argument("dir", help="a directory written by graspjax sweep")
    im.add_argument("--method", choices=("sign", "line_search"), default="sign")
    im.add_argument("--steps", type=int, default=240, help="maximum SGI iterations")
    ev = sub.add_parser("evaluate", help="physics validation of a sweep's grasps in MuJoCo (six pushes, [physics] "
                        "table); results go into DIR/summary.json")
    ev.add_argument("dir", help="a directory written by graspjax sweep")
    ev.add_argument("--all", action="store_true", help="simulate every restart, not only the analytically feasible ones")
    mj = sub.add_parser("mjcf", help="write the hand's MJCF model")
    mj.add_argument("--out", required=True, help="output path (.xml)")
    mj.add_argument("--fingertip-radius", type=float, default=0.0)
    for p in (g, mj, sw, im, ev):
        p.error = _Parser.error.__get__(p)  # type: ignore[method-assign]
        # also after the command (graspjax sweep --no-compile-cache); SUPPRESS keeps the top-level value
        p.add_argument("--no-compile-cache", action="store_true", default=argparse.SUPPRESS,
                       help="do not keep compiled programs in the persistent cache")
    return ap


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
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
            path = write_hand_mjcf(target, hand)
            print(f"wrote {path}  (view: python -m mujoco.viewer --mjcf={path})")
            return 0
        if args.cmd == "sweep":
            return _cmd_sweep(args)
        if args.cmd == "improve":
            return _cmd_improve(args)
        if args.cmd == "evaluate":
            return _cmd_evaluate(args)
        file = getattr(args, "file", None)
        cfg = _load(file)
        if getattr(args, "fingertip_radius", None) is not None:
            cfg["hand"]["fingertip_radius"] = args.fingertip_radius
        if getattr(args, "mu", None) is not None:
            cfg["contact"]["mu"] = args.mu
        rep = evaluate(cfg, source=file or "built-in grasp")
        if getattr(args, "json", False):
            print(json.dumps(rep, indent=2))
        else:
            _print_table(rep)
        return 0
    except KeyboardInterrupt:
        print("graspjax: interrupted (files already written are complete)", file=sys.stderr)
        return 130
    except (UsageError, ValueError, OSError) as exc:
        if args.debug:
            raise
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        print(f"graspjax: error: {msg}", file=sys.stderr)
        return 2
    except Exception as exc:  # noqa: BLE001 - a bug, not bad input: one line, exit 1, --debug for the traceback
        if args.debug:
            raise
        msg = str(exc).splitlines()[0] if str(exc) else ""
        print(f"graspjax: internal error: {type(exc).__name__}: {msg} (please report it; --debug shows the traceback)",
              file=sys.stderr)
        return 1
