"""Reproduce thesis ch. 7 (SGI): ⌀6 cm cylinder and ⌀4 cm sphere, 2 N, μ = 0.8.

Runs :func:`graspjax.improve` from the initial grasps in ``configs/grasps/sgi_*.toml`` with the
thesis' sign-step rule (Alg. 2) and with the projected-gradient line search, and writes the
iterations and the initial and final F, M_ref/M and Q to ``benchmarks/results/sgi_ch7.json`` and the
per-iteration components (the analogue of the thesis' Figs. 7.3 and 7.5) to ``sgi_ch7.png``.
Thesis-constraint grasps (links may penetrate the object): a reproduction, labelled so.

    python -m benchmarks.sgi_ch7 [--weights 1,0.3,0.3] [--max-iterations 400]
"""
from __future__ import annotations

import argparse
import pathlib
import sys
import time
import tomllib

import jax

ROOT = pathlib.Path(__file__).resolve().parents[1]


def load(name: str):
    """Object, p0 = (surface coordinates of the fingertips, wrist) and μ from a grasp file."""
    import numpy as np

    import graspjax as gj

    cfg = tomllib.loads((ROOT / "configs" / "grasps" / name).read_text())
    o = cfg["object"]
    obj = gj.cylinder(o["radius"], o["height"], mass=o["mass"]) if o["type"] == "cylinder" else gj.sphere(o["radius"], mass=o["mass"])
    q, wrist = np.array(cfg["grasp"]["q"]), np.array(cfg["grasp"]["wrist"])
    coords = np.asarray(gj.model.surfaces.surface_coordinates(obj, gj.fingertip_positions(gj.dlr_hit2(), q, wrist)))
    return obj, np.concatenate([coords[:, 0], coords[:, 1], wrist]), cfg["contact"]["mu"]


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--weights", default="1,0.3,0.3", help="wF,wM,wQ of eq. 7.12 (wM multiplies M_ref/M)")
    ap.add_argument("--max-iterations", type=int, default=400)
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    jax.config.update("jax_enable_x64", True)
    import numpy as np

    import graspjax as gj
    from benchmarks._common import machine_info, write_json

    weights = tuple(float(v) for v in args.weights.split(","))
    hand = gj.dlr_hit2()
    runs = []
    for label, cfg in [("cylinder 6 cm", "sgi_cylinder_6cm.toml"), ("sphere 4 cm", "sgi_sphere_4cm.toml")]:
        obj, p0, mu = load(cfg)
        for method in ("sign", "line_search"):
            t0 = time.perf_counter()
            r = gj.improve(hand, obj, p0, mu=mu, weights=weights, method=method, max_iterations=args.max_iterations)
            seconds = time.perf_counter() - t0
            h = r.history
            row = {"object": label, "method": method, "iterations": r.iterations, "stop_reason": r.stop_reason,
                   "seconds_incl_compile": seconds,
                   "initial": {k: float(h[k][0]) for k in ("z", "F", "inv_M", "Q")},
                   "final": {k: float(h[k][-1]) for k in ("z", "F", "inv_M", "Q")},
                   "best_z": float(np.min(h["z"])), "p_final": [float(v) for v in r.p],
                   "history": {k: [float(v) for v in h[k]] for k in ("z", "F", "inv_M", "Q")}}
            runs.append(row)
            print(f"{label:14s} {method:11s} {r.iterations:4d} it  F {row['initial']['F']:.3f} -> {row['final']['F']:.3f} N"
                  f"  M_ref/M {row['initial']['inv_M']:.3f} -> {row['final']['inv_M']:.3f}"
                  f"  Q {row['initial']['Q']:.3f} -> {row['final']['Q']:.3f}  ({r.stop_reason})", flush=True)
    payload = {"benchmark": "sgi_ch7", "mode": "reproduction (thesis constraints; links may penetrate)",
               "weights": weights, "machine": machine_info(), "runs": runs}
    path = write_json("sgi_ch7", payload, args.out)
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib not installed: no plot", file=sys.stderr)
    else:
        fig, axes = plt.subplots(2, 2, figsize=(10, 7), sharex=False)
        for ax, row in zip(axes.ravel(), runs):
            for key, name in (("F", "F [N]"), ("inv_M", "M_ref / M"), ("Q", "Q")):
                ax.plot(row["history"][key], label=name)
            ax.set_title(f"{row['object']}, {row['method']} ({row['iterations']} it)")
            ax.set_xlabel("iteration")
            ax.legend()
        fig.suptitle("SGI (thesis ch. 7 reproduction, thesis constraints)")
        fig.tight_layout()
        png = pathlib.Path(path).with_suffix(".png")
        fig.savefig(png, dpi=110)
        print(f"wrote {png}")
    print(f"wrote {path}")
    return payload


if __name__ == "__main__":
    main()
