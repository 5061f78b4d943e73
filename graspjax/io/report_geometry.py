"""Geometry the report page draws (:mod:`graspjax.io.report`), as triangle meshes in NumPy: the
objects (one function per type in :data:`OBJECT_MESHES`, so a new object type is one more entry),
capsules (the hand's links, mounts and fingertips, :func:`graspjax.grasp.clearance.hand_capsules`),
boxes (the palm) and friction cones (thesis eq. 2.25). SI units: m.
"""

from __future__ import annotations

import numpy as np

from graspjax.model.meshes import mesh_geometry
from graspjax.model.objects import Box, Cylinder, Ellipsoid, Mesh, Sphere

FRICTION_CONE_HEIGHT = 0.015  # [m] drawn height of a friction cone


def box_mesh(half_extents) -> tuple[np.ndarray, np.ndarray]:
    """(8, 3) corners (bit k of the index = sign of axis k) and 12 outward-wound triangles."""
    a = np.asarray(half_extents, np.float64)
    signs = np.array([[1 if k & 1 else -1, 1 if k & 2 else -1, 1 if k & 4 else -1] for k in range(8)], np.float64)
    faces = [
        (0, 2, 3),
        (0, 3, 1),
        (4, 5, 7),
        (4, 7, 6),
        (0, 1, 5),
        (0, 5, 4),
        (2, 6, 7),
        (2, 7, 3),
        (0, 4, 6),
        (0, 6, 2),
        (1, 3, 7),
        (1, 7, 5),
    ]
    return signs * a, np.asarray(faces, np.int64)


def _grid_faces(rows: int, cols: int, wrap: bool) -> np.ndarray:
    """Two triangles per cell of a rows x cols vertex grid (row-major); wrap joins the last column
    to the first."""
    r, c = np.meshgrid(np.arange(rows - 1), np.arange(cols if wrap else cols - 1), indexing="ij")
    a = r * cols + c
    b = r * cols + (c + 1) % cols
    d, e = a + cols, b + cols
    return np.concatenate([np.stack([a, b, e], -1).reshape(-1, 3), np.stack([a, e, d], -1).reshape(-1, 3)])


def _ellipsoid_mesh(semi_axes, n: int = 32) -> tuple[np.ndarray, np.ndarray]:
    theta = np.linspace(0.0, np.pi, n // 2 + 1)[:, None]
    phi = np.linspace(0.0, 2 * np.pi, n, endpoint=False)[None, :]
    u = np.stack(np.broadcast_arrays(np.sin(theta) * np.cos(phi), np.cos(theta), -np.sin(theta) * np.sin(phi)), -1)
    return (u * np.asarray(semi_axes, np.float64)).reshape(-1, 3), _grid_faces(n // 2 + 1, n, wrap=True)


def _cylinder_object(obj, n: int = 40):
    """The capped cylinder, axis along the object's y (graspjax.model.objects.Cylinder)."""
    r, h = float(obj.radius), float(obj.height)
    phi = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    ring = np.stack([r * np.cos(phi), np.zeros(n), -r * np.sin(phi)], -1)
    side = np.concatenate([ring + [0.0, -h / 2, 0.0], ring + [0.0, h / 2, 0.0]])
    centers = np.array([[0.0, -h / 2, 0.0], [0.0, h / 2, 0.0]])
    k = np.arange(n)
    faces = [
        _grid_faces(2, n, wrap=True),
        np.stack([np.full(n, 2 * n), (k + 1) % n, k], -1),
        np.stack([np.full(n, 2 * n + 1), n + k, n + (k + 1) % n], -1),
    ]
    return np.concatenate([side, centers]), np.concatenate(faces)


def _sphere_object(obj):
    return _ellipsoid_mesh(np.full(3, float(obj.radius)))


def _ellipsoid_object(obj):
    return _ellipsoid_mesh(obj.semi_axes)


def _box_object(obj):
    return box_mesh(obj.half_extents)


def _mesh_object(obj):
    """A triangle-mesh object: its source file's triangles, in {B} (graspjax.model.meshes)."""
    return mesh_geometry(obj.source)


#: one function per object type: obj -> (vertices (V, 3) in the object frame [m], faces (F, 3))
OBJECT_MESHES = {
    Cylinder: _cylinder_object,
    Sphere: _sphere_object,
    Box: _box_object,
    Ellipsoid: _ellipsoid_object,
    Mesh: _mesh_object,
}


def object_mesh(obj) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (V, 3) in the world frame [m], faces (F, 3)) of an object in its pose."""
    draw = OBJECT_MESHES.get(type(obj))
    if draw is None:
        raise TypeError(
            f"object: no drawing for a {type(obj).__name__} (OBJECT_MESHES has "
            f"{', '.join(t.__name__ for t in OBJECT_MESHES)})"
        )
    p_object, faces = draw(obj)
    R_world_object, p_world_object = (np.asarray(obj.rotation, np.float64), np.asarray(obj.position, np.float64))
    return np.asarray(p_object, np.float64) @ R_world_object.T + p_world_object, np.asarray(faces, np.int64)


def capsule_mesh(a, b, radius: float, n_around: int = 12, n_cap: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """A capsule (the points within ``radius`` of segment a-b [m]) as a closed triangle mesh:
    two hemispheres of ``n_cap`` latitude steps joined by the side (a sphere for a = b)."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    axis = b - a
    length = float(np.linalg.norm(axis))
    u = axis / length if length > 1e-12 else np.array([0.0, 0.0, 1.0])
    helper = np.array([1.0, 0.0, 0.0]) if abs(u[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(u, helper)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(u, e1)
    lat = np.concatenate([np.linspace(-np.pi / 2, 0.0, n_cap + 1), np.linspace(0.0, np.pi / 2, n_cap + 1)])
    centers = np.concatenate([np.repeat(a[None], n_cap + 1, 0), np.repeat(b[None], n_cap + 1, 0)])
    phi = np.linspace(0.0, 2 * np.pi, n_around, endpoint=False)
    radial = np.cos(phi)[:, None] * e1 + np.sin(phi)[:, None] * e2  # (n_around, 3)
    pts = centers[:, None] + radius * (np.cos(lat)[:, None, None] * radial[None] + np.sin(lat)[:, None, None] * u)
    return pts.reshape(-1, 3), _grid_faces(len(lat), n_around, wrap=True)


def friction_cone_mesh(
    p_contact, R_contact, mu: float, height: float = FRICTION_CONE_HEIGHT, n_around: int = 16
) -> tuple[np.ndarray, np.ndarray]:
    """The Coulomb cone |f_t| <= μ f_n (thesis eq. 2.25) of one contact, drawn as the arrows are:
    apex at the contact p, the points p + s (n̂ + μ (cos θ t̂ + sin θ ô)), s in [0, height], with
    R_contact = [n̂ t̂ ô] (n̂ the inward normal, the direction of a pushing force). Returns
    (vertices (n_around + 1, 3), faces (n_around, 3)) without the base."""
    p, R = np.asarray(p_contact, np.float64), np.asarray(R_contact, np.float64)
    theta = np.linspace(0.0, 2 * np.pi, n_around, endpoint=False)
    d = R[:, 0][None] + mu * (np.cos(theta)[:, None] * R[:, 1] + np.sin(theta)[:, None] * R[:, 2])
    rim = p + height * d
    k = np.arange(n_around)
    return np.concatenate([p[None], rim]), np.stack([np.zeros(n_around, int), 1 + k, 1 + (k + 1) % n_around], -1)


def merge_meshes(meshes) -> tuple[np.ndarray, np.ndarray]:
    verts, faces, offset = [], [], 0
    for v, f in meshes:
        verts.append(v)
        faces.append(f + offset)
        offset += len(v)
    if not verts:
        return np.zeros((0, 3)), np.zeros((0, 3), np.int64)
    return np.concatenate(verts), np.concatenate(faces)
