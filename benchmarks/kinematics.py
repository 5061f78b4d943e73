"""Throughput of the jitted kinematics and grasp-evaluation pipeline vs MuJoCo C.

Measures, for batches of postures: forward kinematics, closed-form IK, the hand Jacobian
(eq. 2.12) and a whole grasp evaluation (FK, normals, contact frames, G, J, H, M, Q and F of
the minimum-norm force) under ``jit``,
with compile time reported separately; the baseline is MuJoCo C's ``mj_kinematics`` (+
``mj_jacSite`` for the Jacobian) on the generated MJCF, one posture at a time on one core, in
the same run (a Python loop over postures: it includes the per-call overhead of MuJoCo's Python
bindings, a few µs, which a C caller would not pay). Writes
``benchmarks/results/kinematics_<backend>_<dtype>.json``.

    python -m benchmarks.kinematics                 # default batches 1 ... 65536
    python -m benchmarks.kinematics --batches 1,1024 --float32
"""
from __future__ import annotations

import argparse
import sys
import time

import jax

from benchmarks._common import machine_info, time_jitted, write_json


def _mujoco_baseline(hand, q, wrist, with_jacobian: bool) -> float:
    """Seconds per posture of MuJoCo C kinematics (single thread, Python loop over postures)."""
    import mujoco
    import numpy as np

    from graspjax.verify import mjcf

    model = mujoco.MjModel.from_xml_string(mjcf.hand_mjcf(hand))
    data = mujoco.MjData(model)
    qpos = mjcf.qpos_from_q(model, hand, q, wrist)
    site_ids = [model.site(f"{f}_tip").id for f in hand.finger_names]
    jacp = np.zeros((3, model.nv))
    t0 = time.perf_counter()
    for k in range(len(qpos)):
        data.qpos[:] = qpos[k]
        mujoco.mj_kinematics(model, data)
        if with_jacobian:
            mujoco.mj_comPos(model, data)
            for s in site_ids:
                mujoco.mj_jacSite(model, data, jacp, None, s)
    return (time.perf_counter() - t0) / len(qpos)


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batches", default="1,16,256,4096,65536")
    ap.add_argument("--float32", action="store_true", help="float32 instead of float64")
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--baseline-postures", type=int, default=2000)
    ap.add_argument("--out", default=None, help="folder for the JSON (default benchmarks/results)")
    args = ap.parse_args(argv)
    if not args.float32:
        jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp
    import numpy as np

    import graspjax as gj

    dtype = jnp.float32 if args.float32 else jnp.float64
    hand = gj.dlr_hit2(dtype=dtype)
    rng = np.random.default_rng(0)

    def sample(n):
        q = rng.uniform(np.asarray(hand.q_min), np.asarray(hand.q_max), (n, 15))
        w = np.concatenate([rng.uniform(-0.1, 0.1, (n, 3)), rng.uniform(-np.pi, np.pi, (n, 3))], 1)
        return jnp.asarray(q, dtype), jnp.asarray(w, dtype)

    rows = []
    for B in [int(b) for b in args.batches.split(",")]:
        q, w = sample(B)
        p = gj.fingertip_positions(hand, q, w)
        R = jnp.broadcast_to(jnp.eye(3, dtype=dtype), (B, 5, 3, 3))
        # a fresh jit per case and batch, so that the first call measures the compile time
        def evaluate(q, w, obj=gj.cylinder(0.02, 0.15, dtype=dtype)):
            """Whole grasp evaluation: tips, normals, frames, G, J, H, M, Q, F of f = G†(-w)."""
            p_tip = gj.fingertip_positions(hand, q, w)
            R_c = gj.contact_frames(gj.model.surfaces.surface_normal(obj, p_tip))
            G = gj.grasp_matrix(p_tip, None, obj.position, frames=R_c)
            J = gj.hand_jacobian(hand, q, w, R_c, p_tip)
            H = gj.grasp.contacts.hand_object_jacobian(G, J)
            f0 = jnp.einsum("...ij,j->...i", gj.grasp.contacts.grasp_pinv(G), -gj.weight_wrench(obj))
            return gj.force_norm(f0), gj.manipulability(J), gj.grasp.metrics.joint_limit_distance(q, hand.q_min, hand.q_max), H

        cases = {
            "grasp_evaluation": (jax.jit(evaluate), (q, w)),
            "fingertip_positions": (jax.jit(lambda q, w: gj.fingertip_positions(hand, q, w)), (q, w)),
            "link_frames": (jax.jit(lambda q, w: gj.model.kinematics.link_frames(hand, q, w)), (q, w)),
            "inverse_kinematics": (jax.jit(lambda p, w: gj.inverse_kinematics(hand, p, w)), (p, w)),
            "hand_jacobian": (jax.jit(lambda q, w, R: gj.hand_jacobian(hand, q, w, R)), (q, w, R)),
        }
        for name, (fn, fargs) in cases.items():
            print(f"  {name} batch {B} ...", file=sys.stderr, flush=True)
            t = time_jitted(fn, *fargs, repeats=args.repeats)
            rows.append({"op": name, "batch": B, **t, "per_item_us": 1e6 * t["median_s"] / B, "items_per_s": B / t["median_s"]})
    qb, wb = sample(args.baseline_postures)
    base = {
        "mj_kinematics_s": _mujoco_baseline(hand, np.asarray(qb, np.float64), np.asarray(wb, np.float64), False),
        "mj_kinematics_jacSite_s": _mujoco_baseline(hand, np.asarray(qb, np.float64), np.asarray(wb, np.float64), True),
        "postures": args.baseline_postures,
    }
    ref = {"fingertip_positions": base["mj_kinematics_s"], "link_frames": base["mj_kinematics_s"],
           "hand_jacobian": base["mj_kinematics_jacSite_s"]}
    for r in rows:
        r["speedup_vs_mujoco_c"] = (ref[r["op"]] / (r["median_s"] / r["batch"])) if r["op"] in ref else None
    payload = {"benchmark": "kinematics", "dtype": str(jnp.dtype(dtype)), "machine": machine_info(), "mujoco_c_baseline": base, "rows": rows}
    path = write_json(f"kinematics_{jax.default_backend()}_{jnp.dtype(dtype).name}", payload, args.out)
    print(f"{'op':22s} {'batch':>6s} {'compile s':>9s} {'median s':>10s} {'us/item':>9s} {'items/s':>11s} {'x MuJoCo C':>10s}")
    for r in rows:
        sp = f"{r['speedup_vs_mujoco_c']:.1f}" if r["speedup_vs_mujoco_c"] else "-"
        print(f"{r['op']:22s} {r['batch']:6d} {r['compile_s']:9.3f} {r['median_s']:10.3g} {r['per_item_us']:9.3f} {r['items_per_s']:11.3g} {sp:>10s}")
    print(f"MuJoCo C baseline: mj_kinematics {1e6 * base['mj_kinematics_s']:.2f} us/posture, "
          f"+ 5 x mj_jacSite {1e6 * base['mj_kinematics_jacSite_s']:.2f} us/posture (one core)")
    print(f"wrote {path}")
    return payload


if __name__ == "__main__":
    main()
