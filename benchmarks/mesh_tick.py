"""What one solver tick costs on a mesh object against the analytic cylinder (issue 37's speed goal).

One tick of :func:`graspjax.solvers.augmented_lagrangian.al_solve` evaluates the augmented
Lagrangian and its gradient once per lane. This script times, as ``benchmarks/solver_tick.py`` does,
``jit(vmap(value_and_grad(...)))`` of the 4b problem's z plus a quadratic penalty of every row over
the sweep's own random starts, for

* ``cylinder``: the analytic ⌀4 cm cylinder (``configs/default.toml``);
* ``cylinder_mesh``: the same cylinder as a 256-sided mesh (``configs/mesh_cylinder_4cm.toml``),
  through the sampled signed distance (docs/meshes.md);
* ``mug``: the mug mesh (``configs/mesh_mug.toml``),

each with the non-penetration rows (the shipped default) and under the thesis' constraints (the
signed-distance equality alone). The goal: a non-penetration tick on a mesh costs at most 2× the
analytic cylinder's, at 16 384 lanes on one GPU and at 256 on the 2-core CPU. Writes
``benchmarks/results/mesh_tick_<backend>_<dtype>_<batch>.json``.

    python -m benchmarks.mesh_tick                      # batch 256, float64
    python -m benchmarks.mesh_tick --batch 16384
"""

from __future__ import annotations

import argparse

import jax

from benchmarks._common import (
    CONFIGS,
    device_info,
    lagrangian_like,
    machine_info,
    time_jitted,
    write_json,
)

OBJECTS = {"cylinder": "default.toml", "cylinder_mesh": "mesh_cylinder_4cm.toml", "mug": "mesh_mug.toml"}


def _rows(batch: int, dtype, repeats: int, resolution: int | None) -> list[dict]:
    import jax.numpy as jnp

    from graspjax.io.config import load_config
    from graspjax.optimize.problem import build_problem
    from graspjax.optimize.starts import initial_guesses

    rows = []
    for name, config in OBJECTS.items():
        base = load_config(CONFIGS / config).replace(sweep={"restarts": batch, "seed": 0})
        if resolution and base.object.type == "mesh":
            base = base.replace(object={"resolution": resolution})
        for pen in (True, False):
            cfg = base.replace(problem={"non_penetration": pen})
            prob = build_problem(cfg, dtype=dtype)
            x0 = jnp.asarray(initial_guesses(prob, cfg, batch, 0)[0], dtype)
            fn = jax.jit(jax.vmap(jax.value_and_grad(lagrangian_like(prob))))
            t = time_jitted(fn, x0, repeats=repeats)
            mode = "non_penetration" if pen else "thesis"
            rows.append({"object": name, "mode": mode, "config": config, "batch": batch,
                         "resolution": cfg.object.resolution if cfg.object.type == "mesh" else None,
                         "compile_s": t["compile_s"], "median_s": t["median_s"],
                         "per_lane_us": 1e6 * t["median_s"] / batch, "samples_s": t["samples_s"]})
            print(f"{name:14s} {mode:16s} B={batch:6d} median {1e3 * t['median_s']:9.3f} ms  "
                  f"{rows[-1]['per_lane_us']:8.2f} µs/lane  compile {t['compile_s']:5.1f} s", flush=True)
    return rows


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, default=256)
    ap.add_argument("--float32", action="store_true", help="float32 instead of float64")
    ap.add_argument("--repeats", type=int, default=9)
    ap.add_argument("--resolution", type=int, default=None, help="SDF grid nodes per axis (default: the configs')")
    ap.add_argument("--out", default=None, help="folder for the JSON (default benchmarks/results)")
    args = ap.parse_args(argv)
    if args.batch < 1:
        ap.error("--batch must be >= 1")
    if not args.float32:
        jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp

    dtype = jnp.float32 if args.float32 else jnp.float64
    payload = {"machine": machine_info(), "device": device_info(), "dtype": str(jnp.dtype(dtype))}
    rows = _rows(args.batch, dtype, args.repeats, args.resolution)
    by = {(r["object"], r["mode"]): r["median_s"] for r in rows}
    summary = {f"{o}_over_cylinder_{m}": by[(o, m)] / by[("cylinder", m)]
               for o in OBJECTS if o != "cylinder" for m in ("non_penetration", "thesis")}
    for k, v in summary.items():
        print(f"{k}: {v:.2f}x")
    payload.update(rows=rows, summary=summary, goal="cylinder_mesh_over_cylinder_non_penetration <= 2")
    name = f"mesh_tick_{jax.default_backend()}_{jnp.dtype(dtype).name}_{args.batch}"
    print(f"wrote {write_json(name, payload, args.out)}")
    return payload


if __name__ == "__main__":
    main()
