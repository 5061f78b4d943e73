"""Generate the test meshes of tests/test_meshes.py and configs/mesh_*.toml (run by hand; the
outputs are committed, each <= 200 KB).

    python tests/data/meshes/make_meshes.py

Needs trimesh and, for the booleans of the mug and the L-block, manifold3d (pip install
manifold3d; not a graspjax dependency). All meshes are in metres, closed and outward-oriented;
axes as the analytic objects' (a solid of revolution turns about its local y axis, like the
thesis' cylinder).

  cylinder_4cm.obj   ⌀4 cm x 15 cm cylinder, 256 sides (configs/default.toml)
  sphere_4cm.ply     ⌀4 cm icosphere, 4 subdivisions (configs/sphere_4cm_push.toml)
  box_4x6x8cm.stl    4 x 6 x 8 cm box (configs/box_4x6x8cm.toml)
  mug.obj            ⌀7 cm x 9 cm mug, 4 mm wall, with a handle (revolution + torus, union)
  bottle.obj         ⌀6 cm bottle with shoulder and neck (revolution of a profile)
  l_block.stl        non-convex L-shaped block, 6 x 8 x 4 cm (union of two boxes)
  torus.obj          torus, major radius 3.5 cm, tube radius 1.2 cm
"""

from __future__ import annotations

import pathlib

import numpy as np
import trimesh

HERE = pathlib.Path(__file__).resolve().parent
# the local y axis of graspjax's solids of revolution: trimesh builds them about z
Z_TO_Y = trimesh.transformations.rotation_matrix(-np.pi / 2, [1, 0, 0])


def revolve(profile_rz: np.ndarray, sections: int) -> trimesh.Trimesh:
    """A closed solid of revolution about y from a (radius, height) polyline from axis to axis."""
    m = trimesh.creation.revolve(profile_rz, sections=sections)
    m.apply_transform(Z_TO_Y)
    return m


def cylinder() -> trimesh.Trimesh:
    m = trimesh.creation.cylinder(radius=0.02, height=0.15, sections=256)
    m.apply_transform(Z_TO_Y)
    return m


def mug() -> trimesh.Trimesh:
    r_out, wall, height, bottom = 0.035, 0.004, 0.09, 0.005
    profile = np.array(
        [
            [0.0, 0.0],
            [r_out, 0.0],
            [r_out, height],
            [r_out - wall, height],
            [r_out - wall, bottom],
            [0.0, bottom],
        ]
    )
    body = revolve(profile, 96)
    handle = trimesh.creation.torus(
        major_radius=0.025, minor_radius=0.006, major_sections=48, minor_sections=16
    )
    # torus in the x-y plane of the mug's side: ring axis along z, centre beside the wall
    handle.apply_translation([r_out, 0.5 * height, 0.0])
    union = trimesh.boolean.union([body, handle], engine="manifold")
    # keep the part of the handle outside the wall only (the inner half is inside the wall/cup):
    inner = revolve(
        np.array(
            [
                [0.0, bottom],
                [r_out - wall, bottom],
                [r_out - wall, height + 0.01],
                [0.0, height + 0.01],
            ]
        ),
        96,
    )
    return trimesh.boolean.difference([union, inner], engine="manifold")


def bottle() -> trimesh.Trimesh:
    profile = np.array(
        [
            [0.0, 0.0],
            [0.028, 0.0],
            [0.03, 0.004],
            [0.03, 0.12],
            [0.026, 0.14],
            [0.014, 0.16],
            [0.013, 0.19],
            [0.0, 0.19],
        ]
    )
    return revolve(profile, 96)


def l_block() -> trimesh.Trimesh:
    a = trimesh.creation.box(extents=[0.06, 0.03, 0.04])
    a.apply_translation([0.0, -0.025, 0.0])
    b = trimesh.creation.box(extents=[0.025, 0.08, 0.04])
    b.apply_translation([-0.0175, 0.0, 0.0])
    return trimesh.boolean.union([a, b], engine="manifold")


def main() -> None:
    meshes = {
        "cylinder_4cm.obj": cylinder(),
        "sphere_4cm.ply": trimesh.creation.icosphere(subdivisions=4, radius=0.02),
        "box_4x6x8cm.stl": trimesh.creation.box(extents=[0.04, 0.06, 0.08]),
        "mug.obj": mug(),
        "bottle.obj": bottle(),
        "l_block.stl": l_block(),
        "torus.obj": trimesh.creation.torus(
            major_radius=0.035, minor_radius=0.012, major_sections=64, minor_sections=24
        ),
    }
    for name, m in meshes.items():
        m.merge_vertices()
        assert m.is_watertight and m.is_winding_consistent and m.volume > 0, name
        path = HERE / name
        m.export(path)
        size = path.stat().st_size
        assert size <= 200_000, (name, size)
        print(
            f"{name:18s} {len(m.faces):6d} faces  {size / 1e3:6.1f} KB  volume {m.volume * 1e6:8.2f} cm³  "
            f"extents {np.round(m.extents * 100, 2).tolist()} cm"
        )


if __name__ == "__main__":
    main()
