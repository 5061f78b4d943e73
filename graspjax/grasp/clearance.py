"""Non-penetration clearances of the hand: links, fingertips, mounts and palm versus the object
and versus each other (docs/model.md §5 "Caution"), as smooth, exact distances for the grasp optimizer.

Geometry (the collision model of :func:`graspjax.hand_mjcf`, built from the same
:class:`~graspjax.HandModel`): per finger four capsules -- the proximal link from the joint-1
origin ζ_1 (= the base) to ζ_2, the medial link ζ_2 → ζ_3, the distal link from ζ_3 to
E - r_d û (û the unit distal direction, r_d its radius, so that the rounded end reaches
exactly the tip E) and the fingertip sphere of radius ``hand.fingertip_radius`` centred at E
(a zero-length segment; radius 0 is the thesis' point fingertip) -- with the radii
``hand.link_radii``; the palm box (``palm_center``, ``palm_half_extents`` in the wrist frame
{W}); and per finger a mount capsule of radius ``link_radii[0]`` from the palm box to the
finger base (:meth:`HandModel.mount_segments`; the DLR/HIT II thumb sits 4 cm in front of the
palm, the index, middle and ring bases 4-14 mm above the palm's top face).

Conventions: SI units (m); points are in the world frame {N} unless a name says otherwise;
every clearance is a distance minus the radii, **>= 0 feasible** (0 = touching, negative =
penetrating). Signed distances to the object are those of :func:`graspjax.signed_distance`
(negative inside), so a clearance is negative exactly when two solids overlap.

Distances:
  * capsule-object: min over the capsule's segment of the object's signed distance, minus the
    radius. The signed distance to a convex set is convex along a line, so the minimizer
    t* ∈ [0, 1] is found by a fixed-count bisection on the sign of the directional
    derivative n̂·(b - a) (n̂ the outward normal, a subgradient on the medial set), to 2^-33
    of the segment in float64 (32 steps; 24 in float32). Value and gradient come from the
    exact distances of :mod:`graspjax.model.objects` just left and right of t*, with t* held under
    ``lax.stop_gradient``: the envelope theorem, in a two-sided form that stays exact where a
    penetrating link's deepest point sits on a ridge of the object's medial set (see
    ``_segments_object_distance``). Spheres have the closed form (point-segment distance
    minus the radius).
  * capsule-capsule: the clamped closest points of two segments (Ericson, *Real-Time
    Collision Detection*, §5.1.9), exact for parallel and zero-length segments too; the
    closest parameters are held under ``stop_gradient``.
  * palm-object: see :func:`box_object_distance` (exact for spheres, boxes and ellipsoids
    when separated; conservative for cylinders near the caps).

Derivatives: first derivatives are exact (envelope theorem; relative error ~1e-9 from the
one-sided evaluations) and finite everywhere (the norms use a subgradient at 0). Where the
distance itself is not differentiable (crossing segments, a segment through a sphere's centre,
ties between the candidates of a minimum) a one-sided derivative is returned. Second
derivatives ignore the motion of the closest points (held fixed by ``stop_gradient``) and are
not the Hessian of the distance: use quasi-Newton methods (L-BFGS).

Every function is pure and jittable. The cores are written for one posture; the public
functions are batched over the leading axes of their array arguments with ``jnp.vectorize``
(the hand model and the object are not batched: vmap over them yourself).

A hand read from an MJCF file (:class:`~graspjax.model.mjcf_hand.MJCFHand`): :func:`clearances`,
:func:`self_clearance` and the start sampler's margins dispatch it to
:mod:`graspjax.grasp.mjcf_clearance` (its collision geoms; docs/adding-a-hand.md, "Clearance rows for
a file hand"), which also defines :class:`Clearances`; :func:`clearance_vector` takes either hand's.
"""

from __future__ import annotations

import itertools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from graspjax._validation import as_array, vectorize
from graspjax.grasp import mjcf_clearance as _mjcf
from graspjax.grasp.distances import (
    _box,
    _box_object_queries,
    _rotate,
    _segments_object_distance,
    _segments_segments_distance,
)
from graspjax.grasp.mjcf_clearance import Clearances
from graspjax.model import objects as _objects
from graspjax.model.hand import HandModel
from graspjax.model.kinematics import _finger_geometry_core, rotation_xyz_fixed
from graspjax.model.mjcf_hand import MJCFHand
from graspjax.model.objects import AnalyticObject, Box
from graspjax.solvers.linalg import full_precision

__all__ = [
    "CAPSULE_NAMES",
    "FINGER_PAIR_INDEX",
    "finger_pair_index",
    "HandCapsules",
    "hand_capsules",
    "Clearances",
    "clearances",
    "clearance_vector",
    "min_clearance",
    "self_clearance",
]

# Capsules of one finger, in the order of ``HandCapsules.segments[:, k]``.
CAPSULE_NAMES = ("proximal", "medial", "distal", "tip")
PROXIMAL, MEDIAL, DISTAL, TIP = range(4)


def finger_pair_index(n_fingers: int) -> np.ndarray:
    """Static layout of :attr:`Clearances.finger_finger` for a hand of ``n_fingers`` fingers.

    Returns:
      (n_pairs, 4) int array; row r = (i, j, k, l): entry r is capsule k of finger i against
      capsule l of finger j, with i < j and k, l indexing :data:`CAPSULE_NAMES` (proximal,
      medial, distal, tip sphere). Rows run over the finger pairs (i, j) lexicographically,
      then k, then l: r = 16 p + 4 k + l for the p-th pair; 10 x 16 = 160 rows for 5 fingers.
    """
    rows = [
        (i, j, k, m)
        for i, j in itertools.combinations(range(n_fingers), 2)
        for k in range(4)
        for m in range(4)
    ]
    return np.asarray(rows, dtype=np.int32).reshape(-1, 4)


#: :func:`finger_pair_index` of the five-fingered hand, (160, 4).
FINGER_PAIR_INDEX = finger_pair_index(5)
FINGER_PAIR_INDEX.setflags(write=False)


# --- small differentiable helpers -----------------------------------------------------------
#
# Inside this module points are stored coordinate-major, (3, k): XLA:CPU vectorizes along the
# minor axis, so every operation is then a length-k vector operation (3x faster than (k, 3)).


# --- segment versus a convex object ---------------------------------------------------------
#
# The bisection only needs the sign of the directional derivative n̂·d of the signed distance
# along the segment direction d (object frame), computed here in the (3, k) layout: for boxes
# and cylinders from the same subgradient choices as graspjax.model.objects (first maximal
# coordinate inside; outside, where the distance is C¹, any positive multiple of the
# gradient), for ellipsoids from graspjax.model.objects' closest-point equation with a warm start.


# --- segment versus segment -----------------------------------------------------------------


# --- boxes ------------------------------------------------------------------------------------


# --- the hand's capsules ----------------------------------------------------------------------


class HandCapsules(NamedTuple):
    """Collision capsules of a hand posture, in the world frame (as :func:`graspjax.hand_mjcf`).

    Attributes:
      segments: (..., nf, 4, 2, 3) endpoints of the proximal, medial and distal capsules and
        the fingertip sphere (a zero-length segment at E) of every finger [m].
      radii: (..., nf, 4) their radii: ``link_radii`` and ``fingertip_radius`` [m].
      mount_segments: (..., nf, 2, 3) the mount capsules from the palm box to each finger
        base (:meth:`HandModel.mount_segments` in {N}); zero length for a base inside the box.
      mount_radius: (...) their radius, ``link_radii[0]`` [m].
    """

    segments: jax.Array
    radii: jax.Array
    mount_segments: jax.Array
    mount_radius: jax.Array


def palm_box(hand: HandModel, wrist: jax.Array) -> Box:
    """The palm as a box in the world frame, for the wrist pose ``wrist`` (x, y, z, α, β, γ)."""
    R_world_wrist = rotation_xyz_fixed(wrist[3:])
    return _box(R_world_wrist, wrist[:3] + _rotate(R_world_wrist, hand.palm_center[:, None])[:, 0], hand.palm_half_extents)


def _hand_capsules_core(hand: HandModel, q: jax.Array, wrist: jax.Array) -> HandCapsules:
    origins, _ = _finger_geometry_core(hand, q, wrist)  # (nf, 4, 3): ζ_1 = base, ζ_2, ζ_3, E
    base, j2, j3, tip = origins[:, 0], origins[:, 1], origins[:, 2], origins[:, 3]
    nf = hand.n_fingers
    # |E - ζ_3| is the tip offset d_E exactly, so E - r_d û = ζ_3 + (1 - r_d / d_E)(E - ζ_3).
    shrink = 1.0 - hand.link_radii[DISTAL] / hand.dh_d[:, 4]
    distal_end = j3 + shrink[:, None] * (tip - j3)
    segments = jnp.stack(
        [jnp.stack(pair, axis=1) for pair in ((base, j2), (j2, j3), (j3, distal_end), (tip, tip))], axis=1
    )
    radii = jnp.concatenate(
        [jnp.broadcast_to(hand.link_radii[None, :], (nf, 3)), jnp.broadcast_to(hand.fingertip_radius, (nf, 1))], axis=1
    )
    R_world_wrist = rotation_xyz_fixed(wrist[3:])
    mounts = wrist[:3, None] + _rotate(R_world_wrist, hand.mount_segments().reshape(-1, 3).T)
    return HandCapsules(segments, radii, mounts.T.reshape(nf, 2, 3), hand.link_radii[0])


def _check_posture(hand: HandModel, q, wrist) -> tuple[jax.Array, jax.Array]:
    if not isinstance(hand, HandModel):
        raise TypeError(f"hand: expected a HandModel, got {type(hand).__name__}")
    return as_array("q", q, (hand.n_q,)), as_array("wrist", wrist, (6,))


def hand_capsules(hand: HandModel, q: jax.Array, wrist: jax.Array) -> HandCapsules:
    """World-frame collision capsules of the hand, placed exactly as in the MJCF model.

    Args:
      hand: the hand model.
      q: (..., nq) actuated joint angles [rad] (docs/model.md §2 order).
      wrist: (..., 6) wrist pose (x, y, z, α, β, γ); leading axes broadcast with ``q``'s.
    Returns:
      :class:`HandCapsules`.
    """
    q, wrist = _check_posture(hand, q, wrist)
    out = vectorize(lambda q_, w_: tuple(_hand_capsules_core(hand, q_, w_)), "(n),(6)->(f,c,2,3),(f,c),(f,2,3),()", q, wrist)
    return HandCapsules(*out)


# --- clearances ------------------------------------------------------------------------------


def capsule_endpoints(caps: HandCapsules):
    """Coordinate-major endpoints: P0[:, i, k], P1[:, i, k] of capsule k of finger i (3, nf, 4),
    and M0, M1 of the mounts (3, nf)."""
    P0, P1 = (jnp.transpose(caps.segments[:, :, e], (2, 0, 1)) for e in (0, 1))
    return P0, P1, caps.mount_segments[:, 0].T, caps.mount_segments[:, 1].T


def _flat(P):
    return P.reshape(3, -1)


def _beyond(P):  # the medial, distal and tip capsules of every finger (the proximal ones sit on the palm)
    return P[:, :, MEDIAL:].reshape(3, -1)


def self_pairs(caps: HandCapsules, P0, P1, M0, M1) -> tuple[jax.Array, jax.Array]:
    """``finger_finger`` (P,) and ``link_mount`` (nf, nf, 3): one closed-form batch of capsule pairs,
    every capsule of finger i vs every capsule of finger j > i, then the medial, distal and tip
    capsules of finger i vs the mount of finger j."""
    radii, r_mount = caps.radii, caps.mount_radius
    nf = radii.shape[0]
    # FINGER_PAIR_INDEX's rows, one block per first finger i: rows (j, k, l), j > i, are capsule
    # k of finger i broadcast against capsule l of finger j. Static slices and broadcasts, not a
    # gather with the index table, whose gradient is a scatter-add: on a GPU that adds the
    # repeated indices' cotangents with atomics, in no fixed order

    def first(P):  # P (3, nf, 4) or radii (1, nf, 4)
        return [jnp.broadcast_to(P[:, i, None, :, None], (P.shape[0], nf - i - 1, 4, 4)).reshape(P.shape[0], -1)
                for i in range(nf - 1)]

    def second(P):
        return [jnp.broadcast_to(P[:, i + 1:, None, :], (P.shape[0], nf - i - 1, 4, 4)).reshape(P.shape[0], -1)
                for i in range(nf - 1)]

    shape = (3, nf, nf, 3)  # [:, i, j, k]: capsule MEDIAL + k of finger i vs the mount of finger j
    link = lambda P: jnp.broadcast_to(P[:, :, None, MEDIAL:], shape).reshape(3, -1)  # noqa: E731
    mount = lambda M: jnp.broadcast_to(M[:, None, :, None], shape).reshape(3, -1)  # noqa: E731
    d_pairs = _segments_segments_distance(
        jnp.concatenate(first(P0) + [link(P0)], 1),
        jnp.concatenate(first(P1) + [link(P1)], 1),
        jnp.concatenate(second(P0) + [mount(M0)], 1),
        jnp.concatenate(second(P1) + [mount(M1)], 1),
    )
    n_pairs = 8 * nf * (nf - 1)  # 16 per finger pair
    # (a one-finger hand has no pairs: an empty block keeps the concatenation defined)
    r_first, r_second = (jnp.concatenate(rows(radii[None]) + [radii[None, :0, 0]], 1)[0] for rows in (first, second))
    finger_finger = d_pairs[:n_pairs] - r_first - r_second
    link_mount = d_pairs[n_pairs:].reshape(nf, nf, 3) - radii[:, None, MEDIAL:] - r_mount
    return finger_finger, link_mount


def _clearances_core(hand: HandModel, obj, q: jax.Array, wrist: jax.Array) -> Clearances:
    if isinstance(hand, MJCFHand):  # a hand read from a file: graspjax.grasp.mjcf_clearance
        return _mjcf._clearances_mjcf_core(hand, obj, q, wrist)
    nf = hand.n_fingers
    caps = _hand_capsules_core(hand, q, wrist)
    radii, r_mount = caps.radii, caps.mount_radius
    P0, P1, M0, M1 = capsule_endpoints(caps)
    palm = palm_box(hand, wrist)
    palm_vs_object, palm_vs_box, palm_radius = _box_object_queries(palm, obj)

    # one search against the object: all four capsules of every finger, the mounts and the
    # palm's own queries
    starts, ends = [_flat(P0), M0], [_flat(P1), M1]
    if palm_vs_object is not None:
        starts.append(palm_vs_object[0])
        ends.append(palm_vs_object[1])
    d_object = _segments_object_distance(obj, jnp.concatenate(starts, 1), jnp.concatenate(ends, 1))
    d_caps = d_object[: 4 * nf].reshape(nf, 4) - radii
    link_object, tip_object = d_caps[:, :TIP], d_caps[:, TIP]
    mount_object = d_object[4 * nf : 5 * nf] - r_mount

    # one search against the palm box: medial, distal and tip capsules, and the palm's queries
    d_palm = _segments_object_distance(
        palm, jnp.concatenate([_beyond(P0), palm_vs_box[0]], 1), jnp.concatenate([_beyond(P1), palm_vs_box[1]], 1)
    )
    link_palm = d_palm[: 3 * nf].reshape(nf, 3) - radii[:, MEDIAL:]
    palm_object = jnp.min(d_palm[3 * nf :])
    if palm_vs_object is not None:
        palm_object = jnp.minimum(palm_object, jnp.min(d_object[5 * nf :]))
    palm_object = palm_object - palm_radius

    finger_finger, link_mount = self_pairs(caps, P0, P1, M0, M1)
    return Clearances(link_object, tip_object, mount_object, palm_object, finger_finger, link_palm, link_mount)


def _self_caps(hand: HandModel, q: jax.Array) -> HandCapsules:
    return _hand_capsules_core(hand, q, jnp.zeros((6,), q.dtype))  # self-clearances do not depend on the wrist


def _pair_margin(caps: HandCapsules) -> jax.Array:
    finger_finger, link_mount = self_pairs(caps, *capsule_endpoints(caps))
    return jnp.minimum(jnp.min(finger_finger), jnp.min(link_mount))


def _palm_margin(hand: HandModel, caps: HandCapsules) -> jax.Array:
    P0, P1, _, _ = capsule_endpoints(caps)
    d_palm = _segments_object_distance(palm_box(hand, jnp.zeros((6,), P0.dtype)), _beyond(P0), _beyond(P1))
    return jnp.min(d_palm.reshape(hand.n_fingers, 3) - caps.radii[:, MEDIAL:])


def _self_pair_margin_core(hand: HandModel, q: jax.Array) -> jax.Array:
    """min(``finger_finger``, ``link_mount``) of a posture (the wrist at the origin): the closed-form
    part of the hand's self-clearance, no object and no iterative search. For an MJCFHand:
    min(``finger_finger``) (graspjax.grasp.mjcf_clearance; its box pairs are a search)."""
    if isinstance(hand, MJCFHand):
        return _mjcf._self_pair_margin_mjcf_core(hand, q)
    return _pair_margin(_self_caps(hand, q))


def _link_palm_margin_core(hand: HandModel, q: jax.Array) -> jax.Array:
    """min(``link_palm``) of a posture (the wrist at the origin): the palm-box search alone."""
    if isinstance(hand, MJCFHand):
        return _mjcf._link_palm_margin_mjcf_core(hand, q)
    return _palm_margin(hand, _self_caps(hand, q))


def _self_clearance_core(hand: HandModel, q: jax.Array) -> jax.Array:
    if isinstance(hand, MJCFHand):
        return _mjcf._self_clearance_mjcf_core(hand, q)
    caps = _self_caps(hand, q)
    return jnp.minimum(_pair_margin(caps), _palm_margin(hand, caps))


@full_precision
def clearances(hand: HandModel, obj: AnalyticObject, q: jax.Array, wrist: jax.Array) -> Clearances:
    """Non-penetration clearances of a hand posture and an object (docs/model.md §5 "Caution").

    Args:
      hand: the hand model.
      obj: a Cylinder, Sphere, Box or Ellipsoid (not batched).
      q: (..., nq) actuated joint angles [rad].
      wrist: (..., 6) wrist pose (x, y, z, α, β, γ); leading axes broadcast with ``q``'s.
    Returns:
      :class:`Clearances` [m], >= 0 feasible. Differentiable in ``q``, ``wrist``, the hand's
      and the object's fields (exact first derivatives). For an
      :class:`~graspjax.model.mjcf_hand.MJCFHand` (a hand read from a file) the rows of
      :func:`graspjax.grasp.mjcf_clearance.clearances_mjcf`: every field 1-D per posture.
    """
    if isinstance(hand, MJCFHand):
        return _mjcf.clearances_mjcf(hand, obj, q, wrist)
    _objects._check_object(obj)
    q, wrist = _check_posture(hand, q, wrist)
    signature = "(n),(6)->(f,k),(f),(f),(),(p),(f,k),(f,g,k)"
    out = vectorize(lambda q_, w_: tuple(_clearances_core(hand, obj, q_, w_)), signature, q, wrist)
    return Clearances(*out)


def clearance_vector(c: Clearances) -> jax.Array:
    """The clearances the grasp optimizer enforces (>= 0), as one vector per posture.

    Order: ``link_object`` (3 nf), ``mount_object`` (nf), ``palm_object`` (1),
    ``finger_finger`` (P), ``link_palm`` (3 nf), ``link_mount`` (3 nf²) -- 271 entries for
    five fingers. ``tip_object`` is left out: at a contact it is 0 by construction. The same
    order for a file hand's rows (graspjax.grasp.mjcf_clearance; ``palm_object`` one per palm
    geom, no mount rows).

    Args:
      c: :class:`Clearances` with any batch axes.
    Returns:
      (..., m) [m].
    """
    batch = c.finger_finger.shape[:-1]  # (palm_object is (...) for the built-in hand, (..., n) for a file's)
    parts = [c.link_object, c.mount_object, c.palm_object, c.finger_finger, c.link_palm, c.link_mount]
    return jnp.concatenate([x.reshape(batch + (-1,)) for x in parts], axis=-1)


def min_clearance(c: Clearances) -> jax.Array:
    """The least entry of :func:`clearance_vector` (..., ); >= 0 means collision-free."""
    return jnp.min(clearance_vector(c), axis=-1)


@full_precision
def self_clearance(hand: HandModel, q: jax.Array) -> jax.Array:
    """The hand's least clearance from itself [m]: the minimum of ``finger_finger``, ``link_palm``
    and ``link_mount`` of :func:`clearances`, which depend neither on the object nor on the wrist.

    Cheaper than :func:`clearances` (no object search); >= 0 means no link of the posture touches
    another finger, the palm box or a mount.

    Args:
      hand: the hand model.
      q: (..., nq) actuated joint angles [rad].
    Returns:
      (...,) [m].
    """
    if isinstance(hand, MJCFHand):  # min(finger_finger, link_palm): graspjax.grasp.mjcf_clearance
        return _mjcf.self_clearance_mjcf(hand, q)
    if not isinstance(hand, HandModel):
        raise TypeError(f"hand: expected a HandModel, got {type(hand).__name__}")
    q = as_array("q", q, (hand.n_q,))
    return vectorize(lambda q_: _self_clearance_core(hand, q_), "(n)->()", q)
