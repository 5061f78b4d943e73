"""Geometry of the analytic objects' surfaces: signed distance, normal and closest point
(thesis eq. 4.13), surface frames [n̂ t̂ ô] and surface coordinates (eq. 4.2).

The object types and their constructors are in :mod:`graspjax.model.objects`; each operation is a
dispatch table over the four primitives, and each primitive's closed forms agree with each other
(tested pairwise in tests/test_objects.py)."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from graspjax._validation import as_array
from graspjax.model.meshes import mesh_local as _mesh_local
from graspjax.model.objects import (
    _ELLIPSOID_ITERATIONS,
    _PARAMETRIZED,
    AnalyticObject,
    Box,
    Cylinder,
    Ellipsoid,
    Mesh,
    Sphere,
    _check_object,
)
from graspjax.solvers.linalg import full_precision

__all__ = ["signed_distance", "surface_normal", "closest_surface_point", "surface_frame", "surface_point",
           "surface_coordinates"]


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
    Mesh: _mesh_local,  # the sampled distance of graspjax.model.meshes (docs/meshes.md)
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
