"""Non-penetration clearances of a hand read from an MJCF file (:class:`~graspjax.model.mjcf_hand.MJCFHand`),
the counterpart of :mod:`graspjax.grasp.clearance` for the built-in DLR/HIT II (docs/model.md §5
"Caution"; docs/adding-a-hand.md, "Clearance rows for a file hand").

Geometry: the file's collision geoms, placed by the hand's forward kinematics
(:mod:`graspjax.model.mjcf_kinematics`, MuJoCo's ``geom_xpos``/``geom_xmat``): a capsule is the segment
p_world_geom ± size[1] ẑ_geom with radius size[0], a sphere the zero-length segment at its centre, a box
the solid box of half extents ``size`` in the frame T_world_geom. A **cylinder is treated as the capsule
of the same radius and half length** (its segment's rounded hull contains it), so its clearances are
conservative: never larger than the cylinder's, too small by at most its radius near the flat caps.

Rows (:class:`Clearances`, every field a 1-D array per posture; the row
order is :func:`clearance_rows_mjcf`'s, all decided host-side from the hand's static metadata):

  * ``link_object``: every finger geom (``geom_finger >= 0``) that is not a tip sphere, vs the object,
    in geom order;
  * ``tip_object`` (nf,): the fingertip ball vs the object, sd(p_world_tip) - ``fingertip_radius``: the
    tip sphere (``hand.tip_geom``) where the file has one, else the ball of that radius at the tip (a
    point for radius 0, or the end cap of the capsule ending at the tip);
  * ``palm_object``: every palm geom (``geom_finger == -1``: the wrist body and the bodies welded to it
    or shared by several fingers) vs the object, in geom order;
  * ``finger_finger``: the geom pairs of different fingers, by finger pair (i < j), then geom of finger
    i, then geom of finger j (for the DLR/HIT II file this is :data:`~graspjax.grasp.clearance.FINGER_PAIR_INDEX`);
  * ``link_palm``: finger geom vs palm geom, by finger geom, then palm geom;
  * ``mount_object``, ``link_mount``: empty, shape (0,) (a file's mounts are palm geoms).

Self pairs (``finger_finger``, ``link_palm``) are those of ``hand.geom_pairs``: the pairs MuJoCo's
collision pipeline would test with the wrist moving (contype/conaffinity, the weld-body and
parent-child filters, the file's ``<contact><exclude>``; read by the loader). Pairs of geoms of the
same finger and of two palm geoms are not rows.

Distances (the primitives of :mod:`graspjax.grasp.distances`, exact first derivatives by the envelope
theorem):
  * capsule/sphere vs object: the segment's least signed distance to the object minus the radius;
  * capsule/sphere vs capsule/sphere: the segments' distance minus both radii (closed form);
  * capsule/sphere vs box: the segment's least signed distance to the box minus the radius: exact
    when apart and for a sphere; for an overlapping capsule it is minus the depth of its deepest
    axis point minus the radius, <= 0 but not MuJoCo's penetration depth (never more negative);
  * box vs box: the least signed distance of the 12 edges of either box to the other (exact when
    apart, <= 0 when they overlap; :func:`~graspjax.grasp.distances.box_object_distance`);
  * box vs object: :func:`~graspjax.grasp.distances.box_object_distance` (exact when apart for
    spheres, boxes and ellipsoids; conservative for cylinders near the caps).

Conventions: SI units (m), world frame {N}, every clearance >= 0 feasible. Every function is pure and
jittable; the cores are for one posture, the public functions are batched over the leading axes of
``q`` and ``wrist`` (the hand and the object are not batched).
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from graspjax._validation import as_array, vectorize
from graspjax.grasp.distances import (
    _box,
    _box_edges,
    _box_object_queries,
    _segments_object_distance,
    _segments_segments_distance,
)
from graspjax.model import objects as _objects
from graspjax.model.kinematics import _mm, _mv
from graspjax.model.mjcf_hand import MJCFHand
from graspjax.model.mjcf_kinematics import _tree_core
from graspjax.model.objects import AnalyticObject
from graspjax.solvers.linalg import full_precision

__all__ = [
    "Clearances",
    "clearances_mjcf",
    "clearance_rows_mjcf",
    "self_pair_margin_mjcf",
    "link_palm_margin_mjcf",
    "self_clearance_mjcf",
]


class Clearances(NamedTuple):
    """Clearances of one posture [m]: distance minus radii, >= 0 feasible, negative = overlap.

    The built-in DLR/HIT II's rows (:func:`graspjax.grasp.clearance.clearances`; capsule order per
    finger as :data:`~graspjax.grasp.clearance.CAPSULE_NAMES`). Shapes for nf fingers (batch axes lead):

    ============= ============== ==================================================================
    field         shape          meaning
    ============= ============== ==================================================================
    link_object   (..., nf, 3)   proximal, medial, distal capsules vs the object. With the distal
                                 capsule ending at E - r_d û, distal >= 0 also says that the
                                 fingertip approaches the surface from outside.
    tip_object    (..., nf)      fingertip sphere vs the object: ≈ 0 at a contact, negative if it
                                 sinks in (diagnostic; not in ``clearance_vector``).
    mount_object  (..., nf)      mount capsules vs the object. For a finger whose base lies inside
                                 the palm box (no mount in the MJCF) the zero-length mount is the
                                 ball of radius ``link_radii[0]`` at the base, which the proximal
                                 capsule contains: its value is >= the proximal entry of
                                 ``link_object`` and never the binding constraint.
    palm_object   (...)          palm box vs the object (``box_object_distance``).
    finger_finger (..., P)       every capsule of finger i vs every capsule of finger j, i < j; the
                                 layout is ``FINGER_PAIR_INDEX`` (P = 160 for five fingers).
    link_palm     (..., nf, 3)   medial, distal and tip capsules vs the palm box (the proximal
                                 links sit on the palm: excluded, as in the MJCF).
    link_mount    (..., nf, nf, 3)  [i, j, k]: medial, distal, tip capsule k of finger i vs the
                                 mount capsule of finger j (the MJCF's palm-body contacts with the
                                 mounts; proximal links excluded as for the palm).
    ============= ============== ==================================================================

    A hand read from an MJCF file (:class:`~graspjax.model.mjcf_hand.MJCFHand`) has the same fields
    with other rows, each (..., n): its collision geoms, :func:`clearances_mjcf`.

    (Defined in this module, which :mod:`graspjax.grasp.clearance` imports and re-exports, so that
    both hands' rows share one type without an import cycle.)
    """

    link_object: jax.Array
    tip_object: jax.Array
    mount_object: jax.Array
    palm_object: jax.Array
    finger_finger: jax.Array
    link_palm: jax.Array
    link_mount: jax.Array


# Fields of Clearances a file hand fills, in the order the plan lays out its rows.
_FIELDS = ("link_object", "tip_object", "palm_object", "finger_finger", "link_palm")
_N_EDGES = 12  # edges of a box (graspjax.grasp.distances._box_edges)


# --- the static layout (host-side, from the hand's static metadata) ----------------------------


class _Layout(NamedTuple):
    """Geom indices of each field's rows (see the module docstring for the order)."""

    link: tuple[int, ...]
    palm: tuple[int, ...]
    finger_finger: tuple[tuple[int, int], ...]  # (geom of finger i, geom of finger j), i < j
    link_palm: tuple[tuple[int, int], ...]  # (finger geom, palm geom)


def _key(hand: MJCFHand):
    return (hand.geom_types, hand.geom_finger, hand.tip_geom, hand.geom_pairs, hand.n_fingers)


@functools.lru_cache(maxsize=64)
def _layout(key) -> _Layout:
    types, finger, tip_geom, pairs, _ = key
    tips = {g for g in tip_geom if g >= 0}
    link = tuple(g for g in range(len(types)) if finger[g] >= 0 and g not in tips)
    palm = tuple(g for g in range(len(types)) if finger[g] < 0)
    ff, lp = [], []
    for k, m in pairs:
        fk, fm = finger[k], finger[m]
        if fk >= 0 and fm >= 0 and fk != fm:
            ff.append((k, m) if fk < fm else (m, k))
        elif (fk >= 0) != (fm >= 0):
            lp.append((k, m) if fk >= 0 else (m, k))
    ff.sort(key=lambda p: (finger[p[0]], finger[p[1]], p[0], p[1]))
    lp.sort()
    return _Layout(link, palm, tuple(ff), tuple(lp))


class _Plan(NamedTuple):
    """Index arrays of one evaluation (all static numpy arrays).

    The segment table holds, as columns: every geom's segment (ng; a box's entry is unused), the tips
    (nf, zero length), the 12 edges of each box (in box order) and, with an object, the object's
    query segments against each box (``n_features`` per box, from ``_box_object_queries``). Three
    searches run over it: segment-segment pairs (``ss_a``, ``ss_b``), segments vs the object
    (``obj_cols``), segments vs each searched box (``box_geoms``, ``box_cols``, padded by repeating a
    column). A row is the least of its terms (indices into d = [d_ss, d_obj, d_box.ravel()]) minus
    the sum of its radii (indices into [geom radii, fingertip radii, object radius, 0]); rows with the
    same number of terms are evaluated together (``groups``), then put in field order (``order``).
    """

    ss_a: np.ndarray
    ss_b: np.ndarray
    obj_cols: np.ndarray
    box_geoms: np.ndarray
    box_cols: np.ndarray  # (n_searched_boxes, k_max)
    groups: tuple[tuple[np.ndarray, np.ndarray], ...]  # (terms (n, m), radii (n, 2))
    order: np.ndarray  # row r of the fields' concatenation is entry order[r] of the groups' one
    counts: tuple[int, ...]  # rows per field of _FIELDS (0 for the object fields without an object)


@functools.lru_cache(maxsize=64)
def _plan(key, with_object: bool, edges_vs_object: bool, n_features: int) -> _Plan:
    types, _, _, _, nf = key
    lay = _layout(key)
    ng = len(types)
    boxes = [g for g in range(ng) if types[g] == "box"]
    box_rank = {g: i for i, g in enumerate(boxes)}
    tip0, edge0 = ng, ng + nf
    feat0 = edge0 + _N_EDGES * len(boxes)
    r_tip0, r_obj, r_zero = ng, ng + nf, ng + nf + 1

    def edges(g):
        return [edge0 + _N_EDGES * box_rank[g] + e for e in range(_N_EDGES)]

    ss: list[tuple[int, int]] = []
    obj_cols: list[int] = []
    box_cols: dict[int, list[int]] = {g: [] for g in boxes}

    def on_object(col):
        obj_cols.append(col)
        return ("obj", len(obj_cols) - 1)

    def on_box(g, col):
        box_cols[g].append(col)
        return ("box", g, len(box_cols[g]) - 1)

    def geom_vs_object(g):
        if types[g] != "box":
            return [on_object(g)], [g]
        terms = [on_object(c) for c in edges(g)] if edges_vs_object else []
        terms += [on_box(g, feat0 + n_features * box_rank[g] + f) for f in range(n_features)]
        return terms, [r_obj]

    def pair(g, h):
        if types[g] != "box" and types[h] != "box":
            ss.append((g, h))
            return [("ss", len(ss) - 1)], [g, h]
        if types[g] == "box" and types[h] == "box":
            return [on_box(h, c) for c in edges(g)] + [on_box(g, c) for c in edges(h)], []
        seg, box = (g, h) if types[h] == "box" else (h, g)
        return [on_box(box, seg)], [seg]

    rows: list[tuple[list, list[int]]] = []
    counts = []
    if with_object:
        rows += [geom_vs_object(g) for g in lay.link]
        rows += [([on_object(tip0 + i)], [r_tip0 + i]) for i in range(nf)]
        rows += [geom_vs_object(g) for g in lay.palm]
        counts += [len(lay.link), nf, len(lay.palm)]
    else:
        counts += [0, 0, 0]
    rows += [pair(g, h) for g, h in lay.finger_finger]
    rows += [pair(g, h) for g, h in lay.link_palm]
    counts += [len(lay.finger_finger), len(lay.link_palm)]

    searched = [g for g in boxes if box_cols[g]]
    k_max = max((len(box_cols[g]) for g in searched), default=0)
    box_row = {g: i for i, g in enumerate(searched)}
    n_ss, n_obj = len(ss), len(obj_cols)

    def flat(term):
        if term[0] == "ss":
            return term[1]
        if term[0] == "obj":
            return n_ss + term[1]
        return n_ss + n_obj + box_row[term[1]] * k_max + term[2]

    by_size: dict[int, list[int]] = {}
    for r, (terms, _) in enumerate(rows):
        by_size.setdefault(len(terms), []).append(r)
    groups, placed = [], []
    for m in sorted(by_size):
        members = by_size[m]
        terms = np.asarray([[flat(t) for t in rows[r][0]] for r in members], dtype=np.int32).reshape(len(members), m)
        radii = np.asarray([(rows[r][1] + [r_zero, r_zero])[:2] for r in members], dtype=np.int32).reshape(-1, 2)
        groups.append((terms, radii))
        placed += members
    order = np.argsort(np.asarray(placed, dtype=np.int64)).astype(np.int32)
    cols = np.asarray([box_cols[g] + [box_cols[g][-1]] * (k_max - len(box_cols[g])) for g in searched], dtype=np.int32)
    return _Plan(
        ss_a=np.asarray([a for a, _ in ss], dtype=np.int32),
        ss_b=np.asarray([b for _, b in ss], dtype=np.int32),
        obj_cols=np.asarray(obj_cols, dtype=np.int32),
        box_geoms=np.asarray(searched, dtype=np.int32),
        box_cols=cols.reshape(len(searched), k_max),
        groups=tuple(groups),
        order=order,
        counts=tuple(counts),
    )


def clearance_rows_mjcf(hand: MJCFHand) -> Clearances:
    """What each row of :func:`clearances_mjcf` measures (host-side), as a :class:`Clearances` of tuples.

    ``link_object``, ``palm_object``: geom names; ``tip_object``: the tip sphere's geom name, or the
    tip's name where the finger has no tip sphere; ``finger_finger``, ``link_palm``: pairs of geom names
    (finger i's first, resp. the finger geom first); ``mount_object``, ``link_mount``: ().
    """
    _check_hand(hand)
    lay = _layout(_key(hand))
    name = hand.geom_names.__getitem__
    tips = tuple(name(g) if g >= 0 else t for g, t in zip(hand.tip_geom, hand.tip_names))
    return Clearances(
        link_object=tuple(map(name, lay.link)),
        tip_object=tips,
        mount_object=(),
        palm_object=tuple(map(name, lay.palm)),
        finger_finger=tuple((name(g), name(h)) for g, h in lay.finger_finger),
        link_palm=tuple((name(g), name(h)) for g, h in lay.link_palm),
        link_mount=(),
    )


# --- the cores ----------------------------------------------------------------------------------


def _geometry(hand: MJCFHand, q: jax.Array, wrist: jax.Array):
    """R_world_geom (ng, 3, 3), p_world_geom (ng, 3), p_world_tip (nf, 3): MuJoCo's geom_xmat,
    geom_xpos and site_xpos (mjcf_kinematics' geom_frames and tip_positions) from one FK pass."""
    Rs, ps = _tree_core(hand, q, wrist)[:2]
    gb, tb = np.asarray(hand.geom_body, dtype=np.int32), np.asarray(hand.tip_body, dtype=np.int32)
    R_world_geom = _mm(Rs[gb], hand.geom_R)
    p_world_geom = ps[gb] + _mv(Rs[gb], hand.geom_pos)
    p_world_tip = ps[tb] + _mv(Rs[tb], hand.tip_pos)
    return R_world_geom, p_world_geom, p_world_tip


def _rows_core(hand: MJCFHand, obj, q: jax.Array, wrist: jax.Array) -> tuple[jax.Array, ...]:
    """The rows of :data:`_FIELDS` for one posture; without an object (``obj`` None) only the self
    pairs (the object fields are then empty)."""
    key = _key(hand)
    types = hand.geom_types
    ng = len(types)
    boxes = [g for g in range(ng) if types[g] == "box"]
    R_world_geom, p_world_geom, p_world_tip = _geometry(hand, q, wrist)
    dt = p_world_geom.dtype
    size = hand.geom_size.astype(dt)
    is_segment = np.asarray([t != "box" for t in types])

    # the segment table: geom segments (a capsule's ± size[1] along its z, a cylinder's the same, a
    # sphere's of zero length), tips, box edges, the object's queries against each box
    half = jnp.where(jnp.asarray(is_segment), size[:, 1], 0.0)
    axis = R_world_geom[:, :, 2] * half[:, None]
    starts, ends = [(p_world_geom - axis).T, p_world_tip.T], [(p_world_geom + axis).T, p_world_tip.T]
    box_of = {g: _box(R_world_geom[g], p_world_geom[g], size[g]) for g in boxes}
    for g in boxes:
        a, b = _box_edges(box_of[g])
        starts.append(a)
        ends.append(b)
    edges_vs_object, n_features, r_object = False, 0, jnp.zeros((), dt)
    if obj is not None and boxes:
        for g in boxes:
            vs_object, vs_box, r_object = _box_object_queries(box_of[g], obj)
            starts.append(vs_box[0])
            ends.append(vs_box[1])
        edges_vs_object, n_features = vs_object is not None, int(vs_box[0].shape[1])
    plan = _plan(key, obj is not None, edges_vs_object, n_features)
    A, B = jnp.concatenate(starts, axis=1), jnp.concatenate(ends, axis=1)

    # the three searches
    d = []
    if plan.ss_a.size:
        a, b = plan.ss_a, plan.ss_b
        d.append(_segments_segments_distance(A[:, a], B[:, a], A[:, b], B[:, b]))
    if plan.obj_cols.size:
        d.append(_segments_object_distance(obj, A[:, plan.obj_cols], B[:, plan.obj_cols]))
    if plan.box_cols.size:
        bg, cols = plan.box_geoms, plan.box_cols

        def vs_box(R, p, he, a, b):
            return _segments_object_distance(_box(R, p, he), a, b)

        a, b = (jnp.moveaxis(X[:, cols], 0, 1) for X in (A, B))  # (n_boxes, 3, k_max)
        d.append(jax.vmap(vs_box)(R_world_geom[bg], p_world_geom[bg], size[bg], a, b).reshape(-1))
    d = jnp.concatenate(d) if d else jnp.zeros((0,), dt)

    # rows: the least of their terms minus their radii, put in field order
    r_geom = jnp.where(jnp.asarray(is_segment), size[:, 0], 0.0)
    radii = jnp.concatenate([r_geom, hand.fingertip_radius.astype(dt), r_object.astype(dt)[None], jnp.zeros((1,), dt)])
    values = [jnp.min(d[terms], axis=1) - radii[r].sum(axis=1) for terms, r in plan.groups]
    rows = jnp.concatenate(values)[plan.order] if values else jnp.zeros((0,), dt)
    bounds = np.cumsum((0,) + plan.counts)
    return tuple(rows[bounds[i] : bounds[i + 1]] for i in range(len(_FIELDS)))


def _clearances_mjcf_core(hand: MJCFHand, obj, q: jax.Array, wrist: jax.Array) -> Clearances:
    link_object, tip_object, palm_object, finger_finger, link_palm = _rows_core(hand, obj, q, wrist)
    empty = jnp.zeros((0,), link_object.dtype)
    return Clearances(link_object, tip_object, empty, palm_object, finger_finger, link_palm, empty)


def _least(x: jax.Array) -> jax.Array:
    return jnp.min(x) if x.size else jnp.asarray(jnp.inf, x.dtype)


def _self_rows(hand: MJCFHand, q: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(finger_finger, link_palm) of a posture with the wrist at the origin (they do not depend on it)."""
    rows = _rows_core(hand, None, q, jnp.zeros((6,), q.dtype))
    return rows[3], rows[4]


def _self_pair_margin_mjcf_core(hand: MJCFHand, q: jax.Array) -> jax.Array:
    """min(``finger_finger``) of a posture (+inf for a hand without such pairs)."""
    return _least(_self_rows(hand, q)[0])


def _link_palm_margin_mjcf_core(hand: MJCFHand, q: jax.Array) -> jax.Array:
    """min(``link_palm``) of a posture (+inf for a hand without such pairs)."""
    return _least(_self_rows(hand, q)[1])


def _self_clearance_mjcf_core(hand: MJCFHand, q: jax.Array) -> jax.Array:
    finger_finger, link_palm = _self_rows(hand, q)
    return jnp.minimum(_least(finger_finger), _least(link_palm))


# --- the public, batched functions --------------------------------------------------------------


def _check_hand(hand) -> None:
    if not isinstance(hand, MJCFHand):
        raise TypeError(f"hand: expected an MJCFHand (graspjax.model.mjcf_hand.hand_from_mjcf), got {type(hand).__name__}")


@full_precision
def clearances_mjcf(hand: MJCFHand, obj: AnalyticObject, q: jax.Array, wrist: jax.Array) -> Clearances:
    """Non-penetration clearances of a file hand's posture and an object (rows: the module docstring).

    Args:
      hand: the hand (:func:`graspjax.model.mjcf_hand.hand_from_mjcf`).
      obj: a Cylinder, Sphere, Box or Ellipsoid (not batched).
      q: (..., na) actuated joint positions [rad or m], the order of ``hand.actuated_joint_names``.
      wrist: (..., 6) wrist pose (x, y, z, α, β, γ), thesis eq. 2.1; leading axes broadcast with ``q``'s.
    Returns:
      :class:`Clearances` [m], >= 0 feasible, each field (..., n_field);
      ``mount_object`` and ``link_mount`` have n = 0. Differentiable in ``q``, ``wrist``, the hand's
      and the object's fields (exact first derivatives).
    """
    _check_hand(hand)
    _objects._check_object(obj)
    q, wrist = as_array("q", q, (hand.n_q,)), as_array("wrist", wrist, (6,))
    signature = "(n),(6)->(a),(f),(z),(p),(s),(l),(y)"
    out = vectorize(lambda q_, w_: tuple(_clearances_mjcf_core(hand, obj, q_, w_)), signature, q, wrist)
    return Clearances(*out)


def _batched_margin(core, hand, q):
    _check_hand(hand)
    q = as_array("q", q, (hand.n_q,))
    return vectorize(lambda q_: core(hand, q_), "(n)->()", q)


@full_precision
def self_pair_margin_mjcf(hand: MJCFHand, q: jax.Array) -> jax.Array:
    """The least ``finger_finger`` clearance of postures q (..., na) [m], (...,); the wrist is
    irrelevant (at the origin). +inf for a hand without pairs of different fingers."""
    return _batched_margin(_self_pair_margin_mjcf_core, hand, q)


@full_precision
def link_palm_margin_mjcf(hand: MJCFHand, q: jax.Array) -> jax.Array:
    """The least ``link_palm`` clearance of postures q (..., na) [m], (...,); +inf without such pairs."""
    return _batched_margin(_link_palm_margin_mjcf_core, hand, q)


@full_precision
def self_clearance_mjcf(hand: MJCFHand, q: jax.Array) -> jax.Array:
    """min(``finger_finger``, ``link_palm``) of postures q (..., na) [m], (...,): the hand's least
    clearance from itself, without the object search."""
    return _batched_margin(_self_clearance_mjcf_core, hand, q)
