"""Pictures of the best grasp of each mesh in a ``benchmarks.mesh_objects`` result (issue 37's Show).

    python -m benchmarks.mesh_pictures benchmarks/results/mesh_objects_cpu_32.json [--out docs/images]

For every test mesh (and mesh twin) whose row has a best grasp, draws it with
:func:`graspjax.io.plots.plot_grasp_3d` (the sweep's grasp_3d.png: the mesh's triangles, the hand, the
contacts and the reported forces) as ``<out>/mesh_<name>.png``.
"""

from __future__ import annotations

import argparse
import json
import pathlib

import numpy as np

from benchmarks._common import CONFIGS
from benchmarks.mesh_objects import TEST_MESHES, TWINS, _mesh_config

IMAGES = pathlib.Path(__file__).resolve().parents[1] / "docs" / "images"


def main(argv=None) -> list[pathlib.Path]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("result", help="a mesh_objects_*.json")
    ap.add_argument("--out", default=str(IMAGES))
    args = ap.parse_args(argv)
    from graspjax.io.config import load_config
    from graspjax.io.plots import plot_grasp_3d
    from graspjax.optimize.problem import build_problem

    data = json.loads(pathlib.Path(args.result).read_text())
    resolution = data.get("resolution", 128)
    rows = [(file, data["meshes"][file], load_config(CONFIGS / "mesh_mug.toml"))
            for file in TEST_MESHES if file in data.get("meshes", {})]
    for key, (config, changes, file) in TWINS.items():
        mesh_row = data.get("twins", {}).get(key, {}).get("mesh")
        if mesh_row:
            base = load_config(CONFIGS / config)
            rows.append((file, mesh_row, base.replace(**changes) if changes else base))
    written = []
    for file, row, base in rows:
        best = row.get("best")
        if not best:
            print(f"{file}: no feasible grasp, no picture")
            continue
        cfg = _mesh_config(base, file, resolution)
        prob = build_problem(cfg)
        name = pathlib.Path(file).stem
        path = plot_grasp_3d(pathlib.Path(args.out) / f"mesh_{name}.png", prob.hand, prob.obj, np.asarray(best["q"]),
                             np.asarray(best["wrist"]), contacts=np.asarray(best["p_world_contact"]),
                             forces=np.asarray(best["f_world"]),
                             title=f"{file}: restart {best['restart']}, best F = {row['best_F_N']:.4f} N "
                                   f"({row['restarts']} restarts)")
        print(f"wrote {path}")
        written.append(path)
    return written


if __name__ == "__main__":
    main()
