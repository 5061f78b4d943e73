"""Issue 35: what an MJX world-step of the physics test's scene costs under each solver setting.

    python -m benchmarks.mjx_step_settings [--worlds 2048] [--steps 40] [--float32] [--variants ...] [--out DIR]

The scene is the MJX validation model of :func:`graspjax.verify.mjx_physics.mjx_physics_xml` for
the collision-free default grasp of ``tests/data/grasp_cylinder_4cm_collision_free.json`` (fingers
on the ⌀4 cm cylinder, servo targets 0.1 rad further in on the flexion joints: the fingers press
and the contacts are active), replicated
into ``--worlds`` worlds. Each variant sets ``opt.solver``, ``opt.iterations``,
``opt.ls_iterations`` and ``opt.tolerance`` on the MjModel before ``mjx.put_model``; a jitted,
vmapped ``lax.fori_loop`` of ``--steps`` steps is compiled by a first call and the median of three
timed calls gives world-steps per second. Also recorded: the object's displacement after the
steps (a setting that changes the physics shows as a different displacement). A first GPU measurement
(H100, 2026-12-24, float64, CG, 100 iterations at 1e-8) was below 3 × 10³ world-steps/s at
3072 worlds, far from what issue 35's goals need (~10⁶).
"""

from __future__ import annotations

import argparse
import json
import pathlib
import time

import jax
import numpy as np

from benchmarks._common import device_info, log, machine_info, write_json

VARIANTS = {
    "cg100": ("CG", 100, 50, 1e-8),
    "cg20": ("CG", 20, 10, 1e-6),
    "cg5": ("CG", 5, 5, 1e-6),
    "newton100": ("NEWTON", 100, 50, 1e-8),
    "newton4": ("NEWTON", 4, 6, 1e-6),
}


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--worlds", type=int, default=2048)
    ap.add_argument("--steps", type=int, default=40)
    ap.add_argument("--float32", action="store_true")
    ap.add_argument("--variants", default=",".join(VARIANTS))
    ap.add_argument("--pairs", default="grasp", help="comma-separated pair sets of mjx_physics_xml: grasp, object")
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    jax.config.update("jax_enable_x64", not args.float32)
    import jax.numpy as jnp
    import mujoco
    from mujoco import mjx

    import graspjax as gj
    from graspjax.verify import mjx_physics
    from graspjax.model.kinematics import rotation_xyz_fixed
    from graspjax.verify.mjcf import finger_joint_names, object_geom_attributes

    def quat_of(R):
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, np.ascontiguousarray(R, np.float64).reshape(9))
        return quat

    data = json.loads((pathlib.Path(__file__).parents[1] / "tests/data/grasp_cylinder_4cm_collision_free.json").read_text())
    o = data["object"]
    hand, obj = gj.dlr_hit2(data["fingertip_radius"]), gj.cylinder(o["radius"], o["height"])
    q, wrist = np.array(data["q"]), np.array(data["wrist"])
    rows = []
    for pairs, name in [(p, v) for p in args.pairs.split(",") for v in args.variants.split(",")]:
        xml = mjx_physics.mjx_physics_xml(hand, obj, o["mass"], pairs=pairs)
        solver, iterations, ls_iterations, tol = VARIANTS[name]
        m = mujoco.MjModel.from_xml_string(xml)
        m.opt.solver = getattr(mujoco.mjtSolver, f"mjSOL_{solver}")
        m.opt.iterations, m.opt.ls_iterations, m.opt.tolerance = iterations, ls_iterations, tol
        # the grasp posture (object placed as the validator does)
        d_c = mujoco.MjData(m)
        adr = np.array([m.joint(n).qposadr[0] for f in hand.finger_names for n in finger_joint_names(f)])
        src = np.array([3 * i + min(j, 2) for i in range(hand.n_fingers) for j in range(4)])
        d_c.qpos[adr] = q[src]
        # the object's geom frame in the wrist frame, as the validator places it (verify/physics_model.py)
        R = np.asarray(rotation_xyz_fixed(jnp.asarray(wrist[3:], jnp.float64)), np.float64)
        R_world_geom = np.zeros(9)
        mujoco.mju_quat2Mat(R_world_geom, np.array(object_geom_attributes(obj)["quat"].split(), float))
        free = m.joint("object_free").qposadr[0]
        d_c.qpos[free:free + 3] = R.T @ (np.asarray(obj.position) - wrist[:3])
        d_c.qpos[free + 3:free + 7] = quat_of(R.T @ R_world_geom.reshape(3, 3))
        # servo targets 0.1 rad further in on both flexion joints: the fingers press, the contacts are active
        d_c.ctrl[:] = q + 0.1 * (np.arange(q.size) % 3 != 0)
        t = time.perf_counter()
        mm = mjx.put_model(m)
        d0 = mjx.make_data(mm)
        d0 = d0.replace(qpos=jnp.asarray(d_c.qpos, d0.qpos.dtype), ctrl=jnp.asarray(d_c.ctrl, d0.qpos.dtype))
        batch = jax.tree.map(lambda x: jnp.broadcast_to(x, (args.worlds, *x.shape)) if isinstance(x, jax.Array) else x, d0)

        @jax.jit
        def run(d):
            def body(_, d):
                return jax.vmap(mjx.step, in_axes=(None, 0))(mm, d)
            with jax.numpy_rank_promotion("allow"):
                return jax.lax.fori_loop(0, args.steps, body, d)

        out = jax.block_until_ready(run(batch))
        compile_s = time.perf_counter() - t
        times = []
        for _ in range(3):
            t = time.perf_counter()
            out = jax.block_until_ready(run(batch))
            times.append(time.perf_counter() - t)
        sec = float(np.median(times))
        disp = float(np.linalg.norm(np.asarray(out.qpos[0, free:free + 3]) - d_c.qpos[free:free + 3]))
        row = {"variant": name, "pairs": pairs, "contact_slots": int(d0._impl.contact.geom.shape[0]),
               "solver": solver, "iterations": iterations, "ls_iterations": ls_iterations,
               "tolerance": tol, "worlds": args.worlds, "steps": args.steps, "compile_s": compile_s,
               "seconds_per_call": sec, "world_steps_per_s": args.worlds * args.steps / sec,
               "object_displacement_m": disp}
        rows.append(row)
        log(f"{pairs}/{name} ({row['contact_slots']} contact slots): {row['world_steps_per_s']:.3g} world-steps/s (compile {compile_s:.1f} s), object moved "
            f"{1e3 * disp:.3f} mm in {args.steps} steps")
        payload = {"benchmark": "mjx_step_settings", "machine": machine_info(), "device": device_info(),
                   "dtype": "float32" if args.float32 else "float64", "rows": rows}
        path = write_json(f"mjx_step_settings_{jax.default_backend()}_{'f32' if args.float32 else 'f64'}", payload, args.out)
    log(f"wrote {path}")
    return payload


if __name__ == "__main__":
    main()
