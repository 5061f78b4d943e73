"""Triangle meshes (OBJ, STL, PLY) as objects to grasp: loading, validation, and a differentiable
signed distance sampled on a grid (docs/meshes.md).

A :class:`~graspjax.model.objects.Mesh` holds the signed distance of a closed mesh sampled on a
cubic grid and interpolated by a cubic B-spline (C², so the normal -∇sd/|∇sd| is C¹ and the
solver's second-order information is continuous). The grid is built once on the host with exact
queries -- the unsigned distance to the nearest triangle (closest point on a triangle, candidates
from a k-d tree of surface samples) and the sign from the generalized winding number, where a
grid node lies within one spacing of the surface, and per connected component of the other nodes
(one winding number each: nodes farther than one spacing from the surface that are grid neighbours
lie on the same side) -- and cached on disk by the file's SHA-256, the scale and the grid
(atomic writes, :mod:`graspjax.io.files`).

Conventions (docs/model.md §2): the object frame {B} is at the mesh's centre of mass with the
axes of the file; p_world = position + rotation @ p_object. The signed distance is positive
outside; :func:`graspjax.model.surfaces.surface_normal` of a mesh is -∇sd/|∇sd| (|∇sd| = 1 up
to the interpolation error near the surface, smaller near the medial set where the true
distance has a ridge). Outside the grid's interpolated box the distance is that of the
clamped point plus the distance to the box (continuous, finite gradient; the box extends
``margin`` beyond the mesh, so this only concerns points at least ``margin`` away).

The contact frame of a mesh contact is :func:`graspjax.grasp.contacts.contact_frames` of its
normal: t̂ the normalized projection of world y onto the tangent plane (Gram-Schmidt), with a
second fixed axis where the normal is parallel to y.

The grid's construction and cache are in :mod:`graspjax.model.mesh_grid`.
"""

from __future__ import annotations

import functools
import hashlib
import os

import jax
import jax.numpy as jnp
import numpy as np

from graspjax.model.mesh_grid import DEFAULT_MARGIN, DEFAULT_RESOLUTION, cache_dir, cached_coefficients, sdf_grid
from graspjax.model.objects import (
    COLLISION_MODELS,
    Mesh,
    MeshSource,
    _object_field,
    _object_rotation,
    _resolve_dtype,
)

__all__ = [
    "DEFAULT_MARGIN",
    "DEFAULT_RESOLUTION",
    "MAX_EXTENT",
    "MIN_EXTENT",
    "cache_dir",
    "load_mesh",
    "mesh",
    "mesh_geometry",
    "contact_distances",
    "sdf_grid",
]

MAX_EXTENT = 1.0  # [m] a larger mesh is out of the hand's reach (or in millimetres: scale = 0.001)
MIN_EXTENT = 1e-3  # [m] a smaller one cannot be grasped by 10 mm fingertips
_SEGMENT_SAMPLES = 8  # samples along a segment before the local search (segments_min_distance)
_SEGMENT_BISECTIONS_F64 = 12
_SEGMENT_BISECTIONS_F32 = 10


# --- loading and validation (host) ----------------------------------------------------------


def _import_trimesh():
    try:
        import trimesh
    except ImportError as exc:  # pragma: no cover - a declared dependency
        raise ValueError("object.file: loading meshes needs trimesh (pip install trimesh)") from exc
    return trimesh


def file_sha256(path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


@functools.lru_cache(maxsize=32)
def _load_cached(path: str, sha256: str, scale: float):
    trimesh = _import_trimesh()
    try:
        tm = trimesh.load(path, force="mesh", process=True)
    except Exception as exc:  # noqa: BLE001 - any parser failure is bad input
        raise ValueError(f"{path}: not a readable mesh ({type(exc).__name__}: {exc})") from None
    if not isinstance(tm, trimesh.Trimesh) or len(tm.faces) == 0 or len(tm.vertices) == 0:
        raise ValueError(f"{path}: empty mesh (no triangles)")
    tm.apply_scale(scale)
    # safe repairs only: merged duplicate vertices (process=True, as STL files need) and removed
    # degenerate and duplicate faces, which do not change the surface
    tm.update_faces(tm.nondegenerate_faces())
    tm.update_faces(tm.unique_faces())
    tm.remove_unreferenced_vertices()
    if len(tm.faces) == 0:
        raise ValueError(f"{path}: empty mesh (every triangle is degenerate)")
    if not tm.is_watertight:
        open_edges = int(len(tm.edges) - 2 * len(tm.edges_unique)) if len(tm.edges) else 0
        raise ValueError(
            f"{path}: mesh is not watertight (open or non-manifold edges, {abs(open_edges)} unmatched); "
            "close it first (e.g. trimesh.repair.fill_holes for small holes), a solid needs a closed surface"
        )
    if not tm.is_winding_consistent:
        raise ValueError(f"{path}: mesh triangles are not consistently oriented; fix with trimesh.repair.fix_winding")
    if not np.isfinite(tm.vertices).all():
        raise ValueError(f"{path}: mesh has NaN or inf vertex coordinates")
    volume = float(tm.volume)
    if volume < 0:
        raise ValueError(
            f"{path}: mesh has inverted normals (volume {volume:.3g} m³ < 0); "
            "fix with trimesh.repair.fix_inversion or flip the faces"
        )
    extent = float(np.max(tm.extents))
    if extent > MAX_EXTENT:
        raise ValueError(
            f"{path}: mesh is {extent:.3g} m across (scale {scale:g}), far outside the hand's reach "
            f"(at most {MAX_EXTENT:g} m; a file in millimetres needs scale = 0.001)"
        )
    if float(np.min(tm.extents)) < MIN_EXTENT or volume <= 0:
        raise ValueError(
            f"{path}: mesh is flat or smaller than {MIN_EXTENT * 1e3:g} mm (extents "
            f"{np.round(tm.extents, 6).tolist()} m, scale {scale:g}); a file in metres needs scale = 1"
        )
    tm.vertices.flags.writeable = False
    return tm


def load_mesh(path, scale: float = 1.0):
    """A validated ``trimesh.Trimesh`` of a closed mesh file, scaled, in the file's frame.

    Raises ``ValueError`` naming the file and the problem: missing, unreadable, empty, not
    watertight, inconsistently oriented, inverted (negative volume), larger than
    ``MAX_EXTENT`` or smaller than ``MIN_EXTENT``. Only safe repairs are made (merging duplicate
    vertices, dropping degenerate and duplicate triangles).
    """
    path = str(path)
    if not (isinstance(scale, (int, float)) and np.isfinite(scale) and scale > 0):
        raise ValueError(f"object.scale: must be a finite number > 0, got {scale!r}")
    if not os.path.isfile(path):
        raise ValueError(f"{path}: no such mesh file")
    return _load_cached(os.path.abspath(path), file_sha256(path), float(scale))


def contact_distances(obj, p_world_contact) -> np.ndarray:
    """[m] exact distance of contact points (..., 3) in the world frame to a Mesh object's triangles
    (``trimesh.proximity.closest_point``), (...): the host-side check that every reported contact lies
    on the mesh (graspjax.optimize.sweep), independent of the sampled signed distance."""
    trimesh = _import_trimesh()
    p = np.asarray(p_world_contact, np.float64)
    if p.size == 0:
        return np.zeros(p.shape[:-1])
    v, f = mesh_geometry(obj.source)
    tm = trimesh.Trimesh(v, f, process=False)
    c_object = (p.reshape(-1, 3) - np.asarray(obj.position, np.float64)) @ np.asarray(obj.rotation, np.float64)
    _, dist, _ = trimesh.proximity.closest_point(tm, c_object)
    return np.asarray(dist, np.float64).reshape(p.shape[:-1])


def mesh_geometry(source: MeshSource):
    """(vertices (V, 3) in {B} [m], faces (F, 3)) of a Mesh's source, for the host-side writers."""
    tm = load_mesh(source.path, source.scale)
    return np.asarray(tm.vertices - tm.center_mass, np.float64), np.asarray(tm.faces, np.int64)


def mesh(
    file,
    *,
    scale: float = 1.0,
    position=(0.0, 0.0, 0.0),
    rotation=None,
    orientation=None,
    mass=None,
    density=None,
    resolution: int = DEFAULT_RESOLUTION,
    margin: float = DEFAULT_MARGIN,
    collision: str = "coacd",
    dtype=None,
    log=None,
) -> Mesh:
    """A validated :class:`~graspjax.model.objects.Mesh` from a mesh file (OBJ, STL, PLY, …).

    Args:
      file: path of a closed (watertight), consistently oriented triangle mesh.
      scale: factor on the file's coordinates (0.001 for a file in millimetres).
      position, rotation, orientation: the pose of the centre of mass, as for
        :func:`graspjax.cylinder`.
      mass: [kg], > 0; or ``density`` [kg/m³] (mass = density × volume). Default: 0.2 kg.
      resolution: grid nodes per axis (>= 16); margin: [m] grid beyond the bounding box.
      collision: the MuJoCo/MJX collision model, "coacd" (convex parts,
        :mod:`graspjax.model.decomposition`, decomposed by the first MJCF writer that needs them and
        cached on disk) or "hull".
      dtype: floating dtype of the fields; log: optional callable for a progress line.
    Raises:
      ValueError naming the file or the field (see :func:`load_mesh`).
    """
    dtype = _resolve_dtype(dtype)
    if not (isinstance(resolution, int) and 16 <= resolution <= 512):
        raise ValueError(f"resolution: must be an integer between 16 and 512, got {resolution!r}")
    if not (np.isfinite(margin) and 0 < margin <= 0.5):
        raise ValueError(f"margin: must be > 0 and <= 0.5 m, got {margin!r}")
    if mass is not None and density is not None:
        raise ValueError("mass, density: give at most one of them")
    if collision not in COLLISION_MODELS:
        raise ValueError(f"collision: must be one of {', '.join(COLLISION_MODELS)}, got {collision!r}")
    tm = load_mesh(file, scale)
    sha256 = file_sha256(file)
    volume = float(tm.volume)
    if density is not None:
        if not (np.isfinite(density) and density > 0):
            raise ValueError(f"density: must be > 0 kg/m³, got {density!r}")
        mass = float(density) * volume
    mass = 0.2 if mass is None else mass
    mass_field = _object_field("mass", mass, (), dtype, positive=True)
    com = np.asarray(tm.center_mass, np.float64)
    inertia = np.asarray(tm.moment_inertia, np.float64) * (float(mass_field) / volume)  # trimesh: density 1, at the COM
    coefficients, origin, spacing = cached_coefficients(tm, sha256, float(scale), resolution, float(margin), log)
    vertices = np.asarray(tm.vertices, np.float64) - com
    hull = np.asarray(tm.convex_hull.vertices, np.float64) - com
    source = MeshSource(
        path=os.path.abspath(str(file)),
        sha256=sha256,
        scale=float(scale),
        resolution=resolution,
        margin=float(margin),
        collision=collision,
    )
    return Mesh(
        coefficients=jnp.asarray(coefficients, dtype),
        origin=jnp.asarray(origin - com, dtype),
        spacing=jnp.asarray(spacing, dtype),
        hull_vertices=jnp.asarray(hull, dtype),
        half_extents=jnp.asarray(np.max(np.abs(vertices), axis=0), dtype),
        volume=jnp.asarray(volume, dtype),
        inertia=jnp.asarray(inertia, dtype),
        position=_object_field("position", position, (3,), dtype),
        rotation=_object_rotation(rotation, orientation, dtype),
        mass=mass_field,
        source=source,
    )


# --- the differentiable signed distance (jitted) ----------------------------------------------


def _bspline_weights(t: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Cubic B-spline weights of the 4 nodes i-1 .. i+2 and their derivatives, t (3,) in [0, 1]."""
    t2, t3 = t * t, t * t * t
    s = 1.0 - t
    w = jnp.stack(
        [
            s * s * s / 6.0,
            (3.0 * t3 - 6.0 * t2 + 4.0) / 6.0,
            (-3.0 * t3 + 3.0 * t2 + 3.0 * t + 1.0) / 6.0,
            t3 / 6.0,
        ],
        axis=-1,
    )
    dw = jnp.stack([-0.5 * s * s, 1.5 * t2 - 2.0 * t, -1.5 * t2 + t + 0.5, 0.5 * t2], axis=-1)
    return w, dw


def _norm(v: jax.Array) -> jax.Array:
    sq = jnp.sum(v * v)
    pos = sq > 0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, sq, 1.0)), 0.0)


def mesh_distance_and_gradient(obj: Mesh, p_object: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(sd, ∇sd) of one point (3,) in {B}: the B-spline of the grid, plus the distance to the
    interpolated box for points outside it (then the gradient adds the unit offset)."""
    coefficients = obj.coefficients
    n = jnp.asarray(coefficients.shape, p_object.dtype)
    u = (p_object - obj.origin) / obj.spacing
    u_clamped = jnp.clip(u, 1.0, n - 2.0)
    base = jnp.clip(jnp.floor(jax.lax.stop_gradient(u_clamped)), 1.0, n - 3.0)
    t = u_clamped - base
    start = (base - 1.0).astype(jnp.int32)
    block = jax.lax.dynamic_slice(coefficients, (start[0], start[1], start[2]), (4, 4, 4))
    w, dw = _bspline_weights(t)
    bx = jnp.einsum("ijk,i->jk", block, w[0])
    dbx = jnp.einsum("ijk,i->jk", block, dw[0])
    value = jnp.einsum("jk,j,k->", bx, w[1], w[2])
    grad = (
        jnp.stack(
            [
                jnp.einsum("jk,j,k->", dbx, w[1], w[2]),
                jnp.einsum("jk,j,k->", bx, dw[1], w[2]),
                jnp.einsum("jk,j,k->", bx, w[1], dw[2]),
            ]
        )
        / obj.spacing
    )
    inside_box = (u >= 1.0) & (u <= n - 2.0)
    grad = jnp.where(inside_box, grad, 0.0)
    offset = (u - u_clamped) * obj.spacing
    dist = _norm(offset)
    unit = jnp.where(dist > 0, offset / jnp.where(dist > 0, dist, 1.0), 0.0)
    return value + dist, grad + unit


@jax.custom_jvp
def _mesh_sd(obj: Mesh, p_object: jax.Array) -> jax.Array:
    return mesh_distance_and_gradient(obj, p_object)[0]


@_mesh_sd.defjvp
def _mesh_sd_jvp(primals, tangents):
    # value and gradient share one gather; d sd = ∇sd · dp (the grid itself is data, not
    # differentiated: its tangent is dropped, the pose's enters through p_object)
    obj, p = primals
    _, dp = tangents
    value, grad = mesh_distance_and_gradient(obj, p)
    return value, jnp.dot(grad, dp)


def mesh_local(obj: Mesh, p_object: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(signed distance, outward unit normal ∇sd/|∇sd|) of one point (3,) in {B}, the core that
    graspjax.model.surfaces dispatches to (fallback e_x where ∇sd = 0)."""
    _, grad = mesh_distance_and_gradient(obj, p_object)
    g = _norm(grad)
    e0 = jnp.zeros_like(grad).at[0].set(1.0)
    normal = jnp.where(g > 0, grad / jnp.where(g > 0, g, 1.0), e0)
    return _mesh_sd(obj, p_object), normal


def _rotate_inv(R, v):
    return jnp.sum(R[:, :, None] * v[:, None, :], axis=0)


def segments_min_distance(obj: Mesh, a: jax.Array, b: jax.Array) -> jax.Array:
    """min over each segment a -> b (3, k) (world frame) of the mesh's signed distance, (k,).

    The distance is not convex along a segment (a non-convex mesh): it is sampled at
    ``_SEGMENT_SAMPLES`` evenly spaced points, and the best sample's two neighbouring intervals
    are searched by bisection on the slope ∇sd·(b - a) (a local minimum there). The value is sd
    at the point found, its gradient the envelope theorem's (the parameter held fixed). A local
    minimum narrower than the sample spacing (1/7 of the segment) next to a lower sample can be
    missed; docs/meshes.md.
    """
    sg = jax.lax.stop_gradient
    k = a.shape[1]
    d = b - a
    a_object = _rotate_inv(obj.rotation, a - obj.position[:, None])
    d_object = _rotate_inv(obj.rotation, d)
    obj_c, a_c, d_c = jax.tree_util.tree_map(sg, obj), sg(a_object), sg(d_object)
    grid = jnp.linspace(0.0, 1.0, _SEGMENT_SAMPLES, dtype=a.dtype)

    def sd_and_slope(t):  # t (k,)
        p = a_c + t[None, :] * d_c
        value, grad = jax.vmap(lambda x: mesh_distance_and_gradient(obj_c, x), in_axes=1)(p)
        return value, jnp.sum(grad * d_c.T, axis=1)

    samples = jax.vmap(lambda t: sd_and_slope(jnp.full((k,), t, a.dtype))[0])(grid)  # (S, k)
    j = jnp.argmin(samples, axis=0)
    step = 1.0 / (_SEGMENT_SAMPLES - 1)
    lo = jnp.maximum(j - 1, 0).astype(a.dtype) * step
    hi = jnp.minimum(j + 1, _SEGMENT_SAMPLES - 1).astype(a.dtype) * step
    lo0, hi0 = lo, hi
    n_bisect = _SEGMENT_BISECTIONS_F64 if jnp.finfo(a.dtype).eps < 1e-10 else _SEGMENT_BISECTIONS_F32

    def bisect(_, carry):
        lo, hi = carry
        mid = 0.5 * (lo + hi)
        _, slope = sd_and_slope(mid)
        descending = slope < 0
        return jnp.where(descending, mid, lo), jnp.where(descending, hi, mid)

    lo, hi = jax.lax.fori_loop(0, n_bisect, bisect, (lo, hi))
    t = jnp.where(
        (lo == lo0) & (lo0 == 0),
        0.0,
        jnp.where((hi == hi0) & (hi0 == 1), 1.0, 0.5 * (lo + hi)),
    )
    t = sg(t)
    p_object = a_object + t[None, :] * d_object
    return jax.vmap(lambda x: _mesh_sd(obj, x), in_axes=1)(p_object)


def support_points(obj: Mesh, v_world: jax.Array) -> jax.Array:
    """The mesh's farthest points along directions v (3, k) in the world frame: hull vertices (3, k)."""
    v_object = _rotate_inv(obj.rotation, v_world)
    scores = obj.hull_vertices @ v_object  # (h, k)
    best = obj.hull_vertices[jnp.argmax(jax.lax.stop_gradient(scores), axis=0)]  # (k, 3)
    return obj.position[:, None] + obj.rotation @ best.T
