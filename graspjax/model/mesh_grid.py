"""The signed-distance grid of a triangle mesh (host side, :func:`graspjax.model.meshes.mesh`): exact
unsigned distances to the nearest triangle at the grid nodes (candidates from a k-d tree of surface
samples), the sign from the generalized winding number, the cubic B-spline coefficients, and their
cache on disk by the file's SHA-256, the scale and the grid (atomic writes, :mod:`graspjax.io.files`).
Accuracy and memory: docs/meshes.md.
"""

from __future__ import annotations

import os
import pathlib

import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["DEFAULT_MARGIN", "DEFAULT_RESOLUTION", "cache_dir", "cached_coefficients", "sdf_grid"]

DEFAULT_RESOLUTION = 128  # grid nodes per axis (docs/meshes.md: accuracy and memory)
DEFAULT_MARGIN = 0.02  # [m] the grid extends this far beyond the mesh's bounding box
_CACHE_VERSION = 2  # bump when the grid construction changes: old cache files are then ignored
# (2: far nodes from the dense samples too, 2026-12-25)
_SAMPLES_PER_CELL_AREA = 8.0  # surface samples per h² of area for the candidate search
_CANDIDATES = 8  # nearest surface samples whose triangles are tested exactly per grid node


def cache_dir() -> pathlib.Path:
    """Where grids are cached: $GRASPJAX_CACHE/meshes, else $XDG_CACHE_HOME/graspjax/meshes
    (~/.cache/graspjax/meshes), beside the command line's compile cache."""
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    root = os.environ.get("GRASPJAX_CACHE") or os.path.join(base, "graspjax")
    return pathlib.Path(root) / "meshes"


def _grid_frame(vertices: np.ndarray, resolution: int, margin: float):
    lo, hi = vertices.min(axis=0) - margin, vertices.max(axis=0) + margin
    spacing = float(np.max(hi - lo)) / (resolution - 3)  # interpolated nodes 1 .. n-2
    origin = 0.5 * (lo + hi) - 0.5 * (resolution - 1) * spacing
    return origin, spacing


def _triangle_distance_sq(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Squared distance of points p (N, 3) to triangles (a, b, c) (N, 3 each), float64: the plane
    distance where p projects inside the triangle, else the least distance to its three edges
    (branch-free form of Ericson, *Real-Time Collision Detection* §5.1.5)."""

    def edge(u, v):
        e = v - u
        t = np.clip(
            np.einsum("ij,ij->i", p - u, e) / np.maximum(np.einsum("ij,ij->i", e, e), 1e-300),
            0.0,
            1.0,
        )
        r = p - u - t[:, None] * e
        return np.einsum("ij,ij->i", r, r)

    n = np.cross(b - a, c - a)
    nn = np.maximum(np.einsum("ij,ij->i", n, n), 1e-300)
    inside = (
        (np.einsum("ij,ij->i", np.cross(b - a, p - a), n) >= 0)
        & (np.einsum("ij,ij->i", np.cross(c - b, p - b), n) >= 0)
        & (np.einsum("ij,ij->i", np.cross(a - c, p - c), n) >= 0)
    )
    plane = np.einsum("ij,ij->i", p - a, n) ** 2 / nn
    return np.where(inside, plane, np.minimum(np.minimum(edge(a, b), edge(b, c)), edge(c, a)))


def _candidate_distance(tree, face_of_sample, triangles, points, k):
    """Least exact distance from points to the triangles of their k nearest samples."""
    out = np.empty(len(points))
    chunk = 1 << 15
    for start in range(0, len(points), chunk):
        p = points[start : start + chunk]
        idx = tree.query(p, k=k)[1]
        tri = triangles[face_of_sample[idx].ravel()]
        d2 = _triangle_distance_sq(np.repeat(p, k, axis=0), tri[:, 0], tri[:, 1], tri[:, 2]).reshape(len(p), k)
        out[start : start + len(p)] = np.sqrt(d2.min(axis=1))
    return out


def _unsigned_distance(tm, points: np.ndarray, spacing: float) -> np.ndarray:
    """Distance from points (N, 3) to the mesh: the least exact distance to the triangles of the
    ``_CANDIDATES`` nearest dense surface samples (about ``_SAMPLES_PER_CELL_AREA`` per h² of area,
    vertices and triangle centres included), near the surface and far from it. Checked against
    trimesh's exact query in tests/test_meshes.py, 0.5-20 mm from the surface.

    Until 2026-12-25 nodes farther than 6 h from the surface used the vertices and triangle centres
    alone: on meshes with long triangles (the 256-sided cylinder, the mug) that was up to 16 mm
    too large at 8-20 mm from the surface, where the centres of 10 mm fingertip spheres lie.
    """
    import trimesh
    from scipy.spatial import cKDTree

    n_samples = int(min(4e6, max(2e4, _SAMPLES_PER_CELL_AREA * tm.area / spacing**2)))
    samples, face_of_sample = trimesh.sample.sample_surface(tm, n_samples, seed=0)
    sparse = np.concatenate([tm.vertices, tm.triangles_center])
    sparse_face = np.concatenate([tm.vertex_faces[:, 0], np.arange(len(tm.faces))])
    triangles = np.asarray(tm.triangles, np.float64)
    dense_tree = cKDTree(np.concatenate([samples, sparse]))
    dense_face = np.concatenate([face_of_sample, sparse_face])
    return _candidate_distance(dense_tree, dense_face, triangles, points, _CANDIDATES)


@jax.jit
def _winding_block(points: jax.Array, triangles: jax.Array) -> jax.Array:
    """Generalized winding numbers (Jacobson et al. 2013) of points (m, 3) for triangles (F, 3, 3):
    Σ solid angles / 4π by Van Oosterom and Strackee's formula; ±1 inside/outside a closed mesh."""
    A = triangles[None, :, 0, :] - points[:, None, :]
    B = triangles[None, :, 1, :] - points[:, None, :]
    C = triangles[None, :, 2, :] - points[:, None, :]
    la, lb, lc = (jnp.linalg.norm(X, axis=-1) for X in (A, B, C))
    det = jnp.sum(A * jnp.cross(B, C), axis=-1)
    den = la * lb * lc + jnp.sum(A * B, -1) * lc + jnp.sum(A * C, -1) * lb + jnp.sum(B * C, -1) * la
    return jnp.sum(2.0 * jnp.arctan2(det, den), axis=1) / (4.0 * jnp.pi)


def _inside(tm, points: np.ndarray) -> np.ndarray:
    """Whether points (N, 3) lie inside the closed mesh: winding number > 1/2 (blocks of 1024)."""
    triangles = jnp.asarray(tm.triangles)
    block = 1024
    out = np.empty(len(points), bool)
    for start in range(0, len(points), block):
        p = points[start : start + block]
        padded = np.concatenate([p, np.repeat(p[:1], block - len(p), axis=0)]) if len(p) < block else p
        out[start : start + len(p)] = np.asarray(_winding_block(jnp.asarray(padded), triangles))[: len(p)] > 0.5
    return out


def _signs(tm, points: np.ndarray, distance: np.ndarray, spacing: float, shape) -> np.ndarray:
    """-1 inside, +1 outside: the winding number for nodes within one spacing of the surface
    and for one node per connected component (6-neighbourhood) of the others (no such pair of
    neighbours can lie on two sides: a crossing puts both within one spacing of the surface)."""
    from scipy import ndimage

    sign = np.ones(len(points))
    near = distance <= spacing * (1.0 + 1e-9)
    if near.any():
        sign[near] = np.where(_inside(tm, points[near]), -1.0, 1.0)
    far = (~near).reshape(shape)
    labels, count = ndimage.label(far)
    if count:
        flat = labels.ravel()
        first = ndimage.minimum_position(np.arange(flat.size).reshape(shape), labels, range(1, count + 1))
        reps = np.array([np.ravel_multi_index(ix, shape) for ix in first])
        component_sign = np.concatenate([[1.0], np.where(_inside(tm, points[reps]), -1.0, 1.0)])
        sign = np.where(near, sign, component_sign[flat])
    return sign


def sdf_grid(tm, resolution: int = DEFAULT_RESOLUTION, margin: float = DEFAULT_MARGIN):
    """(signed distances (n, n, n), origin (3,), spacing) of a mesh's grid in the mesh's own frame
    (no caching; :func:`mesh` caches). Exact at the nodes (see the module docstring)."""
    vertices = np.asarray(tm.vertices, np.float64)
    origin, spacing = _grid_frame(vertices, resolution, margin)
    axis = np.arange(resolution) * spacing
    grid = np.stack(
        np.meshgrid(origin[0] + axis, origin[1] + axis, origin[2] + axis, indexing="ij"),
        axis=-1,
    )
    points = grid.reshape(-1, 3)
    distance = _unsigned_distance(tm, points, spacing)
    sign = _signs(tm, points, distance, spacing, (resolution,) * 3)
    return (sign * distance).reshape((resolution,) * 3), origin, spacing


def cached_coefficients(tm, sha256: str, scale: float, resolution: int, margin: float, log=None):
    """B-spline coefficients of the grid (cached on disk), origin and spacing in the mesh frame."""
    from scipy import ndimage

    from graspjax.io.files import savez_atomic

    key = f"{sha256[:32]}_s{scale:.9g}_n{resolution}_m{margin:.6g}_v{_CACHE_VERSION}.npz"
    path = cache_dir() / key
    if path.is_file():
        try:
            with np.load(path) as z:
                return z["coefficients"], z["origin"], float(z["spacing"])
        except (OSError, KeyError, ValueError):
            pass  # unreadable: rebuilt and rewritten below
    if log is not None:
        log(f"building the signed-distance grid of {resolution}³ nodes (cached in {path})")
    values, origin, spacing = sdf_grid(tm, resolution, margin)
    coefficients = ndimage.spline_filter(values, order=3, mode="mirror", output=np.float64)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        savez_atomic(path, coefficients=coefficients, origin=origin, spacing=np.asarray(spacing))
    except OSError:
        pass  # a read-only cache only costs the rebuild next time
    return coefficients, origin, spacing
