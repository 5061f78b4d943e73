"""Issue 35: the physics test on C MuJoCo and on MJX, same grasps, same host, same run.

    python -m benchmarks.physics_engines [--grasps 8] [--batch W] [--restarts R] [--open-fraction 0.25]
                                         [--force-time 2.0] [--squeeze-time 0.3] [--float32] [--out DIR]

Grasps: the feasible restarts of a default sweep (``graspjax.SweepConfig()``: 4b, ⌀4 cm cylinder,
10 mm fingertip spheres; ``--restarts`` restarts, seed 0), tiled to ``--grasps``; a fraction
``--open-fraction`` of them with the fingers' flexion joints opened by 0.4 rad, so that their
fingertips leave the surface and the object is dropped (known failures, for the agreement).
Both engines run the protocol of docs/checks-and-physics.md on the same grasps
(:func:`graspjax.verify.physics.validate_grasps`, ``engine="c"`` with all cores and ``"mjx"`` with
``--batch`` worlds at a time). Reported: validated grasps per second of the simulation alone
(``simulate_s``; for MJX after a warm-up call that compiles the batch shape, so without the
compilation, which is reported separately), and the agreement of the verdicts (success and
outcome held / dropped / unstable per grasp, and per push). JSON with machine and device in
benchmarks/results/physics_engines_<backend>_<grasps>.json. Ready for a GPU at >= 1024 grasps
(``--batch 6144``: 1024 grasps x 6 pushes per chunk); on the CPU use a small ``--grasps``.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import jax

import numpy as np  # noqa: E402

from benchmarks._common import device_info, log, machine_info, peak_memory, write_json  # noqa: E402


def _grasps(n: int, restarts: int, open_fraction: float):
    """(hand, obj, mass, q, wrist, opened) for ``n`` grasps of the default sweep."""
    import graspjax as gj
    from graspjax.optimize.problem import build_problem

    cfg = gj.SweepConfig()
    res = gj.sweep(cfg, restarts=restarts, seed=0, history=False)
    ok = np.flatnonzero(res.feasible)
    if ok.size == 0:
        raise SystemExit(f"no feasible grasp in {restarts} restarts; raise --restarts")
    prob = build_problem(res.config)
    idx = np.resize(ok, n)
    q, wrist = np.array(res.q[idx], np.float64), np.array(res.wrist[idx], np.float64)
    opened = np.zeros(n, bool)
    k = int(round(open_fraction * n))
    if k:
        opened[np.linspace(0, n - 1, k).round().astype(int)] = True
        lo = np.asarray(prob.hand.q_min, np.float64)
        q[opened, 1::3] -= 0.4
        q[opened, 2::3] -= 0.4
        q[opened] = np.maximum(q[opened], lo)
    return prob.hand, prob.obj, float(res.config.object.mass), q, wrist, opened, int(ok.size)


def _outcome(rep) -> np.ndarray:
    """"held" / "dropped" / "unstable" per grasp (graspjax.verify.physics_check's outcome classes)."""
    from graspjax.verify.physics_check import OUTCOME_NAMES, outcomes

    return np.array([OUTCOME_NAMES[int(k)] for k in outcomes(rep)])


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grasps", type=int, default=8)
    ap.add_argument("--batch", type=int, default=None, help="MJX worlds per chunk (default: all, at most 1536)")
    ap.add_argument("--restarts", type=int, default=16)
    ap.add_argument("--open-fraction", type=float, default=0.25)
    ap.add_argument("--force-time", type=float, default=None, help="[s] push duration (default: the protocol's)")
    ap.add_argument("--squeeze-time", type=float, default=None)
    ap.add_argument("--float32", action="store_true", help="MJX in float32 (default float64)")
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    jax.config.update("jax_enable_x64", not args.float32)
    from graspjax.verify import physics

    params = physics.PhysicsConfig()
    for key, value in (("force_time", args.force_time), ("squeeze_time", args.squeeze_time)):
        if value is not None:
            params = dataclasses.replace(params, **{key: value})
    t0 = time.perf_counter()
    hand, obj, mass, q, wrist, opened, n_feasible = _grasps(args.grasps, args.restarts, args.open_fraction)
    log(f"{args.grasps} grasps ({n_feasible} distinct feasible, {int(opened.sum())} opened) in "
        f"{time.perf_counter() - t0:.1f} s")

    rep_c = physics.validate_grasps(hand, obj, mass, q, wrist, params, engine="c")
    log(f"C: {rep_c.timings['simulate_s']:.2f} s simulate, {rep_c.timings['threads']} threads")
    # warm-up: the same model and batch shape for one step per phase compiles the MJX program
    one_step = dataclasses.replace(params, squeeze_time=params.timestep, force_time=params.timestep)
    t = time.perf_counter()
    physics.validate_grasps(hand, obj, mass, q, wrist, one_step, engine="mjx", batch=args.batch)
    warm_s = time.perf_counter() - t
    log(f"MJX warm-up (compilation): {warm_s:.1f} s")
    rep_m = physics.validate_grasps(hand, obj, mass, q, wrist, params, engine="mjx", batch=args.batch)
    log(f"MJX: {rep_m.timings['simulate_s']:.2f} s simulate, batch {rep_m.timings['batch']}")

    n = args.grasps
    oc, om = _outcome(rep_c), _outcome(rep_m)
    disagree = np.flatnonzero(oc != om)
    per_push = rep_c.direction_ok == rep_m.direction_ok

    def engine_row(rep, extra):
        sim = rep.timings["simulate_s"]
        return {**extra, "simulate_s": sim, "setup_s": rep.timings["setup_s"], "total_s": rep.timings["total_s"],
                "grasps_per_s": n / sim if sim > 0 else None, "world_steps": rep.timings["steps"],
                "outcomes": {k: int(np.sum(_outcome(rep) == k)) for k in ("held", "dropped", "unstable")},
                "displacement_max_m": float(np.max(rep.displacement)), "rotation_max_rad": float(np.max(rep.rotation))}

    payload = {
        "benchmark": "physics_engines", "machine": machine_info(), "device": device_info(),
        "protocol": {"squeeze_time_s": params.squeeze_time, "force_time_s": params.force_time,
                     "timestep_s": params.timestep, "impratio": params.impratio,
                     "noslip_iterations_c": params.noslip_iterations, "squeeze_mode": params.squeeze_mode},
        "grasps": n, "distinct_feasible": n_feasible, "opened": int(opened.sum()),
        "c": engine_row(rep_c, {"engine": "C MuJoCo mujoco.rollout", "threads": rep_c.timings["threads"]}),
        "mjx": engine_row(rep_m, {"engine": "MJX (JAX)", "batch": rep_m.timings["batch"],
                                  "dtype": rep_m.timings["dtype"], "warmup_compile_s": warm_s}),
        "agreement": {"success": float(np.mean(rep_c.success == rep_m.success)),
                      "outcome": float(np.mean(oc == om)), "per_push": float(np.mean(per_push)),
                      "disagreeing_grasps": [{"index": int(i), "opened": bool(opened[i]), "c": str(oc[i]),
                                              "mjx": str(om[i]),
                                              "c_displacement_m": rep_c.displacement[i].tolist(),
                                              "mjx_displacement_m": rep_m.displacement[i].tolist(),
                                              "c_rotation_rad": rep_c.rotation[i].tolist(),
                                              "mjx_rotation_rad": rep_m.rotation[i].tolist()} for i in disagree],
                      "displacement_abs_diff_max_m": float(np.max(np.abs(rep_c.displacement - rep_m.displacement)
                                                                  * (oc == om)[:, None]))},
        "memory": peak_memory(),
    }
    c_rate, m_rate = payload["c"]["grasps_per_s"], payload["mjx"]["grasps_per_s"]
    print(f"grasps {n}: C {c_rate:.3g} grasps/s ({rep_c.timings['threads']} threads), MJX {m_rate:.3g} grasps/s "
          f"(batch {rep_m.timings['batch']}, {rep_m.timings['dtype']}), outcome agreement "
          f"{payload['agreement']['outcome']:.3f}, per push {payload['agreement']['per_push']:.3f}")
    path = write_json(f"physics_engines_{jax.default_backend()}_{n}", payload, args.out)
    log(f"wrote {path}")
    return payload


if __name__ == "__main__":
    main()
