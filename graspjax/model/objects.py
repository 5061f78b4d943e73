"""Analytic objects to grasp: cylinder, sphere, box and ellipsoid (thesis §4.2.1, eq. 4.13).

Every object is an immutable pytree (a frozen dataclass registered with JAX) whose numeric
fields are all array leaves, so objects can be traced, vmapped and differentiated (with respect
to their sizes, pose and mass as well as the query points). Build them with the host-side
constructors :func:`cylinder`, :func:`sphere`, :func:`box` and :func:`ellipsoid`, which
validate every field with NumPy and raise ``ValueError`` naming the field.

Conventions (docs/model.md §2, SI units):
  * The object frame {B} sits at the centre of mass. ``position`` = p_world_object and
    ``rotation`` = R_world_object place it in the world frame {N}; a point is
    p_world = position + rotation @ p_object.
  * The cylinder axis is the object's local **y** axis, as in the thesis (where gravity is
    along -y too). The sphere/ellipsoid polar angle θ is measured from local +y.
  * Contact frames are R_world_contact = [n̂ t̂ ô] (columns) with n̂ the unit surface normal
    pointing INTO the object, t̂ a unit tangent and ô = n̂ × t̂ (right-handed, det +1).

Surface coordinates s = (s0, s1) parametrize the smooth part of the surface (§4.2.1, the
decision variables h, φ of eq. 4.2):

  ========= ======== ================================================================
  object    s        p_object
  ========= ======== ================================================================
  Cylinder  (h, φ)   Ry(φ)·(r, h, 0) = (r cos φ, h, -r sin φ);  h ∈ [-height/2, height/2]
  Sphere    (θ, φ)   r·u,  u = (sin θ cos φ, cos θ, -sin θ sin φ)
  Ellipsoid (θ, φ)   semi_axes * u (elementwise)
  ========= ======== ================================================================

The tangent t̂ is chosen smoothly from the parametrization: the axis direction R·e_y on the
cylinder, the normalized ∂p/∂θ on the sphere and the ellipsoid (smooth everywhere, the poles
θ = 0, π included). A box has no such parametrization (its faces meet at edges); it supports
the distance queries only.

Distance queries (:func:`signed_distance`, :func:`surface_normal`,
:func:`closest_surface_point`) are exact Euclidean distances for all four shapes (the
ellipsoid by a fixed-count, branch-free safeguarded Newton solve of the Lagrange-multiplier
equation, to rounding level in float64) and give the constraint s(q) ∈ ∂O of eq. 4.13 as
``signed_distance(obj, s(q)) = 0``. At points with several closest surface points (the medial
set: the centre of a sphere, the axis of a cylinder, the planes where two faces of a box are
equally near, the part of an ellipsoid's smallest-axis plane inside its focal ellipse) one of
them is chosen deterministically -- the + side of a symmetry plane, the first (x before y
before z) of equally near faces or tied axes, local +x as the radial direction on a sphere's
centre or a cylinder's axis -- so the normal is always a finite unit vector and
``jax.grad(signed_distance)`` equals ``-surface_normal`` everywhere, the medial set and the
edges included. Second derivatives are finite everywhere (and, near the medial set, as large
as the true curvature of the distance field).

All functions are pure and jittable, and are batched over the leading axes of their point or
coordinate argument; the object itself is not batched (vmap over a stacked object for that).

The surface geometry (distance, normal, closest point, frames, coordinates) is in
:mod:`graspjax.model.surfaces`.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from graspjax._pytree import pytree_dataclass
from graspjax._validation import as_array, check_positive, is_concrete
from graspjax.model.kinematics import _rotation_xyz_fixed_host, rotation_xyz_fixed

__all__ = [
    "Cylinder",
    "Sphere",
    "Box",
    "Ellipsoid",
    "Mesh",
    "MeshSource",
    "AnalyticObject",
    "GraspObject",
    "cylinder",
    "sphere",
    "box",
    "ellipsoid",
    "weight_wrench",
    "push_wrenches",
    "volume",
]

# Tolerance on max |RᵀR - I| for a user-given rotation; within it the rotation is projected
# onto the nearest rotation (SVD), so rotations computed in float32 are accepted.
_ROTATION_ATOL = 1e-6
# Fixed iteration count of the ellipsoid root solve (safeguarded Newton, see _ellipsoid_root):
# about 3x the worst case seen (~15, over aspect ratios up to 1000, points at the centre, on
# the symmetry planes, on the surface and 1e5 sizes away) and cheap (a few 3-vector
# operations per iteration). Once converged the iterates stay within ~1e-13 (relative) of the
# root, which moves the distance by < 1e-16 of the object's size.
_ELLIPSOID_ITERATIONS = 40


# --- the objects ----------------------------------------------------------------------------


@pytree_dataclass
@dataclasses.dataclass(frozen=True)
class Cylinder:
    """Solid capped circular cylinder, axis along the local y axis, centred at its centre of mass.

    ========== ======== ==================================================
    field      shape    meaning
    ========== ======== ==================================================
    radius     ()       radius r [m]
    height     ()       full length along the axis [m]; caps at y = ±height/2
    position   (3,)     p_world_object, the centre of mass [m]
    rotation   (3, 3)   R_world_object
    mass       ()       [kg]
    ========== ======== ==================================================

    Surface coordinates (h, φ) of the lateral surface: see the module docstring.
    """

    radius: jax.Array
    height: jax.Array
    position: jax.Array
    rotation: jax.Array
    mass: jax.Array


@pytree_dataclass
@dataclasses.dataclass(frozen=True)
class Sphere:
    """Solid sphere centred at its centre of mass.

    Fields: ``radius`` () [m], ``position`` (3,), ``rotation`` (3, 3) (orients the (θ, φ)
    coordinates), ``mass`` () [kg]. Surface coordinates (θ, φ): see the module docstring.
    """

    radius: jax.Array
    position: jax.Array
    rotation: jax.Array
    mass: jax.Array


@pytree_dataclass
@dataclasses.dataclass(frozen=True)
class Box:
    """Solid rectangular box centred at its centre of mass, edges along the local axes.

    Fields: ``half_extents`` (3,) half side lengths along local x, y, z [m], ``position``
    (3,), ``rotation`` (3, 3), ``mass`` () [kg]. No surface coordinates (distance queries only).
    """

    half_extents: jax.Array
    position: jax.Array
    rotation: jax.Array
    mass: jax.Array


@pytree_dataclass
@dataclasses.dataclass(frozen=True)
class Ellipsoid:
    """Solid ellipsoid (x/a)² + (y/b)² + (z/c)² <= 1 in its frame, centred at its centre of mass.

    Fields: ``semi_axes`` (3,) = (a, b, c) along local x, y, z [m], ``position`` (3,),
    ``rotation`` (3, 3), ``mass`` () [kg]. Surface coordinates (θ, φ): see the module docstring.
    """

    semi_axes: jax.Array
    position: jax.Array
    rotation: jax.Array
    mass: jax.Array


# a mesh's MuJoCo/MJX collision model: convex parts (graspjax.model.decomposition) or its convex hull
COLLISION_MODELS = ("coacd", "hull")


@dataclasses.dataclass(frozen=True)
class MeshSource:
    """Where a :class:`Mesh` came from (static metadata, hashable): the file, its SHA-256, the
    scale applied to its coordinates, the grid it was sampled on and the collision model of the
    MuJoCo/MJX models ("coacd": convex parts, graspjax.model.decomposition; "hull": the convex hull).
    Host-side writers (MJCF, plots, the collision model) reload the triangles from it
    (graspjax.model.meshes)."""

    path: str
    sha256: str
    scale: float
    resolution: int
    margin: float
    collision: str = "coacd"


@pytree_dataclass
@dataclasses.dataclass(frozen=True)
class Mesh:
    """A closed triangle mesh as a sampled signed distance (graspjax.model.meshes, docs/meshes.md).

    Build it with :func:`graspjax.model.meshes.mesh`. Distance queries only, like a :class:`Box`
    (no surface coordinates). The object frame {B} sits at the mesh's centre of mass, its axes
    those of the mesh file.

    ============== ============ ==========================================================
    field          shape        meaning
    ============== ============ ==========================================================
    coefficients   (n, n, n)    cubic B-spline coefficients of the signed distance on the grid [m]
    origin         (3,)         p_object of grid node (0, 0, 0) [m]
    spacing        ()           grid spacing h [m] (cubic cells)
    hull_vertices  (k, 3)       vertices of the convex hull in {B} [m] (support points)
    half_extents   (3,)         max |p_object| of the vertices per axis [m] (a COM-centred bound)
    volume         ()           [m³]
    inertia        (3, 3)       inertia tensor about the centre of mass in {B} [kg m²]
    position       (3,)         p_world_object [m]
    rotation       (3, 3)       R_world_object
    mass           ()           [kg]
    source         static       :class:`MeshSource`
    ============== ============ ==========================================================
    """

    coefficients: jax.Array
    origin: jax.Array
    spacing: jax.Array
    hull_vertices: jax.Array
    half_extents: jax.Array
    volume: jax.Array
    inertia: jax.Array
    position: jax.Array
    rotation: jax.Array
    mass: jax.Array
    source: MeshSource = dataclasses.field(metadata=dict(static=True), default=None)


AnalyticObject = Cylinder | Sphere | Box | Ellipsoid
GraspObject = Cylinder | Sphere | Box | Ellipsoid | Mesh
_PARAMETRIZED = (Cylinder, Sphere, Ellipsoid)


# --- host-side constructors -----------------------------------------------------------------


def _resolve_dtype(dtype):
    dtype = jnp.zeros(()).dtype if dtype is None else jnp.dtype(dtype)
    if not jnp.issubdtype(dtype, jnp.floating):
        raise ValueError(f"dtype: must be a floating dtype, got {dtype}")
    return dtype


def _object_field(name: str, value, shape: tuple[int, ...], dtype, *, positive: bool = False) -> jax.Array:
    """Convert one constructor argument and check its exact shape, finiteness and sign."""
    x = as_array(name, value, (), dtype=dtype)  # numeric, floating; NaN/inf if concrete
    if x.shape != shape:
        raise ValueError(f"{name}: expected shape {shape}, got {tuple(x.shape)}")
    if positive:
        check_positive(name, x)
    return x


def _object_rotation(rotation, orientation, dtype) -> jax.Array:
    """R_world_object from either a rotation matrix or X-Y-Z fixed angles (or the identity)."""
    if rotation is not None and orientation is not None:
        raise ValueError("rotation, orientation: give at most one of them")
    if orientation is not None:
        angles = _object_field("orientation", orientation, (3,), dtype)
        if is_concrete(angles):  # host-side, no op-by-op dispatch
            return jnp.asarray(_rotation_xyz_fixed_host(np.asarray(angles)), dtype=angles.dtype)
        return rotation_xyz_fixed(angles)
    if rotation is None:
        return jnp.eye(3, dtype=dtype)
    R = _object_field("rotation", rotation, (3, 3), dtype)
    if not is_concrete(R):
        return R
    R64 = np.asarray(R, dtype=np.float64)
    err = np.abs(R64.T @ R64 - np.eye(3)).max()
    if err > _ROTATION_ATOL:
        raise ValueError(f"rotation: not orthonormal (max |RᵀR - I| = {err:.3g} > {_ROTATION_ATOL:g})")
    det = np.linalg.det(R64)
    if det <= 0:
        raise ValueError(f"rotation: determinant {det:.6f}, not +1 (improper: a reflection)")
    U, _, Vt = np.linalg.svd(R64)  # nearest rotation (polar decomposition)
    return jnp.asarray(U @ Vt, dtype=dtype)


def _pose_and_mass(position, rotation, orientation, mass, dtype):
    return dict(
        position=_object_field("position", position, (3,), dtype),
        rotation=_object_rotation(rotation, orientation, dtype),
        mass=_object_field("mass", mass, (), dtype, positive=True),
    )


def cylinder(radius, height, *, position=(0.0, 0.0, 0.0), rotation=None, orientation=None, mass=0.2, dtype=None) -> Cylinder:
    """A validated :class:`Cylinder` (axis along local y).

    The pose is given either as a rotation matrix or as X-Y-Z fixed angles, never both; the
    same pose, mass and dtype arguments (and errors) apply to :func:`sphere`, :func:`box` and
    :func:`ellipsoid`.

    Args:
      radius: () [m], > 0.
      height: () full length along the axis [m], > 0.
      position: (3,) p_world_object, the centre of mass [m].
      rotation: (3, 3) R_world_object; orthonormal to 1e-6 (it is then projected onto the
        nearest rotation) with determinant +1. Default: the identity.
      orientation: (3,) alternative to ``rotation``: X-Y-Z fixed angles (α, β, γ) [rad],
        R = Rz(γ) Ry(β) Rx(α) as for the wrist (docs/model.md §2).
      mass: () [kg], > 0. Default 0.2 kg, the thesis' 200 g object (weight ~2 N).
      dtype: floating dtype of every field; default JAX's default float (float64 with x64).
    Returns:
      The object, every field a JAX array of ``dtype``.
    Raises:
      ValueError naming the field: wrong shape, non-numeric, NaN/inf, a size or the mass
      <= 0, a rotation that is not orthonormal or is improper (det -1), both ``rotation`` and
      ``orientation`` given, a non-floating dtype. Traced arguments (inside jit/vmap/grad)
      get the shape checks only.
    """
    dtype = _resolve_dtype(dtype)
    return Cylinder(
        radius=_object_field("radius", radius, (), dtype, positive=True),
        height=_object_field("height", height, (), dtype, positive=True),
        **_pose_and_mass(position, rotation, orientation, mass, dtype),
    )


def sphere(radius, *, position=(0.0, 0.0, 0.0), rotation=None, orientation=None, mass=0.2, dtype=None) -> Sphere:
    """A validated :class:`Sphere`; pose, mass, dtype and errors as for :func:`cylinder`.

    Args:
      radius: () [m], > 0.
    """
    dtype = _resolve_dtype(dtype)
    return Sphere(
        radius=_object_field("radius", radius, (), dtype, positive=True),
        **_pose_and_mass(position, rotation, orientation, mass, dtype),
    )


def box(half_extents, *, position=(0.0, 0.0, 0.0), rotation=None, orientation=None, mass=0.2, dtype=None) -> Box:
    """A validated :class:`Box`; pose, mass, dtype and errors as for :func:`cylinder`.

    Args:
      half_extents: (3,) half side lengths along local x, y, z [m], each > 0.
    """
    dtype = _resolve_dtype(dtype)
    return Box(
        half_extents=_object_field("half_extents", half_extents, (3,), dtype, positive=True),
        **_pose_and_mass(position, rotation, orientation, mass, dtype),
    )


def ellipsoid(semi_axes, *, position=(0.0, 0.0, 0.0), rotation=None, orientation=None, mass=0.2, dtype=None) -> Ellipsoid:
    """A validated :class:`Ellipsoid`; pose, mass, dtype and errors as for :func:`cylinder`.

    Args:
      semi_axes: (3,) semi-axes along local x, y, z [m], each > 0.
    """
    dtype = _resolve_dtype(dtype)
    return Ellipsoid(
        semi_axes=_object_field("semi_axes", semi_axes, (3,), dtype, positive=True),
        **_pose_and_mass(position, rotation, orientation, mass, dtype),
    )


def _check_object(obj, allowed=(Cylinder, Sphere, Box, Ellipsoid, Mesh), what="an object") -> None:
    if not isinstance(obj, allowed):
        names = ", ".join(c.__name__ for c in allowed)
        raise TypeError(f"obj: expected {what} ({names}), got {type(obj).__name__}")


# --- small differentiable helpers -----------------------------------------------------------


# --- local (object-frame) distance cores, one point each: (sd, outward unit normal) ---------


# --- surface coordinates (thesis §4.2.1) ----------------------------------------------------


# --- mass properties ------------------------------------------------------------------------


def weight_wrench(obj: AnalyticObject, gravity=(0.0, -9.81, 0.0)) -> jax.Array:
    """The object's weight as the external wrench w_ext = (m g, 0) at its centre of mass (docs/model.md §2).

    The moment is taken about the centre of mass ``obj.position`` (the reference point c_m of
    the grasp matrix, docs/model.md §4), so it is zero; equilibrium is G f = -w_ext.

    Args:
      obj: an analytic object.
      gravity: (..., 3) gravitational acceleration in the world frame [m/s²]; default
        9.81 m/s² along -y, the thesis' vertical axis.
    Returns:
      w_ext: (..., 6) = (force [N], moment [N m]) in the world frame.
    """
    _check_object(obj)
    g = as_array("gravity", gravity, (3,), dtype=obj.mass.dtype)
    if is_concrete(g) and is_concrete(obj.mass):  # host-side, no op-by-op dispatch
        force = np.asarray(obj.mass, np.float64) * np.asarray(g, np.float64)
        return jnp.asarray(np.concatenate([force, np.zeros_like(force)], axis=-1), dtype=g.dtype)
    force = obj.mass * g
    return jnp.concatenate([force, jnp.zeros_like(force)], axis=-1)


def volume(obj: AnalyticObject) -> jax.Array:
    """Volume of the solid [m³], shape ()."""
    _check_object(obj)
    if isinstance(obj, Cylinder):
        return jnp.pi * obj.radius**2 * obj.height
    if isinstance(obj, Sphere):
        return (4.0 / 3.0) * jnp.pi * obj.radius**3
    if isinstance(obj, Box):
        return 8.0 * jnp.prod(obj.half_extents)
    if isinstance(obj, Mesh):
        return obj.volume
    return (4.0 / 3.0) * jnp.pi * jnp.prod(obj.semi_axes)


# the push test's directions in {N}, in its order +x, -x, +y, -y, +z, -z (graspjax.verify.physics uses them)
PUSH_DIRECTIONS = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], dtype=np.float64)


def push_wrenches(obj: AnalyticObject, accel: float = 10.0) -> jax.Array:
    """The six disturbance wrenches of the push test: m × ``accel`` along ±x, ±y, ±z of {N}.

    The physics validation (:mod:`graspjax.verify.physics`, the DexGraspBench protocol) pushes the object,
    gravity off, with these forces at its centre of mass, one at a time; the rows are in its order
    (+x, -x, +y, -y, +z, -z). The moments about the centre of mass are zero, as in
    :func:`weight_wrench`; a grasp resists push k with forces f_k where G f_k = -w_k.

    Returns:
      (6, 6) = (force [N], moment [N m]) per row, in the world frame.
    """
    _check_object(obj)
    m = obj.mass
    force = m * jnp.asarray(accel, m.dtype) * jnp.asarray(PUSH_DIRECTIONS, m.dtype)
    return jnp.concatenate([force, jnp.zeros_like(force)], axis=-1)
