"""The object's assets and geoms in the MJCF models (scene, physics, MJX check; docs/meshes.md): a
primitive or a mesh collided as its convex hull is one geom ``object``; a mesh with convex parts
(``collision = "coacd"``, :mod:`graspjax.model.decomposition`) one collision geom
``object_part_{k}`` per part and its full triangle mesh as the visual-only geom ``object_visual``.
Every consumer of the compiled models treats a contact with any of :func:`object_collision_geoms`
as one with the object."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np

from graspjax.model.decomposition import source_parts
from graspjax.model.meshes import mesh_geometry
from graspjax.model.objects import Mesh

__all__ = ["OBJECT_MESH_ASSET", "OBJECT_PART", "OBJECT_VISUAL_GEOM", "object_parts", "add_object_assets",
           "add_object_geoms", "is_object_geom", "object_collision_geoms"]


def _fmt(x) -> str:
    return " ".join(repr(float(v)) for v in np.atleast_1d(np.asarray(x, dtype=np.float64)))


OBJECT_MESH_ASSET = "object_mesh"
OBJECT_PART = "object_part_{}"  # asset and geom name of convex part k of a decomposed mesh
OBJECT_VISUAL_GEOM = "object_visual"  # the full triangle mesh of a decomposed mesh, visual only
_PART_GROUP = "3"  # the viewer hides group 3 by default: the parts overlap the visual mesh
_VISUAL_GROUP = "2"


def object_parts(obj):
    """The convex collision parts (:class:`graspjax.model.decomposition.ConvexParts`) of a mesh
    object with ``collision = "coacd"`` that is not convex, else None (one geom: a primitive, or a
    mesh MuJoCo collides as its convex hull)."""
    if not isinstance(obj, Mesh) or obj.source is None or obj.source.collision != "coacd":
        return None
    parts = source_parts(obj.source)
    return None if parts.convex or parts.method != "coacd" else parts


def add_object_assets(root: ET.Element, obj) -> None:
    """Add the ``<mesh>`` assets a :class:`~graspjax.model.objects.Mesh` object's geoms refer to
    (its triangles in the object frame {B}, inline, so the file is self-contained; with convex
    parts, :func:`object_parts`, also one asset ``object_part_{k}`` per part); nothing for the
    primitives. MuJoCo and MJX collide a mesh geom as its convex hull (docs/meshes.md)."""
    if not isinstance(obj, Mesh):
        return
    vertices, faces = mesh_geometry(obj.source)
    asset = root.find("asset")
    if asset is None:
        asset = ET.SubElement(root, "asset")
    ET.SubElement(asset, "mesh", name=OBJECT_MESH_ASSET, vertex=" ".join(f"{v:.9g}" for v in vertices.ravel()),
                  face=" ".join(str(int(f)) for f in faces.ravel()))
    for k, (v, f) in enumerate(object_parts(obj) or ()):
        ET.SubElement(asset, "mesh", name=OBJECT_PART.format(k), vertex=" ".join(f"{x:.9g}" for x in v.ravel()),
                      face=" ".join(str(int(i)) for i in f.ravel()))


def add_object_geoms(body: ET.Element, obj, attrs: dict) -> list[ET.Element]:
    """Add the object's geoms to its ``body``; ``attrs``: the attributes of the single geom
    ``object`` (name, contact bits, margins, rgba, mass, and the shape of
    :func:`object_geom_attributes` without pos/quat). Returns the collision geoms.

    A primitive, or a mesh collided as its hull: that one geom, ``attrs`` as given (a mesh's
    ``mass`` becomes the body's ``<inertial>``: trimesh's mass properties of the true mesh, not
    MuJoCo's of the geom). A mesh with convex parts (:func:`object_parts`): one collision geom
    ``object_part_{k}`` per part with the same bits and margins (viewer group 3), the full triangle
    mesh as the visual-only geom ``object_visual`` (contype = conaffinity = 0, group 2), and the
    body's mass and inertia in ``<inertial>`` (so the overlapping parts do not add up)."""
    attrs = dict(attrs)
    if isinstance(obj, Mesh) and "mass" in attrs:
        mass = float(attrs.pop("mass"))
        inertia = np.asarray(obj.inertia, np.float64) * (mass / float(obj.mass))  # about the COM, in {B}
        ET.SubElement(body, "inertial", pos="0 0 0", mass=repr(mass), fullinertia=_fmt(
            [inertia[0, 0], inertia[1, 1], inertia[2, 2], inertia[0, 1], inertia[0, 2], inertia[1, 2]]))
    parts = object_parts(obj)
    if parts is None:
        return [ET.SubElement(body, "geom", attrs)]
    geoms = []
    for k in range(len(parts)):
        part = {**attrs, "name": OBJECT_PART.format(k), "type": "mesh", "mesh": OBJECT_PART.format(k),
                "group": _PART_GROUP}
        geoms.append(ET.SubElement(body, "geom", part))
    visual = {key: attrs[key] for key in ("class", "rgba") if key in attrs}
    ET.SubElement(body, "geom", {"name": OBJECT_VISUAL_GEOM, **visual, "type": "mesh", "mesh": OBJECT_MESH_ASSET,
                                 "contype": "0", "conaffinity": "0", "group": _VISUAL_GROUP})
    return geoms


def is_object_geom(name: str | None) -> bool:
    """Whether a geom name is one of the object's collision geoms (``object``, ``object_part_{k}``)."""
    return name == "object" or (name or "").startswith("object_part_")


def object_collision_geoms(model) -> tuple[int, ...]:
    """Ids of the object's collision geoms in a compiled model (``object``, or every
    ``object_part_{k}`` of a decomposed mesh); a contact "with the object" is one with any of them."""
    ids = tuple(g for g in range(model.ngeom) if is_object_geom(model.geom(g).name))
    if not ids:
        raise ValueError("model: no object geom ('object' or 'object_part_<k>')")
    return ids
