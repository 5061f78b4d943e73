"""Issue 37: triangle-mesh objects through the whole sweep, against their analytic twins.

    python -m benchmarks.mesh_objects [--restarts 256] [--chunk N] [--best-k 10] [--parts twins,meshes]
                                      [--resolution 128] [--collision coacd] [--out DIR]

``twins``: each analytic primitive and the same shape as a mesh (tests/data/meshes/make_meshes.py),
same seed, restarts and solver settings (4b, collision-free, F alone):

* the ⌀4 cm sphere (``configs/sphere_4cm_push.toml`` with the disturbance term off) against
  ``sphere_4cm.ply`` -- the like-for-like pair: both have only the signed-distance equality;
* the 4 × 6 × 8 cm box (``configs/box_4x6x8cm.toml`` with ``edge_contacts = true``, so that the
  analytic box, like the mesh, has no face rows) against ``box_4x6x8cm.stl``;
* the ⌀4 cm cylinder (``configs/default.toml``) against ``cylinder_4cm.obj`` -- not like for like:
  the analytic cylinder keeps its contacts on the lateral surface (the rim rows), the mesh has none.

``meshes``: the test meshes (mug, bottle, L-block, torus) with the settings of ``configs/mesh_mug.toml``.

``--collision`` (``coacd``, ``hull`` or both, comma-separated): the mesh's MuJoCo/MJX collision model
(``[object] collision``, docs/meshes.md), recorded in every mesh row (``"collision"``). With several,
each mesh is swept once (the solve does not depend on it) and the MJX check, the physics test and the
link distances are run per model: the row is the first model's, ``"by_collision"`` holds every model's.

Per object: restarts, feasible (after the MJX contact check on the mesh's convex collision model),
best and median F, how many resist all six test pushes, and for the best ``--best-k`` as the
product ranks them: the C MuJoCo physics test (six pushes, the configuration's protocol), the
fingertip contacts' distance to the triangles (``trimesh.proximity.closest_point``; contact points
are the fingertip sphere's touch point) and the smallest C MuJoCo distance (``mj_geomDistance``)
between any link, mount or palm geom and the object's collision geom. JSON:
``benchmarks/results/mesh_objects_<backend>_<restarts>.json`` with the machine block, written after
each object.
"""

from __future__ import annotations

import argparse
import pathlib
import time

import numpy as np

from benchmarks._common import (
    CONFIGS,
    best_k_physics,
    checked_sweep,
    device_info,
    log,
    machine_info,
    sweep_row,
    write_json,
)

MESHES = pathlib.Path(__file__).resolve().parents[1] / "tests" / "data" / "meshes"
TWINS = {  # name: (analytic config, its changes, mesh file)
    "sphere_4cm": ("sphere_4cm_push.toml", {"objective": {"disturbance": 0.0}}, "sphere_4cm.ply"),
    "box_4x6x8cm": ("box_4x6x8cm.toml", {"constraints": {"edge_contacts": True}}, "box_4x6x8cm.stl"),
    "cylinder_4cm": ("default.toml", {}, "cylinder_4cm.obj"),
}
TEST_MESHES = ("mug.obj", "bottle.obj", "l_block.stl", "torus.obj")


def _mesh_config(base, file: str, resolution: int, collision: str = "coacd"):
    obj = base.object
    return base.replace(object={"type": "mesh", "file": str(MESHES / file), "mass": obj.mass, "resolution": resolution,
                                "position": obj.position, "orientation": obj.orientation, "collision": collision})


def _link_distances(prob, res, top) -> list[float]:
    """The smallest mj_geomDistance between the object's geom and every hand geom that is not a
    fingertip (links, mounts, palm), per grasp of ``top``, in the grasp's scene (best.xml's)."""
    import mujoco

    from graspjax.verify.mjcf import object_collision_geoms, scene_mjcf

    out = []
    for b in top:
        model = mujoco.MjModel.from_xml_string(scene_mjcf(prob.hand, prob.obj, res.q[b], res.wrist[b]))
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        names = [model.geom(i).name for i in range(model.ngeom)]
        obj = object_collision_geoms(model)  # a decomposed mesh: its convex parts (not the visual mesh)
        hand = [i for i, n in enumerate(names) if n and not n.startswith("object") and not n.endswith("_tip")
                and model.geom_contype[i] | model.geom_conaffinity[i] and model.geom_bodyid[i] != 0]
        d = min(mujoco.mj_geomDistance(model, data, o, h, 0.05, None) for o in obj for h in hand)
        out.append(float(d))
    return out


def _run(cfg, restarts: int, chunk: int | None, best_k: int, mesh: bool, unchecked=None) -> dict:
    """One row; ``unchecked``: (a sweep of ``cfg`` before the MJX check, its wall time) to reuse."""
    from graspjax.model.meshes import contact_distances
    from graspjax.optimize.problem import build_problem
    from graspjax.optimize.sweep import rank_grasps
    from graspjax.verify.contact_check import apply_contact_check

    if unchecked is None:
        res, wall = checked_sweep(cfg, restarts, chunk)
    else:
        t = time.perf_counter()
        res = apply_contact_check(unchecked[0]._replace(config=cfg))
        wall = unchecked[1] + time.perf_counter() - t
    row = sweep_row(res, wall)
    if mesh:
        row["collision"] = cfg.object.collision
    row["resist_all_six_of_feasible"] = int(np.sum(np.asarray(res.feasible, bool) & (np.asarray(res.unresisted) == 0)))
    top = rank_grasps(res.feasible, res.objective, res.unresisted)[:best_k]
    if top.size:  # the best grasp as the product ranks it, for the pictures (benchmarks/mesh_pictures.py)
        b = int(top[0])
        row["best"] = {"restart": b, "q": np.asarray(res.q[b]).tolist(), "wrist": np.asarray(res.wrist[b]).tolist(),
                       "p_world_contact": np.asarray(res.p_world_contact[b]).tolist(),
                       "f_world": np.asarray(res.f_world[b]).tolist()}
        prob = build_problem(cfg)
        row["physics_best_k"] = best_k_physics(cfg, prob, res, top)
        row["best_k_link_object_mujoco_distance_m"] = _link_distances(prob, res, top)
        if mesh:  # the largest distance of each grasp's contacts to the triangles (trimesh)
            row["best_k_contact_to_triangles_m"] = contact_distances(prob.obj, res.p_world_contact[top]).max(axis=1).tolist()
    return row


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--restarts", type=int, default=256)
    ap.add_argument("--chunk", type=int, default=None)
    ap.add_argument("--best-k", type=int, default=10)
    ap.add_argument("--parts", default="twins,meshes")
    ap.add_argument("--objects", default=None, help="only these twins / mesh files (comma-separated names)")
    ap.add_argument("--resolution", type=int, default=128, help="SDF grid nodes per axis (the default 128)")
    ap.add_argument("--collision", default="coacd", help="the meshes' collision model(s): coacd, hull or hull,coacd")
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    import jax

    jax.config.update("jax_enable_x64", True)  # as every benchmark (graspjax.sweep runs in float64 anyway)
    from graspjax.io.config import load_config

    only = set(args.objects.split(",")) if args.objects else None
    payload = {"machine": machine_info(), "device": device_info(), "restarts": args.restarts, "seed": 0,
               "resolution": args.resolution, "collision": args.collision.split(","), "twins": {}, "meshes": {}}
    name = f"mesh_objects_{jax.default_backend()}_{args.restarts}"
    parts = args.parts.split(",")
    if "twins" in parts:
        for key, (config, changes, file) in TWINS.items():
            if only and key not in only:
                continue
            base = load_config(CONFIGS / config).replace(**changes) if changes else load_config(CONFIGS / config)
            pair = {}
            for kind, cfg in (("analytic", base),
                              ("mesh", _mesh_config(base, file, args.resolution, payload["collision"][0]))):
                log(f"{key} {kind}: {args.restarts} restarts")
                pair[kind] = _run(cfg, args.restarts, args.chunk, args.best_k, kind == "mesh")
                payload["twins"][key] = pair
                write_json(name, payload, args.out)
            a, m = pair["analytic"], pair["mesh"]
            if a["best_F_N"] and m["best_F_N"]:
                pair["best_F_relative_difference"] = m["best_F_N"] / a["best_F_N"] - 1.0
            pair["feasible_fraction_difference_points"] = 100.0 * (m["feasible_fraction"] - a["feasible_fraction"])
            write_json(name, payload, args.out)
    if "meshes" in parts:
        base = load_config(CONFIGS / "mesh_mug.toml")
        for file in TEST_MESHES:
            if only and file not in only:
                continue
            log(f"{file}: {args.restarts} restarts")
            models = payload["collision"]
            if len(models) == 1:
                payload["meshes"][file] = _run(_mesh_config(base, file, args.resolution, models[0]), args.restarts,
                                               args.chunk, args.best_k, True)
            else:  # one sweep, the MJX check and physics per collision model
                import graspjax as gj

                t = time.perf_counter()
                cfg0 = _mesh_config(base, file, args.resolution, models[0])
                unchecked = (gj.sweep(cfg0, restarts=args.restarts, seed=0, history=False, chunk=args.chunk),
                             time.perf_counter() - t)
                rows = {m: _run(_mesh_config(base, file, args.resolution, m), args.restarts, args.chunk, args.best_k,
                                True, unchecked) for m in models}
                payload["meshes"][file] = {**rows[models[0]], "by_collision": rows}
            write_json(name, payload, args.out)
    log(f"wrote {write_json(name, payload, args.out)}")
    return payload


if __name__ == "__main__":
    main()
