"""Exact distances of line segments to the analytic objects, to other segments and to boxes.

The primitives of the non-penetration distances (:mod:`graspjax.grasp.clearance` assembles them
over the hand's capsules, palm and mounts): segment-object (by bisection on the segment's
parameter with envelope-theorem derivatives), segment-segment and segment-box (closed form),
and box-object. Every function is pure and jittable; first derivatives are exact and finite
everywhere (a subgradient at 0), see :mod:`graspjax.grasp.clearance` for the conventions."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from graspjax._validation import as_array, check_positive, check_rotations, vectorize
from graspjax.model import meshes as _meshes
from graspjax.model import objects as _objects
from graspjax.model import surfaces as _surfaces
from graspjax.model.objects import (
    AnalyticObject,
    Box,
    Cylinder,
    Ellipsoid,
    Mesh,
    Sphere,
)

__all__ = ["segment_object_distance", "segment_segment_distance", "segment_box_distance", "box_object_distance"]

# Bisection steps of the segment-object search: the bracket on t shrinks to 2^-n of the
# segment, 2.3e-10 in float64 (1.3e-11 m on a 55 mm link) and 6e-8 in float32 (below float32
# rounding of world coordinates ~0.1 m). The value error is below that: quadratic in the
# bracket at a smooth minimum, and at most (segment length) x (bracket / 2) at a kink.
_BISECTION_STEPS_F64 = 32


_BISECTION_STEPS_F32 = 24
# Offset (a fraction of the segment) of the two one-sided evaluations around t*, see
# _segments_object_distance: 8x the largest distance of t* from a minimizer (half a bracket),
# so that they lie on either side of it; the gradient is off by O(offset).
_ENVELOPE_OFFSET_F64 = 2.0**-30


_ENVELOPE_OFFSET_F32 = 2.0**-22


def _bisection_steps(dtype) -> int:
    return _BISECTION_STEPS_F64 if jnp.finfo(dtype).eps < 1e-10 else _BISECTION_STEPS_F32


# The 12 edges of a box as index pairs into its 8 corners s ∘ half_extents, s ∈ {±1}^3 with
# corner c = 4 [s_x > 0] + 2 [s_y > 0] + [s_z > 0].
_BOX_SIGNS = np.array([[1 if (c >> (2 - i)) & 1 else -1 for i in range(3)] for c in range(8)], dtype=np.float64)
_BOX_EDGES = np.array([(c, c | (1 << b)) for c in range(8) for b in range(3) if not c & (1 << b)], dtype=np.int32)


@jax.custom_jvp
def _norm(v: jax.Array) -> jax.Array:
    """Euclidean norms of the columns of v (3, k) -> (k,); at 0 the derivative is e_0."""
    sq = jnp.sum(v * v, axis=0)
    nonzero = sq > 0
    return jnp.where(nonzero, jnp.sqrt(jnp.where(nonzero, sq, 1.0)), 0.0)


@_norm.defjvp
def _norm_jvp(primals, tangents):
    (v,), (dv,) = primals, tangents
    n = _norm(v)
    nonzero = (n > 0)[None, :]
    e0 = jnp.zeros_like(v).at[0].set(1.0)
    unit = jnp.where(nonzero, v / jnp.where(nonzero, n[None, :], 1.0), e0)
    return n, jnp.sum(unit * dv, axis=0)


def _dot(u: jax.Array, v: jax.Array) -> jax.Array:
    return jnp.sum(u * v, axis=0)


def _rotate(R: jax.Array, v: jax.Array) -> jax.Array:
    """R v for one rotation (3, 3) and points v (3, k), as fused multiply-adds."""
    return jnp.sum(R[:, :, None] * v[None, :, :], axis=1)


def _rotate_inv(R: jax.Array, v: jax.Array) -> jax.Array:
    """Rᵀ v for one rotation (3, 3) and points v (3, k)."""
    return jnp.sum(R[:, :, None] * v[:, None, :], axis=0)


def _sg_tree(tree):
    return jax.tree_util.tree_map(jax.lax.stop_gradient, tree)


def _columns(x: jax.Array) -> jax.Array:
    """(..., 3) -> (3, k), the layout of the cores."""
    return x.reshape(-1, 3).T


def _ratio01(num: jax.Array, den: jax.Array) -> jax.Array:
    """clip(num / den, 0, 1), and 0 where den <= 0 (a degenerate segment or parallel pair)."""
    ok = den > 0
    return jnp.where(ok, jnp.clip(num / jnp.where(ok, den, 1.0), 0.0, 1.0), 0.0)


def _sign(x: jax.Array) -> jax.Array:
    return jnp.where(x >= 0, 1.0, -1.0).astype(x.dtype)


def _box_slope(box: Box, p: jax.Array, d: jax.Array, state: jax.Array, n_iter: int):
    s = _sign(p)
    q = s * p - box.half_extents[:, None]
    outside = jnp.max(q, axis=0) > 0
    slope_out = _dot(s * jnp.maximum(q, 0.0), d)  # |q⁺| n̂·d
    first = (q[0] >= q[1]) & (q[0] >= q[2])
    second = ~first & (q[1] >= q[2])
    sd = s * d
    slope_in = jnp.where(first, sd[0], jnp.where(second, sd[1], sd[2]))
    return jnp.where(outside, slope_out, slope_in), state


def _cylinder_slope(cyl: Cylinder, p: jax.Array, d: jax.Array, state: jax.Array, n_iter: int):
    rho2 = p[0] * p[0] + p[2] * p[2]
    on_axis = rho2 <= 0
    rho = jnp.sqrt(jnp.where(on_axis, 1.0, rho2))
    radial = jnp.where(on_axis, d[0], (p[0] * d[0] + p[2] * d[2]) / rho)  # ê_r·d, ê_r = +x on the axis
    s_axis = _sign(p[1])
    axial = s_axis * d[1]
    q_radial = jnp.where(on_axis, 0.0, rho) - cyl.radius
    q_axial = s_axis * p[1] - 0.5 * cyl.height
    outside = jnp.maximum(q_radial, q_axial) > 0
    slope_out = jnp.maximum(q_radial, 0.0) * radial + jnp.maximum(q_axial, 0.0) * axial
    slope_in = jnp.where(q_radial >= q_axial, radial, axial)
    return jnp.where(outside, slope_out, slope_in), state


def _ellipsoid_slope(ell: Ellipsoid, p: jax.Array, d: jax.Array, u: jax.Array, n_iter: int):
    """n̂·d for an ellipsoid, n̂ ∝ s ∘ y / (u + b) the normal at the closest point, with the root u
    of graspjax.model.objects' Lagrange-multiplier equation (see ``_ellipsoid_closest`` there) found by
    ``n_iter`` steps of the same safeguarded Newton iteration, warm-started from ``u``: along the
    bisection the query point moves by ever smaller steps, so a few steps keep u converged."""
    a = ell.semi_axes[:, None]
    first_min = (jnp.arange(3) == jnp.argmin(ell.semi_axes))[:, None]
    a_min = jnp.min(ell.semi_axes)
    b = (a - a_min) * (a + a_min)
    s = _sign(p)
    y = s * p + jnp.where(first_min, jnp.finfo(p.dtype).eps * a_min, 0.0)
    hi = jnp.sqrt(jnp.sum((a * y) ** 2, axis=0))
    lo = jnp.minimum(jnp.max(a * y - b, axis=0), hi)

    def newton_step(_, state):
        lo, hi, u = state
        ub = u[None, :] + b
        w = a * y / ub
        w2 = jnp.sum(w * w, axis=0)
        phi = 1.0 / jnp.sqrt(w2)
        dphi = jnp.sum(w * w / ub, axis=0) * phi / w2
        below = phi < 1.0  # the root lies above u
        lo, hi = jnp.where(below, u, lo), jnp.where(below, hi, u)
        newton = u - (phi - 1.0) / dphi
        return lo, hi, jnp.where((newton >= lo) & (newton <= hi), newton, jnp.sqrt(lo) * jnp.sqrt(hi))

    _, _, u = jax.lax.fori_loop(0, n_iter, newton_step, (lo, hi, jnp.clip(u, lo, hi)))
    return _dot(s * y / (u[None, :] + b), d), u


# Per object type: (directional-derivative sign function, Newton steps of its first call at the
# midpoint, Newton steps per bisection step after that). Only the ellipsoid iterates.
_SLOPE = {Box: (_box_slope, 0, 0), Cylinder: (_cylinder_slope, 0, 0), Ellipsoid: (_ellipsoid_slope, 32, 8)}


def _object_sd_local(obj, p_world: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(signed distance (k,), outward unit normal in the object frame (3, k)) of world points
    (3, k), from graspjax.model.objects' exact distance cores; differentiable in the points and the object."""
    local = _surfaces._dispatch(_surfaces._LOCAL_DISTANCE, obj)
    p_object = _rotate_inv(obj.rotation, p_world - obj.position[:, None])
    return jax.vmap(lambda x: local(obj, x), in_axes=1, out_axes=(0, 1))(p_object)


def _minimizing_param(obj, a: jax.Array, b: jax.Array) -> jax.Array:
    """argmin_t sd(obj, a + t (b - a)) for segments a, b (3, k), by bisection; not differentiable.

    sd is convex along the segment, so the sign of a subgradient n̂·(b - a) at the midpoint
    tells which half holds a minimizer (zero: the midpoint is one).
    """
    obj, a, b = _sg_tree(obj), jax.lax.stop_gradient(a), jax.lax.stop_gradient(b)
    a_object = _rotate_inv(obj.rotation, a - obj.position[:, None])
    d_object = _rotate_inv(obj.rotation, b - a)
    slope, n_first, n_step = _surfaces._dispatch(_SLOPE, obj)
    k = a.shape[1]
    _, state = slope(obj, a_object + 0.5 * d_object, d_object, jnp.full(k, jnp.inf, a.dtype), n_first)

    def step(_, carry):
        lo, hi, state = carry
        mid = 0.5 * (lo + hi)
        g, state = slope(obj, a_object + mid[None, :] * d_object, d_object, state, n_step)
        descending = g < 0  # the minimizer lies right of mid
        return jnp.where(descending, mid, lo), jnp.where(descending, hi, mid), state

    carry = (jnp.zeros(k, a.dtype), jnp.ones(k, a.dtype), state)
    lo, hi, _ = jax.lax.fori_loop(0, _bisection_steps(a.dtype), step, carry)
    # a bracket that never left an end holds a minimizer at that end: return it exactly
    return jnp.where(lo == 0, 0.0, jnp.where(hi == 1, 1.0, 0.5 * (lo + hi)))


def _segments_object_distance(obj, a: jax.Array, b: jax.Array) -> jax.Array:
    """min over each segment a -> b (3, k) of the object's signed distance, (k,).

    The bisection's t* lies within 2^-33 of a minimizer. sd is evaluated, with its slope
    s = n̂·(b - a) along the segment, just left and right of it, at t₋ = t* - δ and t₊ = t* + δ
    (δ = 2^-30, ``_ENVELOPE_OFFSET_F64``; both at t* when t* is an end of the segment), so
    that s₋ <= 0 <= s₊ (convexity).

    Gradient: the envelope theorem, in the form that also holds where the minimum sits on a
    kink of sd along the segment (a ridge of the medial set inside a box, cylinder or
    ellipsoid, crossed by a penetrating link): the minimum is the saddle point of
    λ F₋ + (1 - λ) F₊ over the two pieces meeting there, with λ = s₊ / (s₊ - s₋), and its
    gradient is λ ∇F₋ + (1 - λ) ∇F₊, here evaluated at t₋ and t₊ (relative error O(δ), ~1e-9;
    more near an ellipsoid's medial set, where sd's Hessian is large). At a smooth minimum
    λ ≈ 1/2 and this is the usual envelope gradient.

    Value: where s₋ < 0 < s₊, the intersection of the two tangent lines, a lower bound of the
    convex function's minimum, exact at a kink between affine pieces (a box's interior) and
    O(curvature (δ |b - a|)²) ≈ 1e-17 m low at a smooth minimum; otherwise sd at t₋ (s₋ = 0)
    or t₊ (s₊ = 0), which is then a minimizer.
    """
    d = b - a
    if isinstance(obj, Mesh):  # not convex along the segment: samples and a local search (docs/meshes.md)
        return _meshes.segments_min_distance(obj, a, b)
    if isinstance(obj, Sphere):  # closed form: the centre's distance to the segment
        c = obj.position[:, None]
        t = jax.lax.stop_gradient(_ratio01(_dot(c - a, d), _dot(d, d)))
        return _norm(a + t[None, :] * d - c) - obj.radius
    sg = jax.lax.stop_gradient
    t = sg(_minimizing_param(obj, a, b))
    delta = _ENVELOPE_OFFSET_F64 if jnp.finfo(a.dtype).eps < 1e-10 else _ENVELOPE_OFFSET_F32
    t_left = jnp.where(t == 1, 1.0, jnp.maximum(t - delta, 0.0))
    t_right = jnp.where(t == 0, 0.0, jnp.minimum(t + delta, 1.0))
    k = a.shape[1]
    f, n = _object_sd_local(obj, jnp.concatenate([a + t_left[None, :] * d, a + t_right[None, :] * d], axis=1))
    f_left, f_right = f[:k], f[k:]
    slope = _dot(sg(n), jnp.tile(sg(_rotate_inv(obj.rotation, d)), (1, 2)))
    s_left, s_right = slope[:k], slope[k:]
    gap = s_right - s_left
    lam = jnp.where(gap > 0, jnp.clip(s_right / jnp.where(gap > 0, gap, 1.0), 0.0, 1.0), 0.5)
    envelope = lam * f_left + (1.0 - lam) * f_right
    # tangent-line intersection: λ s₋ + (1 - λ) s₊ = 0 makes it envelope + λ s₋ (t₊ - t₋)
    bracketing = (s_left < 0) & (s_right > 0)
    return envelope + sg(jnp.where(bracketing, lam * s_left * (t_right - t_left), 0.0))


def segment_object_distance(obj: AnalyticObject, a: jax.Array, b: jax.Array) -> jax.Array:
    """Signed distance from a segment to an object: min_{t ∈ [0, 1]} sd(obj, a + t (b - a)).

    Negative when the segment enters the object (then minus the depth of its deepest point).
    A capsule of radius r around the segment clears the object by this value minus r. Exact
    to the bisection's bracket (see the module docstring); the gradient with respect to ``a``,
    ``b`` and every field of ``obj`` is exact (envelope theorem) and finite everywhere.

    Args:
      obj: a :class:`~graspjax.Cylinder`, :class:`~graspjax.Sphere`, :class:`~graspjax.Box`
        or :class:`~graspjax.Ellipsoid` (not batched).
      a, b: (..., 3) segment endpoints in the world frame [m]; leading axes broadcast.
    Returns:
      (...,) [m].
    """
    _objects._check_object(obj)
    a = as_array("a", a, (3,))
    b = as_array("b", b, (3,))
    shape = jnp.broadcast_shapes(a.shape, b.shape)
    a, b = (_columns(jnp.broadcast_to(x, shape)) for x in (a, b))
    return _segments_object_distance(obj, a, b).reshape(shape[:-1])


def _closest_params(a0, a1, b0, b1):
    """Parameters (s, t) of the closest points a0 + s (a1 - a0), b0 + t (b1 - b0); (3, k) -> (k,).

    Ericson, *Real-Time Collision Detection*, §5.1.9: s from the interior stationary point of
    |r + s d1 - t d2|² (0 for parallel segments, whose every s is optimal for some t), clamped
    to [0, 1]; t = the best t for that s, and where it leaves [0, 1] it is clamped and s is
    recomputed as the best s for the clamped t. Exact for crossing, parallel and zero-length
    segments (one or both): against a brute-force grid and the earlier best-of-five-candidates
    form to 1e-15 (3000 random pairs, a tenth parallel, a tenth degenerate), and 15-30 %
    cheaper than it (value and gradient of the hand's 160 pairs, 16 lanes, CPU).
    """
    d1, d2, r = a1 - a0, b1 - b0, a0 - b0
    a, e, b = _dot(d1, d1), _dot(d2, d2), _dot(d1, d2)
    c, f = _dot(d1, r), _dot(d2, r)
    s = _ratio01(b * f - c * e, a * e - b * b)
    e_ok = e > 0  # B a point: t = 0 and s the best for it
    t_raw = jnp.where(e_ok, (b * s + f) / jnp.where(e_ok, e, 1.0), 0.0)
    s = jnp.where((t_raw < 0) | ~e_ok, _ratio01(-c, a), jnp.where(t_raw > 1, _ratio01(b - c, a), s))
    return s, jnp.clip(t_raw, 0.0, 1.0)


def _segments_segments_distance(a0, a1, b0, b1) -> jax.Array:
    """Distance between the segments a0-a1 and b0-b1, all (3, k); (k,)."""
    sg = jax.lax.stop_gradient
    s, t = _closest_params(sg(a0), sg(a1), sg(b0), sg(b1))
    s, t = sg(s)[None, :], sg(t)[None, :]
    return _norm(a0 + s * (a1 - a0) - b0 - t * (b1 - b0))


def segment_segment_distance(a0: jax.Array, a1: jax.Array, b0: jax.Array, b1: jax.Array) -> jax.Array:
    """Euclidean distance between the segments a0-a1 and b0-b1 (>= 0).

    Two capsules of radii r_a, r_b clear each other by this value minus (r_a + r_b). Closed
    form (clamped closest points, Ericson §5.1.9); parallel and zero-length
    segments are exact and NaN-free. The gradient is exact where the distance is
    differentiable; where it is not (crossing segments at distance 0, parallel overlapping
    segments tilted out of parallel) it is the finite derivative for the chosen pair of
    closest points.

    Args:
      a0, a1, b0, b1: (..., 3) endpoints [m]; leading axes broadcast.
    Returns:
      (...,) [m].
    """
    pts = [as_array(n, x, (3,)) for n, x in zip(("a0", "a1", "b0", "b1"), (a0, a1, b0, b1))]
    shape = jnp.broadcast_shapes(*(p.shape for p in pts))
    cols = [_columns(jnp.broadcast_to(p, shape)) for p in pts]
    return _segments_segments_distance(*cols).reshape(shape[:-1])


def _box(R: jax.Array, p: jax.Array, half_extents: jax.Array) -> Box:
    """A :class:`~graspjax.Box` pytree for the distance cores (its mass is unused)."""
    return Box(half_extents=half_extents, position=p, rotation=R, mass=jnp.ones((), half_extents.dtype))


def _box_edges(box: Box) -> tuple[jax.Array, jax.Array]:
    """The 12 edges of a box in the world frame: start and end points, (3, 12) each.

    Each end is placed from its own static corner signs (no gather of the 8 corners, whose
    gradient would be a scatter-add: see ``self_pairs``)."""
    def place(corner_index):
        local = jnp.asarray(_BOX_SIGNS[corner_index].T, box.half_extents.dtype) * box.half_extents[:, None]
        return box.position[:, None] + _rotate(box.rotation, local)

    return place(_BOX_EDGES[:, 0]), place(_BOX_EDGES[:, 1])


def _box_args(T_world_box, half_extents) -> tuple[jax.Array, jax.Array, jax.Array]:
    """(R_world_box, p_world_box, half_extents) from a (4, 4) pose or a tuple (R, p), checked."""
    if isinstance(T_world_box, tuple):
        if len(T_world_box) != 2:
            raise ValueError("T_world_box: expected a (4, 4) transform or a tuple (R_world_box, p_world_box)")
        R, p = as_array("R_world_box", T_world_box[0], (3, 3)), as_array("p_world_box", T_world_box[1], (3,))
        check_rotations("R_world_box", R)
    else:
        T = as_array("T_world_box", T_world_box, (4, 4))
        R, p = T[..., :3, :3], T[..., :3, 3]
        check_rotations("T_world_box", R)
    he = as_array("half_extents", half_extents, (3,))
    check_positive("half_extents", he)
    return R, p, he


def segment_box_distance(T_world_box, half_extents: jax.Array, a: jax.Array, b: jax.Array) -> jax.Array:
    """Signed distance from a segment to a solid box (the palm), as :func:`segment_object_distance`.

    Args:
      T_world_box: (..., 4, 4) pose of the box centre and axes (a proper rigid transform), or
        a tuple (R_world_box (..., 3, 3), p_world_box (..., 3)).
      half_extents: (..., 3) half side lengths along the box's axes [m], > 0.
      a, b: (..., 3) segment endpoints in the world frame [m]. All leading axes broadcast.
    Returns:
      (...,) [m], negative when the segment enters the box.
    """
    R, p, he = _box_args(T_world_box, half_extents)

    def core(R_, p_, he_, a_, b_):
        return _segments_object_distance(_box(R_, p_, he_), a_[:, None], b_[:, None])[0]

    return vectorize(core, "(3,3),(3),(3),(3),(3)->()", R, p, he, as_array("a", a, (3,)), as_array("b", b, (3,)))


def _ellipsoid_support(ell: Ellipsoid, v_world: jax.Array) -> jax.Array:
    """Points of the ellipsoid farthest along unit directions v (3, k): c + R A² Rᵀv / |A Rᵀv|."""
    w = _rotate_inv(ell.rotation, v_world) * ell.semi_axes[:, None]
    return ell.position[:, None] + _rotate(ell.rotation, ell.semi_axes[:, None] * w / _norm(w)[None, :])


def _box_object_queries(box: Box, obj):
    """The segments whose distances make up :func:`box_object_distance`.

    Returns ``(vs_object, vs_box, radius)``: pairs of endpoint arrays (3, k) of segments to
    measure against the object (or None) and against the box, and the radius to subtract from
    the least of all these distances. Zero-length segments stand for points.
    """
    if isinstance(obj, Sphere):  # the centre against the box
        c = obj.position[:, None]
        return None, (c, c), obj.radius
    if isinstance(obj, Cylinder):  # the axis against the box
        half_axis = (0.5 * obj.height) * obj.rotation[:, 1:2]
        return None, (obj.position[:, None] - half_axis, obj.position[:, None] + half_axis), obj.radius
    box_edges = _box_edges(box)
    zero = jnp.zeros((), box.half_extents.dtype)
    if isinstance(obj, Box):  # every edge of either box against the other
        return box_edges, _box_edges(obj), zero
    # Ellipsoid (Mesh): the box's edges, and the object's support points towards the six faces
    # (a mesh's: convex-hull vertices; exact when apart for the same reason as the ellipsoid's)
    support_fn = _meshes.support_points if isinstance(obj, Mesh) else _ellipsoid_support
    support = support_fn(obj, jnp.concatenate([box.rotation, -box.rotation], axis=1))
    return box_edges, (support, support), zero


def _box_object_core(box: Box, obj) -> jax.Array:
    vs_object, vs_box, radius = _box_object_queries(box, obj)
    d = jnp.min(_segments_object_distance(box, *vs_box))
    if vs_object is not None:
        d = jnp.minimum(d, jnp.min(_segments_object_distance(obj, *vs_object)))
    return d - radius


def box_object_distance(T_world_box, half_extents: jax.Array, obj: AnalyticObject) -> jax.Array:
    """Signed distance between a solid box (the palm) and an object; >= 0 iff they do not overlap.

    Per object type:
      * Sphere: exact, sd_box(centre) - radius (also in penetration).
      * Cylinder: the distance of the axis segment to the box minus the radius, i.e. the
        distance to the capsule enclosing the cylinder: exact when the box's nearest point
        faces the lateral surface (the closest axis point lies strictly inside the axis),
        conservative (too small, by at most the radius) when it faces a cap.
      * Box: the least signed distance of the 12 edges of either box to the other box. When
        the boxes are apart this is exact (the closest pair of two convex polytopes is a
        vertex-face, edge-edge or face-face pair, and every vertex lies on an edge); when they
        overlap some edge enters the other box, so it is <= 0, but it is not the penetration
        depth.
      * Ellipsoid: the least of the box edges' distances to the ellipsoid and the box's signed
        distance at the six support points of the ellipsoid towards the box's face normals.
        Exact when they are apart (if the nearest box point lies inside a face, the nearest
        ellipsoid point is the support point towards that face; otherwise it lies on an edge);
        when they overlap it is <= 0 except when the ellipsoid skewers the box through two
        opposite faces without touching an edge; not the penetration depth.

    Args:
      T_world_box: (..., 4, 4) box pose, or a tuple (R_world_box (..., 3, 3), p_world_box (..., 3)).
      half_extents: (..., 3) half side lengths [m], > 0.
      obj: an analytic object (not batched).
    Returns:
      (...,) [m].
    """
    _objects._check_object(obj)
    R, p, he = _box_args(T_world_box, half_extents)
    return vectorize(lambda R_, p_, he_: _box_object_core(_box(R_, p_, he_), obj), "(3,3),(3),(3)->()", R, p, he)
