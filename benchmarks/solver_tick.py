"""What one solver tick costs on problem 4b, and which part of it the non-penetration rows take.

One tick of :func:`graspjax.solvers.augmented_lagrangian.al_solve` evaluates the augmented Lagrangian and its gradient once
per lane. This script times, under ``jit(vmap(value_and_grad(...)))`` over a batch of the
sweep's own random starts (⌀4 cm cylinder, 10 mm fingertips, the ``contact_physics`` set-up):

* ``thesis``: the 4b problem's terms under the thesis' constraints (docs/model.md §8.3);
* ``non_penetration``: the same with the 271 clearance rows (the shipped default);
* the clearance rows alone, and their parts: the capsules (forward kinematics),
  the object search (capsules and mounts against the cylinder, bisection), the palm search
  (capsules against the palm box, bisection) and the closed-form finger pairs.

The parts overlap (each one includes the capsules), so they do not add up to the whole. The
difference between ``non_penetration`` and ``thesis`` is what the non-penetration constraints
cost per tick. Multiply it by the ticks per restart (about 1 200 L-BFGS steps plus line-search
trials on 4b with non-penetration) to get their share of a sweep. Each row has the compile
time, the median seconds per call, and µs per lane. Writes
``benchmarks/results/solver_tick_<backend>_<dtype>_<batch>.json``.

    python -m benchmarks.solver_tick                    # batch 256, float64
    python -m benchmarks.solver_tick --batch 16384 --float32
"""

from __future__ import annotations

import argparse
import pathlib

import jax

from benchmarks._common import lagrangian_like, machine_info, time_jitted, write_json

CONFIG = pathlib.Path(__file__).resolve().parents[1] / "configs" / "ch4b_joint_cylinder_4cm.toml"


def _rows(batch: int, dtype, repeats: int) -> list[dict]:
    import jax.numpy as jnp

    from graspjax.grasp.clearance import MEDIAL, clearance_vector, clearances, hand_capsules
    from graspjax.grasp.distances import segment_object_distance
    from graspjax.io.config import load_config
    from graspjax.optimize.problem import build_problem
    from graspjax.optimize.starts import initial_guesses

    # the parts of the clearance rows have no public entry point yet (issue 34): the palm box of a
    # wrist pose, the capsules' coordinate-major endpoints and the closed-form finger pairs
    from graspjax.grasp.clearance import capsule_endpoints, palm_box, self_pairs

    base = load_config(CONFIG)
    probs = {}
    for pen in (False, True):
        cfg = base.replace(sweep={"restarts": batch, "seed": 0}, hand={"fingertip_radius": 0.010},
                           problem={"non_penetration": pen})
        prob = build_problem(cfg, dtype=dtype)
        probs[pen] = prob
        if pen:
            x0 = jnp.asarray(initial_guesses(prob, cfg, batch, 0)[0], dtype)
    prob = probs[True]
    hand, obj = prob.hand, prob.obj
    nc, nq = hand.n_fingers, hand.n_q

    def posture(x):  # the 4b decision vector: (λ, q, wrist)
        return x[3 * nc: 3 * nc + nq], x[3 * nc + nq:]

    def capsules(x):
        return hand_capsules(hand, *posture(x))

    def distances(obj, a, b):  # segments a -> b, coordinate-major (3, k), against an object
        return segment_object_distance(obj, a.T, b.T)

    def object_search(x):  # all four capsules of every finger and the mounts against the object
        P0, P1, M0, M1 = capsule_endpoints(capsules(x))
        return jnp.sum(distances(obj, jnp.concatenate([P0.reshape(3, -1), M0], 1),
                                 jnp.concatenate([P1.reshape(3, -1), M1], 1)) ** 2)

    def palm_search(x):  # the medial, distal and tip capsules against the palm box
        P0, P1, _, _ = capsule_endpoints(capsules(x))
        palm = palm_box(hand, posture(x)[1])
        return jnp.sum(distances(palm, P0[:, :, MEDIAL:].reshape(3, -1), P1[:, :, MEDIAL:].reshape(3, -1)) ** 2)

    def finger_pairs(x):
        caps = capsules(x)
        pairs, mounts = self_pairs(caps, *capsule_endpoints(caps))
        return jnp.sum(pairs ** 2) + jnp.sum(mounts ** 2)

    parts = {
        "thesis": lagrangian_like(probs[False]),
        "non_penetration": lagrangian_like(prob),
        "clearance_rows": lambda x: jnp.sum(clearance_vector(clearances(hand, obj, *posture(x))) ** 2),
        "capsules": lambda x: jnp.sum(capsules(x).segments ** 2),
        "object_search": object_search,
        "palm_search": palm_search,
        "finger_pairs": finger_pairs,
    }
    rows = []
    for name, f in parts.items():
        fn = jax.jit(jax.vmap(jax.value_and_grad(f)))
        t = time_jitted(fn, x0, repeats=repeats)
        rows.append({"part": name, "batch": batch, "compile_s": t["compile_s"], "median_s": t["median_s"],
                     "per_lane_us": 1e6 * t["median_s"] / batch, "samples_s": t["samples_s"]})
        print(f"{name:16s} B={batch:6d} median {1e3 * t['median_s']:9.3f} ms  {rows[-1]['per_lane_us']:8.2f} µs/lane  "
              f"compile {t['compile_s']:5.1f} s", flush=True)
    return rows


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, default=256)
    ap.add_argument("--float32", action="store_true", help="float32 instead of float64")
    ap.add_argument("--repeats", type=int, default=9)
    ap.add_argument("--out", default=None, help="folder for the JSON (default benchmarks/results)")
    args = ap.parse_args(argv)
    if args.batch < 1:
        ap.error("--batch must be >= 1")
    if not args.float32:
        jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp

    dtype = jnp.float32 if args.float32 else jnp.float64
    info = machine_info()
    rows = _rows(args.batch, dtype, args.repeats)
    by = {r["part"]: r["median_s"] for r in rows}
    summary = {"non_penetration_over_thesis": by["non_penetration"] / by["thesis"],
               "clearance_rows_share": by["clearance_rows"] / by["non_penetration"]}
    print(f"non-penetration / thesis per tick: {summary['non_penetration_over_thesis']:.2f}x; "
          f"clearance rows alone: {100 * summary['clearance_rows_share']:.0f} % of the non-penetration tick")
    payload = {"machine": info, "dtype": str(jnp.dtype(dtype)), "config": CONFIG.name, "rows": rows, "summary": summary}
    name = f"solver_tick_{jax.default_backend()}_{jnp.dtype(dtype).name}_{args.batch}"
    print(f"wrote {write_json(name, payload, args.out)}")
    return payload


if __name__ == "__main__":
    main()
