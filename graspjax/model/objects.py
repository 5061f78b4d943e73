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

Longer than 500 lines: the four primitives and the five operations on them (distance, normal,
closest point, surface frame, surface coordinates) are one dispatch table per operation; each
primitive's closed forms must agree with each other and are tested pairwise.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from graspjax._validation import as_array, check_positive, is_concrete
from graspjax.model.kinematics import _rotation_xyz_fixed_host, rotation_xyz_fixed
from graspjax.solvers.linalg import full_precision

__all__ = [
    "Cylinder",
    "Sphere",
    "Box",
    "Ellipsoid",
    "AnalyticObject",
    "cylinder",
    "sphere",
    "box",
    "ellipsoid",
    "surface_frame",
    "surface_point",
    "surface_coordinates",
    "signed_distance",
    "surface_normal",
    "closest_surface_point",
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


@jax.tree_util.register_dataclass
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


@jax.tree_util.register_dataclass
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


@jax.tree_util.register_dataclass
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


@jax.tree_util.register_dataclass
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


AnalyticObject = Cylinder | Sphere | Box | Ellipsoid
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


def _check_object(obj, allowed=(Cylinder, Sphere, Box, Ellipsoid), what="an analytic object") -> None:
    if not isinstance(obj, allowed):
        names = ", ".join(c.__name__ for c in allowed)
        raise TypeError(f"obj: expected {what} ({names}), got {type(obj).__name__}")


# --- small differentiable helpers -----------------------------------------------------------


@jax.custom_jvp
def _norm(v: jax.Array) -> jax.Array:
    """Euclidean norm of one vector (k,); at 0 its derivative is the subgradient e_0."""
    sq = jnp.sum(v * v)
    nonzero = sq > 0
    return jnp.where(nonzero, jnp.sqrt(jnp.where(nonzero, sq, 1.0)), 0.0)


def _unit(v: jax.Array, norm: jax.Array) -> jax.Array:
    """v / |v| for one vector (k,), with the fallback e_0 at v = 0 (never NaN)."""
    e0 = jnp.zeros_like(v).at[0].set(1.0)
    nonzero = norm > 0
    return jnp.where(nonzero, v / jnp.where(nonzero, norm, 1.0), e0)


@_norm.defjvp
def _norm_jvp(primals, tangents):
    (v,), (dv,) = primals, tangents
    n = _norm(v)
    return n, jnp.dot(_unit(v, n), dv)


def _sign_nonneg(x: jax.Array) -> jax.Array:
    """Elementwise sign with sign(0) = +1 (the deterministic side on a symmetry plane)."""
    return jnp.where(x >= 0, 1.0, -1.0).astype(x.dtype)


def _one_hot(k: jax.Array, n: int, dtype) -> jax.Array:
    return (jnp.arange(n) == k).astype(dtype)


def _rect_sdf(q: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Signed distance and its gradient for max-type distances q = |p| - extents (k,).

    Outside (some q_i > 0) the distance is |max(q, 0)|; inside (all q_i <= 0, the surface
    included) it is max_i q_i, taken at the first maximizing index so that the value and the
    returned gradient (a unit vector in the q coordinates) use the same choice.
    """
    onehot = _one_hot(jnp.argmax(q), q.shape[0], q.dtype)
    q_max = jnp.sum(q * onehot)
    q_out = jnp.maximum(q, 0.0)
    d_out = _norm(q_out)
    outside = q_max > 0
    sd = jnp.where(outside, d_out, q_max)
    grad_q = jnp.where(outside, _unit(q_out, d_out), onehot)
    return sd, grad_q


# --- local (object-frame) distance cores, one point each: (sd, outward unit normal) ---------


def _sphere_local(obj: Sphere, p: jax.Array):
    rho = _norm(p)
    return rho - obj.radius, _unit(p, rho)


def _box_local(obj: Box, p: jax.Array):
    s = _sign_nonneg(p)
    sd, grad_q = _rect_sdf(s * p - obj.half_extents)
    return sd, s * grad_q


def _cylinder_local(obj: Cylinder, p: jax.Array):
    radial = jnp.stack([p[0], p[2]])
    rho = _norm(radial)
    e_radial = _unit(radial, rho)  # fallback local +x on the axis
    s_axis = _sign_nonneg(p[1])
    q = jnp.stack([rho - obj.radius, s_axis * p[1] - 0.5 * obj.height])
    sd, grad_q = _rect_sdf(q)
    n = jnp.stack([grad_q[0] * e_radial[0], grad_q[1] * s_axis, grad_q[0] * e_radial[1]])
    return sd, n


def _ellipsoid_phi(u, a, b, y):
    """Φ(u) = 1/|w| with w_i = a_i y_i / (u + b_i), and dΦ/du (> 0, Φ increasing)."""
    w = a * y / (u + b)
    w2 = jnp.sum(w * w)
    norm_w = jnp.sqrt(w2)
    return 1.0 / norm_w, jnp.sum(w * w / (u + b)) / (w2 * norm_w)


def _ellipsoid_root(a, b, y):
    """Root u* > 0 of Φ(u) = 1 by safeguarded Newton (bracketed, geometric bisection fallback).

    The bracket [lo, hi] is valid by construction: at lo = max_i (a_i y_i - b_i) the term i of
    |w| is 1, so Φ <= 1; at hi = |a ∘ y| every w_i <= a_i y_i / hi, so Φ >= 1. Newton on Φ
    (nearly linear in u both near the pole u -> 0 and for large u) converges in a few steps;
    steps leaving the bracket are replaced by the geometric mean of its ends.
    """
    lo = jnp.max(a * y - b)
    hi = jnp.sqrt(jnp.sum((a * y) ** 2))
    lo = jnp.minimum(lo, hi)

    def body(_, state):
        lo, hi, u = state
        phi, dphi = _ellipsoid_phi(u, a, b, y)
        below = phi < 1.0  # |w| > 1: the root lies above u
        lo = jnp.where(below, u, lo)
        hi = jnp.where(below, hi, u)
        newton = u - (phi - 1.0) / dphi
        inside = (newton >= lo) & (newton <= hi)
        return lo, hi, jnp.where(inside, newton, jnp.sqrt(lo) * jnp.sqrt(hi))

    _, _, u = jax.lax.fori_loop(0, _ELLIPSOID_ITERATIONS, body, (lo, hi, hi))
    return u


def _ellipsoid_closest(a: jax.Array, p: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Closest surface point and outward unit normal there, for one point p (3,) in {B}.

    Lagrange-multiplier form of D. Eberly, "Distance from a point to an ellipse, an
    ellipsoid, or a hyperellipsoid" (Geometric Tools, 2013): in the first octant (y = |p|) the closest point is
    x_i = a_i² y_i / (a_i² + t), t the largest root of Σ (a_i y_i / (a_i² + t))² = 1,
    t > -a_min² (t > 0 outside, t < 0 inside). With u = t + a_min² and
    b_i = a_i² - a_min² >= 0 the denominators are u + b_i, free of cancellation near the pole
    u -> 0. The root is found without derivatives (:func:`_ellipsoid_root`); two Newton steps
    through the differentiable inputs give the implicit-function-theorem derivatives of u,
    exact to second order (one step would give the first), so the closest point and the
    normal have exact first and second derivatives.

    Deep inside (u < a_min²/4) the coordinates along the smallest axis (or the tied smallest
    axes, set T) are taken from the surface equation instead, |x_T| = a_min sqrt(1 - Σ_{i∉T}
    (x_i/a_i)²) along y_T, which stays well conditioned where x_T = a_min² y_T / u is 0/0:
    on the plane y_T = 0, where the inside solution leaves the plane (the medial set). There
    y_k of the first smallest axis k is offset by ε a_k (ε the machine epsilon), which
    selects the +side and keeps u > 0; it moves the query point by less than its own
    rounding error (the distance is 1-Lipschitz).
    """
    s = _sign_nonneg(p)
    onehot = _one_hot(jnp.argmin(a), 3, a.dtype)
    a_min = jnp.sum(a * onehot)
    b = (a - a_min) * (a + a_min)  # exactly 0 on the smallest axes, even with FMA contraction
    tied = b == 0
    finfo = jnp.finfo(a.dtype)
    y = s * p + (finfo.eps * a_min) * onehot
    sg = jax.lax.stop_gradient
    u = _ellipsoid_root(sg(a), sg(b), sg(y))
    for _ in range(2):
        phi, dphi = _ellipsoid_phi(u, a, b, y)
        u = u - (phi - 1.0) / dphi
    x = a * a * y / (u + b)
    y_T = jnp.where(tied, y, 0.0)
    rest = jnp.sum(jnp.where(tied, 0.0, (x / a) ** 2))
    radius_T = a_min * jnp.sqrt(jnp.maximum(1.0 - rest, finfo.tiny))
    x_T = radius_T * y_T / jnp.sqrt(jnp.sum(y_T * y_T))
    x = jnp.where(tied & (u < 0.25 * a_min * a_min), x_T, x)
    m = x / (a * a)  # ∝ the gradient of Σ (x_i/a_i)², outward
    return s * x, s * m / jnp.sqrt(jnp.sum(m * m))


@jax.custom_jvp
def _ellipsoid_local_exact(a: jax.Array, p: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(signed distance (p - x)·n̂, outward normal n̂) for one point p (3,) in {B}."""
    x, n = _ellipsoid_closest(a, p)
    return jnp.dot(p - x, n), n


@_ellipsoid_local_exact.defjvp
def _ellipsoid_local_exact_jvp(primals, tangents):
    # Envelope theorem: d sd = n̂·dp - n̂·(surface velocity at x), where the surface point with
    # fixed x/a moves by x ∘ da / a. Exact, and free of the cancellations (~ε a²/u) that
    # differentiating x itself suffers near the medial set. The normal is differentiated
    # through the closest-point formulas (its derivative is the Hessian of sd).
    (a, p), (da, dp) = primals, tangents
    (x, n), (_, dn) = jax.jvp(_ellipsoid_closest, (a, p), (da, dp))
    return (jnp.dot(p - x, n), n), (jnp.dot(n, dp) - jnp.dot(n * x / a, da), dn)


def _ellipsoid_local(obj: Ellipsoid, p: jax.Array):
    return _ellipsoid_local_exact(obj.semi_axes, p)


_LOCAL_DISTANCE = {
    Sphere: _sphere_local,
    Box: _box_local,
    Cylinder: _cylinder_local,
    Ellipsoid: _ellipsoid_local,
}


def _dispatch(table: dict, obj):
    for cls, fn in table.items():
        if isinstance(obj, cls):
            return fn
    raise TypeError(f"obj: unsupported object type {type(obj).__name__}")  # pragma: no cover


def _local_distance(obj, p_world: jax.Array):
    """(sd, outward unit normal in {B}) for one world point (3,)."""
    p_object = obj.rotation.T @ (p_world - obj.position)
    return _dispatch(_LOCAL_DISTANCE, obj)(obj, p_object)


def _points(p_world) -> jax.Array:
    return as_array("p_world", p_world, (3,))


@full_precision
def signed_distance(obj: AnalyticObject, p_world: jax.Array) -> jax.Array:
    """Exact Euclidean signed distance to the object's surface ∂O (eq. 4.13: s ∈ ∂O ⇔ sd = 0).

    Positive outside, negative inside, zero on the surface. Differentiable in the point and
    in every field of the object; ∇_p sd = -:func:`surface_normal` everywhere.

    Args:
      obj: a :class:`Cylinder`, :class:`Sphere`, :class:`Box` or :class:`Ellipsoid`.
      p_world: (..., 3) query points in the world frame [m].
    Returns:
      (...,) signed distances [m].
    """
    _check_object(obj)
    return jnp.vectorize(lambda p: _local_distance(obj, p)[0], signature="(3)->()")(_points(p_world))


@full_precision
def surface_normal(obj: AnalyticObject, p_world: jax.Array) -> jax.Array:
    """Unit inward normal n̂ = -∇ signed_distance, the contact normal for points on ∂O.

    For any point it is the inward normal at (one of) its closest surface points; on the
    medial set the choice is deterministic (see the module docstring). Never NaN.

    Args:
      obj: an analytic object.
      p_world: (..., 3) query points in the world frame [m].
    Returns:
      n_world: (..., 3) unit vectors in the world frame, pointing into the object.
    """
    _check_object(obj)

    def core(p):
        return -(obj.rotation @ _local_distance(obj, p)[1])

    return jnp.vectorize(core, signature="(3)->(3)")(_points(p_world))


@full_precision
def closest_surface_point(obj: AnalyticObject, p_world: jax.Array) -> jax.Array:
    """Closest point of the surface ∂O, p - sd ∇sd (the deterministic choice on the medial set).

    Args:
      obj: an analytic object.
      p_world: (..., 3) query points in the world frame [m].
    Returns:
      (..., 3) surface points in the world frame [m].
    """
    _check_object(obj)

    def core(p):
        sd, n_object = _local_distance(obj, p)
        return p - sd * (obj.rotation @ n_object)

    return jnp.vectorize(core, signature="(3)->(3)")(_points(p_world))


# --- surface coordinates (thesis §4.2.1) ----------------------------------------------------


def _contact_rotation(n, t):
    return jnp.stack([n, t, jnp.cross(n, t)], axis=-1)


def _cylinder_frame_local(obj: Cylinder, coords):
    h, phi = coords[0], coords[1]
    c, s = jnp.cos(phi), jnp.sin(phi)
    zero, one = jnp.zeros_like(c), jnp.ones_like(c)
    r = obj.radius
    p = jnp.stack([r * c, h, -r * s])  # Ry(φ)·(r, h, 0)
    n = jnp.stack([-c, zero, s])  # inward: -radial
    t = jnp.stack([zero, one, zero])  # the axis
    return p, _contact_rotation(n, t)


def _polar_direction(coords):
    """u(θ, φ) = Ry(φ)·(sin θ, cos θ, 0) and ∂u/∂θ."""
    theta, phi = coords[0], coords[1]
    ct, st, cp, sp = jnp.cos(theta), jnp.sin(theta), jnp.cos(phi), jnp.sin(phi)
    u = jnp.stack([st * cp, ct, -st * sp])
    du_dtheta = jnp.stack([ct * cp, -st, -ct * sp])
    return u, du_dtheta


def _sphere_frame_local(obj: Sphere, coords):
    u, du_dtheta = _polar_direction(coords)
    return obj.radius * u, _contact_rotation(-u, du_dtheta)


def _ellipsoid_frame_local(obj: Ellipsoid, coords):
    a = obj.semi_axes
    u, du_dtheta = _polar_direction(coords)
    grad = u / a  # ∝ ∇((x/a)² + ...) at x = a u: the outward normal direction
    n = -grad / jnp.sqrt(jnp.sum(grad * grad))
    dp_dtheta = a * du_dtheta  # never zero, the poles included
    t = dp_dtheta / jnp.sqrt(jnp.sum(dp_dtheta * dp_dtheta))
    return a * u, _contact_rotation(n, t)


_LOCAL_FRAME = {
    Cylinder: _cylinder_frame_local,
    Sphere: _sphere_frame_local,
    Ellipsoid: _ellipsoid_frame_local,
}


def _surface_frame_core(obj, coords):
    p_object, R_object_contact = _dispatch(_LOCAL_FRAME, obj)(obj, coords)
    return obj.position + obj.rotation @ p_object, obj.rotation @ R_object_contact


def _coords(coords) -> jax.Array:
    return as_array("coords", coords, (2,))


@full_precision
def surface_frame(obj: AnalyticObject, coords: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Surface point and contact frame from surface coordinates (thesis §4.2.1, eq. 4.2).

    Coordinates: (h, φ) on a :class:`Cylinder`, (θ, φ) on a :class:`Sphere` or
    :class:`Ellipsoid` (see the module docstring). The frame is smooth in the coordinates:
    columns [n̂ t̂ ô] with n̂ the inward unit normal, t̂ the axis direction (cylinder) or the
    normalized ∂p/∂θ (sphere, ellipsoid), ô = n̂ × t̂.

    Args:
      obj: a Cylinder, Sphere or Ellipsoid (a Box has no surface coordinates: ``TypeError``).
      coords: (..., 2) surface coordinates [m, rad] or [rad, rad].
    Returns:
      p_world: (..., 3) the surface point [m].
      R_world_contact: (..., 3, 3) the contact frame {C}, det +1.
    """
    _check_object(obj, _PARAMETRIZED, "an object with surface coordinates")
    core = jnp.vectorize(lambda c: _surface_frame_core(obj, c), signature="(2)->(3),(3,3)")
    return core(_coords(coords))


@full_precision
def surface_point(obj: AnalyticObject, coords: jax.Array) -> jax.Array:
    """The surface point s(h, φ) / s(θ, φ) in the world frame: ``surface_frame(...)[0]``.

    Args:
      obj: a Cylinder, Sphere or Ellipsoid.
      coords: (..., 2) surface coordinates.
    Returns:
      p_world: (..., 3) [m].
    """
    return surface_frame(obj, coords)[0]


def _safe_atan2(y, x):
    """atan2 with value 0 and zero derivative at (0, 0) (never NaN)."""
    nonzero = (x * x + y * y) > 0
    return jnp.where(nonzero, jnp.arctan2(jnp.where(nonzero, y, 0.0), jnp.where(nonzero, x, 1.0)), 0.0)


def _polar_coordinates(v):
    """(θ, φ) of the direction of v (3,): θ from +y, φ = atan2(-z, x); 0 where undefined."""
    rho = _norm(jnp.stack([v[0], v[2]]))
    return jnp.stack([_safe_atan2(rho, v[1]), _safe_atan2(-v[2], v[0])])


def _surface_coordinates_core(obj, p_world):
    p = obj.rotation.T @ (p_world - obj.position)
    if isinstance(obj, Cylinder):
        return jnp.stack([p[1], _safe_atan2(-p[2], p[0])])
    if isinstance(obj, Ellipsoid):
        p = p / obj.semi_axes
    return _polar_coordinates(p)


@full_precision
def surface_coordinates(obj: AnalyticObject, p_world: jax.Array) -> jax.Array:
    """Surface coordinates of a point: the inverse of :func:`surface_point` on the surface.

    Off the surface it returns the coordinates of the central projection -- on a cylinder the
    lateral point at the same height and angle, on a sphere or ellipsoid the point where the
    ray from the centre through ``p_world`` meets the surface (for a sphere the closest point;
    for an ellipsoid generally not: project with :func:`closest_surface_point` first).
    φ ∈ (-π, π], θ ∈ [0, π]; on the axis (cylinder) or pole direction φ = 0, at the centre
    θ = 0. Never NaN.

    Args:
      obj: a Cylinder, Sphere or Ellipsoid.
      p_world: (..., 3) points in the world frame [m].
    Returns:
      coords: (..., 2) (h, φ) or (θ, φ).
    """
    _check_object(obj, _PARAMETRIZED, "an object with surface coordinates")
    core = jnp.vectorize(lambda p: _surface_coordinates_core(obj, p), signature="(3)->(2)")
    return core(_points(p_world))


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
