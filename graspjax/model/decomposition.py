"""Convex decomposition of a mesh object for MuJoCo and MJX collisions (host side, docs/meshes.md).

MuJoCo and MJX collide a mesh geom as its convex hull, so a non-convex object (an L-block's inner
corner, a torus's hole, a mug's handle opening) would be filled in. :func:`convex_parts` splits
the mesh into at most ``MAX_CONVEX_HULLS`` convex parts with CoACD (Wei et al., "Approximate
Convex Decomposition for 3D Meshes with Collision-Aware Concavity and Tree Search", SIGGRAPH 2022;
the decomposition the BODex and DexGraspNet pipelines use), one collision geom per part
(graspjax.verify.mjcf). ``collision = "hull"`` keeps the single hull geom.

The parts are in the object frame {B} of :class:`~graspjax.model.objects.Mesh` (origin at the
centre of mass, the file's axes). A convex mesh (trimesh ``is_convex``) is one part, its hull,
without CoACD. Otherwise CoACD runs once per (file SHA-256, scale, CoACD's parameters and version)
and its parts are cached on disk beside the signed-distance grids
(:func:`graspjax.model.mesh_grid.cache_dir`), written atomically; CoACD is deterministic given its
seed.
"""

from __future__ import annotations

import functools
import hashlib
import json

import numpy as np

from graspjax.model.mesh_grid import cache_dir
from graspjax.model.meshes import file_sha256, load_mesh
from graspjax.model.objects import COLLISION_MODELS

__all__ = [
    "COLLISION_MODELS",
    "COACD_PARAMETERS",
    "MAX_CONVEX_HULLS",
    "ConvexParts",
    "convex_parts",
    "decompose",
    "source_parts",
]

# at most this many parts: each is one geom, and each geom pair one set of MJX contact slots
MAX_CONVEX_HULLS = 16
# CoACD's concavity threshold 0.05 (its default) keeps the L-block's inner corner and the torus's
# hole open with 2 and 11 parts (docs/meshes.md); preprocess "off": load_mesh has already refused
# meshes that are not closed 2-manifolds, and CoACD's remeshing would move the surface
COACD_PARAMETERS = dict(
    threshold=0.05,
    max_convex_hull=MAX_CONVEX_HULLS,
    preprocess_mode="off",
    resolution=2000,
    mcts_nodes=20,
    mcts_iterations=150,
    mcts_max_depth=3,
    merge=True,
    decimate=False,
    max_ch_vertex=256,
    seed=0,
)
_CACHE_VERSION = 2  # bump when the decomposition's output format, frame or post-processing changes
# CoACD's parts are re-hulled after snapping their vertices to a grid of this spacing in {B} (each
# vertex moves at most 0.087 mm): CoACD's cuts leave clusters of nearly coincident vertices whose
# sliver facets mujoco-mjx 3.17 turns into faces with inward normals (its convex conversion, see
# graspjax.verify.mjx_model), so its sphere/capsule-mesh distances were off by centimetres on the
# torus's parts; on the test meshes no such face is left at 0.1 mm (docs/meshes.md)
_SNAP = 1e-4  # [m]


class ConvexParts(tuple):
    """The convex parts of a mesh: a tuple of (vertices (V_k, 3) [m] in {B}, faces (F_k, 3)), with
    ``convex`` (the mesh itself is convex: one part, its hull) and ``method`` ("hull" or "coacd")."""

    convex: bool
    method: str

    def __new__(cls, parts, *, convex: bool, method: str):
        self = super().__new__(cls, parts)
        self.convex, self.method = bool(convex), method
        return self


def _import_coacd():
    try:
        import coacd
    except ImportError as exc:  # pragma: no cover - a declared dependency
        raise ValueError("object.collision: 'coacd' needs the coacd package (pip install coacd), "
                         "or set collision = \"hull\"") from exc
    return coacd


def _coacd_version(coacd) -> str:
    from importlib import metadata

    try:
        return metadata.version("coacd")
    except metadata.PackageNotFoundError:  # pragma: no cover
        return getattr(coacd, "__version__", "unknown")


def _hull_parts(tm) -> ConvexParts:
    """The convex hull of ``tm`` in {B} as one part."""
    hull = tm.convex_hull
    vertices = np.asarray(hull.vertices, np.float64) - np.asarray(tm.center_mass, np.float64)
    return ConvexParts([(vertices, np.asarray(hull.faces, np.int64))], convex=bool(tm.is_convex), method="hull")


def _snapped_hull(vertices: np.ndarray, com: np.ndarray):
    """(vertices, faces) in {B} of the convex hull of ``vertices`` ({B}) snapped to the grid ``_SNAP``
    of the file's frame (so a CAD mesh's vertices on round coordinates stay where they are)."""
    import trimesh

    snapped = np.unique(np.round((vertices + com) / _SNAP) * _SNAP, axis=0) - com
    hull = trimesh.Trimesh(snapped, np.zeros((0, 3), np.int64), process=False).convex_hull
    return np.asarray(hull.vertices, np.float64), np.asarray(hull.faces, np.int64)


def _cache_path(sha256: str, scale: float, params: dict, version: str):
    key = json.dumps({"params": params, "coacd": version, "v": _CACHE_VERSION, "snap": _SNAP}, sort_keys=True)
    digest = hashlib.sha256(key.encode()).hexdigest()[:16]
    return cache_dir() / f"{sha256[:32]}_s{scale:.9g}_coacd_{digest}.npz"


def _pack(parts):
    v = [np.asarray(p[0], np.float64) for p in parts]
    f = [np.asarray(p[1], np.int64) for p in parts]
    return dict(vertices=np.concatenate(v), faces=np.concatenate(f),
                vertex_offsets=np.cumsum([0] + [len(x) for x in v]), face_offsets=np.cumsum([0] + [len(x) for x in f]))


def _unpack(z):
    vo, fo = z["vertex_offsets"], z["face_offsets"]
    return [(z["vertices"][vo[k]:vo[k + 1]], z["faces"][fo[k]:fo[k + 1]]) for k in range(len(vo) - 1)]


def decompose(tm, sha256: str, scale: float, *, log=None, **overrides) -> ConvexParts:
    """The convex parts of a validated mesh ``tm`` (``trimesh.Trimesh`` in the file's frame, scaled:
    :func:`graspjax.model.meshes.load_mesh`), in {B} (vertices minus the centre of mass).

    ``overrides`` replace entries of :data:`COACD_PARAMETERS` (keywords of ``coacd.run_coacd``);
    the cache key holds the file's SHA-256, the scale, every parameter and CoACD's version, so a
    change of any of them runs CoACD again. A convex mesh is its hull (one part, no CoACD).
    """
    if tm.is_convex:
        return _hull_parts(tm)
    unknown = set(overrides) - set(COACD_PARAMETERS)
    if unknown:
        raise ValueError(f"CoACD parameters: unknown {sorted(unknown)} (known: {sorted(COACD_PARAMETERS)})")
    params = {**COACD_PARAMETERS, **overrides}
    if not (isinstance(params["max_convex_hull"], int) and 1 <= params["max_convex_hull"] <= 64):
        raise ValueError(f"max_convex_hull: must be an integer from 1 to 64, got {params['max_convex_hull']!r}")
    coacd = _import_coacd()
    path = _cache_path(sha256, float(scale), params, _coacd_version(coacd))
    if path.is_file():
        try:
            with np.load(path) as z:
                return ConvexParts([(v.copy(), f.copy()) for v, f in _unpack(z)], convex=False, method="coacd")
        except (OSError, KeyError, ValueError):
            pass  # unreadable: decomposed again and rewritten below
    if log is not None:
        log(f"decomposing the mesh into convex parts with CoACD (cached in {path})")
    coacd.set_log_level("error")  # CoACD logs every step to stdout otherwise (the CLI's stdout is its report)
    vertices = np.asarray(tm.vertices, np.float64) - np.asarray(tm.center_mass, np.float64)
    result = coacd.run_coacd(coacd.Mesh(vertices, np.asarray(tm.faces, np.int64)), **params)
    com = np.asarray(tm.center_mass, np.float64)
    parts = [_snapped_hull(np.asarray(v, np.float64), com) for v, _ in result]
    if not parts:  # pragma: no cover - CoACD returns at least the hull
        raise ValueError("CoACD returned no convex part")
    try:
        from graspjax.io.files import savez_atomic

        path.parent.mkdir(parents=True, exist_ok=True)
        savez_atomic(path, **_pack(parts))
    except OSError:
        pass  # a read-only cache only costs the decomposition next time
    return ConvexParts(parts, convex=False, method="coacd")


@functools.lru_cache(maxsize=32)
def _source_parts(path: str, sha256: str, scale: float, collision: str) -> ConvexParts:
    tm = load_mesh(path, scale)
    parts = _hull_parts(tm) if collision == "hull" else decompose(tm, sha256, scale)
    for v, f in parts:  # shared by every caller of the memo
        v.flags.writeable = f.flags.writeable = False
    return parts


def source_parts(source) -> ConvexParts:
    """:func:`decompose` (``source.collision == "coacd"``) or the hull (``"hull"``, or a convex mesh)
    of a :class:`~graspjax.model.objects.MeshSource`, with the default parameters; memoized."""
    collision = getattr(source, "collision", "coacd")
    if collision not in COLLISION_MODELS:
        raise ValueError(f"object.collision: must be one of {', '.join(COLLISION_MODELS)}, got {collision!r}")
    return _source_parts(source.path, source.sha256, float(source.scale), collision)


def convex_parts(file, *, scale: float = 1.0, collision: str = "coacd", log=None, **overrides) -> ConvexParts:
    """The convex collision parts of a mesh file in {B} (see the module docstring): CoACD's parts
    (cached on disk) for ``collision="coacd"``, the convex hull for ``"hull"`` or a convex mesh.
    ``overrides``: CoACD parameters (:data:`COACD_PARAMETERS`)."""
    if collision not in COLLISION_MODELS:
        raise ValueError(f"object.collision: must be one of {', '.join(COLLISION_MODELS)}, got {collision!r}")
    tm = load_mesh(file, scale)
    if collision == "hull":
        return _hull_parts(tm)
    return decompose(tm, file_sha256(file), float(scale), log=log, **overrides)
