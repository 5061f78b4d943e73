"""Batched MJX contact checks of grasps: the hand and the object in one MuJoCo MJX model.

Stage "checks" of the data flow (hand model → kinematics → … → grasp optimization → **checks**):
an analytic optimum counts as a grasp only when the real hand can make it (docs/model.md §5 "Caution").
:func:`make_hand_mjx` builds, host-side, one MJX model of the DLR/HIT II MJCF
(:func:`graspjax.hand_mjcf`, fingertip spheres required) with the object as an MJCF
primitive; :func:`check_contacts` sets a batch of postures (q, wrist) and runs MJX's own
forward kinematics and collision driver (``mjx.kinematics``, ``mjx.collision``) under
``jit`` + ``vmap``, and reduces MJX's contact distances to a :class:`ContactReport`.

Which geom pairs are checked (MuJoCo's own filtering, as in the simulation):
  * finger–finger: every geom of one finger against every geom of another, and within a finger
    the proximal link against the distal link and fingertip (parent/child bodies are filtered
    by MuJoCo, ``filterparent``);
  * finger–palm: the medial and distal links and fingertip of every finger against the palm
    box and the mount capsules (the proximal links sit on the palm: excluded in the MJCF);
  * hand–object: every hand geom against the object; fingertips separately (contact
    distance), every other geom (palm, mounts, links) as a penetration.

MJX 3.17 collision functions and what their ``Contact.dist`` means (read from
``mujoco/mjx/_src/collision_*.py``; closed-form pairs checked against C MuJoCo in
tests/test_mjx_check.py):
  * closed form (sphere–sphere, sphere–capsule, capsule–capsule): the signed distance at any
    separation, exact up to MJX's regularization of the closest-point parameters (it adds
    1e-6 m² to |ab|² and 1e-6 to 1 - cos²), which is second order in the distance: < 1e-7 m
    for the hand's geoms. ``margin`` plays no part in MJX's distance, only in which contacts
    become constraints.
  * convex (anything with a box: capsule–box, sphere–box, box–box): the penetration depth
    when the geoms overlap, and a placeholder (+1) otherwise: separation is not measured.
    Here separated convex pairs are reported as +inf; for a box object the fingertip
    distances come from *probe* spheres (radius r + ``probe_range``, centred at E, colliding
    only with the object), so that a gap up to ``probe_range`` is measured.
  * SDF (anything with a cylinder or an ellipsoid): 10 steps of gradient descent on the
    two shapes' signed distances (``collision_sdf._optim``) -- an approximation whose error
    is measured, not assumed (about 0.2 mm for a fingertip touching a cylinder, up to mm for
    separated links).
  * missing: MJX 3.17 has no function for box–cylinder and box–ellipsoid, i.e. the palm
    against a cylinder or an ellipsoid. :func:`make_hand_mjx` raises ``ValueError`` naming
    the pair (``unsupported="raise"``, the default) or, with ``unsupported="analytic"``,
    removes the pair from the MJX model and measures it with the optimizer's own
    :func:`graspjax.box_object_distance` (conservative for cylinders: the box against the
    capsule enclosing the cylinder); :attr:`HandMJX.analytic_pairs` lists such pairs and the
    report says so -- never a silent zero.

Geom margins: every geom of the check model gets ``margin = report_range / 2`` so that C
MuJoCo's ``mj_collision`` on the same model (the reference in the tests) reports every pair
closer than ``report_range``; this model is for checking only (the physics model of
:mod:`graspjax.verify.physics` has no margins).

Conventions: SI units (m); penetration depths are >= 0; distances are signed (negative =
overlap); ``q`` (..., 15) in docs/model.md §2 order, ``wrist`` (..., 6) = (x, y, z, α, β, γ).

The check model itself (its geoms, pruned pairs and device copy) is built by
:mod:`graspjax.verify.mjx_model`.

A hand read from an MJCF file (:class:`graspjax.model.mjcf_hand.MJCFHand`) is checked the same
way on a model of its file (:mod:`graspjax.verify.mjcf_file`): ``q`` (..., na) in
``hand.actuated_joint_names`` order sets every hand joint through its couplings; the pairs are
MuJoCo's filtering of the file's geoms (parent-child, the file's ``<exclude>``s) with every
collision geom made to collide; its boxes against a cylinder, ellipsoid or mesh are measured with
:func:`graspjax.box_object_distance` at their frames of :func:`graspjax.model.mjcf_kinematics.geom_frames`.
"""

from __future__ import annotations

import enum
import functools
import hashlib
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from graspjax._validation import is_concrete
from graspjax.grasp.distances import box_object_distance
from graspjax.io import trace_cache as _trace_cache
from graspjax.model import mjcf_kinematics
from graspjax.model.hand import HandModel
from graspjax.model.kinematics import rotation_xyz_fixed
from graspjax.model.mjcf_hand import MJCFHand
from graspjax.solvers.linalg import full_precision
from graspjax.status import StatusFlags
from graspjax.verify.mjx_model import (
    DEFAULT_REPORT_RANGE,
    HandMJX,
    _import_mjx,
    _object_fingerprint,
    _object_type,
    make_hand_mjx,
)

__all__ = ["ContactStatus", "ContactReport", "check_contacts", "MJXClearance", "mjx_clearance", "clearance_distances"]


class ContactStatus(StatusFlags):
    """Reasons a grasp fails :func:`check_contacts` (bit flags; 0 = passed)."""

    OK = 0
    FINGER_FINGER = 1
    FINGER_PALM = 2
    HAND_OBJECT = 4
    TIP_GAP = 8
    TIP_PENETRATION = 16
    NOT_FINITE = 32

    MESSAGES = enum.nonmember({
        "OK": "passed",
        "FINGER_FINGER": "two fingers (or a finger's proximal and distal links) overlap",
        "FINGER_PALM": "a finger overlaps the palm or a mount",
        "HAND_OBJECT": "a link, mount or the palm penetrates the object",
        "TIP_GAP": "a fingertip does not touch the surface (gap > tip_gap_tol)",
        "TIP_PENETRATION": "a fingertip sinks into the object by more than penetration_tol",
        "NOT_FINITE": "NaN/inf posture or distance",
    })


class ContactReport(NamedTuple):
    """MJX contact check of a batch of postures (leading axis: grasp; all [m]).

    =========================== ========= =================================================
    field                       shape     meaning
    =========================== ========= =================================================
    finger_finger_penetration   (B,)      deepest overlap of two fingers' geoms (>= 0)
    finger_palm_penetration     (B,)      deepest overlap of a finger with palm or mounts
    object_penetration          (B, G)    per non-fingertip hand geom (``HandMJX.body_geom_names``:
                                          palm, mounts, links), its depth inside the object
    tip_distance                (B, nf)   signed fingertip sphere–surface distance; +inf when
                                          farther than MJX measures (convex pairs: > probe_range)
    pair_distance               (B, P)    every checked geom pair (``HandMJX.pair_names``): the
                                          least signed distance of its contacts; +inf for a
                                          separated convex pair (not measured)
    passed                      (B,)      bool: status == 0
    status                      (B,)      :class:`ContactStatus` bit flags
    =========================== ========= =================================================
    """

    finger_finger_penetration: jax.Array
    finger_palm_penetration: jax.Array
    object_penetration: jax.Array
    tip_distance: jax.Array
    pair_distance: jax.Array
    passed: jax.Array
    status: jax.Array


# --- host-side set-up ---------------------------------------------------------------------------


# --- the jitted check ---------------------------------------------------------------------------


def _qpos(hm: HandMJX, q: jax.Array, wrist: jax.Array) -> jax.Array:
    t = hm._tables
    qpos = jnp.asarray(hm.model.qpos0, q.dtype)
    qpos = qpos.at[t["wrist_adr"]].set(wrist[t["wrist_src"]])
    if "joint_matrix" in t:  # a hand from an MJCF file: every joint, couplings applied
        hand_qpos = jnp.asarray(t["joint_offset"], q.dtype) + jnp.asarray(t["joint_matrix"], q.dtype) @ q
        return qpos.at[t["joint_adr"]].set(hand_qpos)
    return qpos.at[t["finger_adr"]].set(q[t["finger_src"]])


def _segment_min(values: jax.Array, segment_ids: np.ndarray, n: int) -> jax.Array:
    return jax.ops.segment_min(values, jnp.asarray(segment_ids), num_segments=n)


def _distances(hm: HandMJX, mjx_model, data0, obj, q: jax.Array, wrist: jax.Array, *, separated_convex):
    """MJX's kinematics and collision for one posture: (distance per checked pair (P,), with
    separated convex pairs set to ``separated_convex``; distance of every non-fingertip hand
    geom to the object (G,), the palm analytic where MJX lacks the pair; MJX's contacts)."""
    mjx = _import_mjx()
    t = hm._tables
    with jax.numpy_rank_promotion("allow"):  # MJX's own code relies on rank promotion (see _compiled)
        d = mjx.kinematics(mjx_model, data0.replace(qpos=_qpos(hm, q, wrist)))
        d = mjx.collision(mjx_model, d)
    contact = d._impl.contact
    pair_dist = _segment_min(contact.dist, t["slot_pair"], t["n_pairs"])
    pair_dist = jnp.where(jnp.asarray(t["convex"]) & (pair_dist > 0), separated_convex, pair_dist)
    body = pair_dist[np.maximum(t["body_pair"], 0)]
    if t["palm_analytic"] >= 0:
        R_world_wrist = rotation_xyz_fixed(wrist[3:])
        p_world_palm = wrist[:3] + R_world_wrist @ hm.hand.palm_center
        body = body.at[t["palm_analytic"]].set(box_object_distance((R_world_wrist, p_world_palm),
                                                                   hm.hand.palm_half_extents, obj))
    if t.get("analytic_geoms"):  # a file hand's boxes against a cylinder, ellipsoid or mesh
        rows, geoms = (np.asarray(x) for x in zip(*t["analytic_geoms"]))
        T_world_geom = mjcf_kinematics.geom_frames(hm.hand, q, wrist)[geoms]
        half = jnp.asarray(hm.hand.geom_size)[geoms]
        body = body.at[rows].set(box_object_distance((T_world_geom[:, :3, :3], T_world_geom[:, :3, 3]), half, obj))
    return pair_dist, body, contact


def _check_one(hm: HandMJX, data0, mjx_model, obj, q: jax.Array, wrist: jax.Array):
    t = hm._tables
    # convex pairs: only an overlap is measured; separated ones read +inf (not measured)
    pair_dist, body_dist, contact = _distances(hm, mjx_model, data0, obj, q, wrist, separated_convex=jnp.inf)

    def deepest(mask):
        return jnp.max(jnp.where(jnp.asarray(mask), jnp.maximum(-pair_dist, 0.0), 0.0))

    ff = deepest(t["finger_finger"])
    fp = deepest(t["finger_palm"])
    body = jnp.maximum(-body_dist, 0.0)
    tip = pair_dist[t["tip_pair"]] + t["probe_offset"]
    tol, gap_tol = hm.penetration_tol, hm.tip_gap_tol
    status = jnp.where(ff > tol, int(ContactStatus.FINGER_FINGER), 0)
    status |= jnp.where(fp > tol, int(ContactStatus.FINGER_PALM), 0)
    status |= jnp.where(jnp.max(body) > tol, int(ContactStatus.HAND_OBJECT), 0)
    status |= jnp.where(jnp.any(tip > gap_tol), int(ContactStatus.TIP_GAP), 0)
    status |= jnp.where(jnp.any(tip < -tol), int(ContactStatus.TIP_PENETRATION), 0)
    finite = jnp.all(jnp.isfinite(q)) & jnp.all(jnp.isfinite(wrist)) & ~jnp.any(jnp.isnan(contact.dist))
    status |= jnp.where(finite, 0, int(ContactStatus.NOT_FINITE))
    return ContactReport(ff, fp, body, tip, pair_dist, status == 0, status.astype(jnp.int32))


class MJXClearance:
    """A :class:`HandMJX` and its zero ``mjx.Data`` as a *static* part of a grasp problem
    (``problem.clearance = "mjx"``): hashed and compared by identity, so that a jitted solver
    closes over the MJX model as constants. Build with :func:`mjx_clearance`."""

    def __init__(self, hand_mjx: HandMJX, data0):
        self.hand_mjx, self.data0 = hand_mjx, data0

    def __hash__(self):
        return id(self)

    def __eq__(self, other):
        return self is other

    @property
    def n_rows(self) -> int:
        t = self.hand_mjx._tables
        return int(np.count_nonzero(t["finger_finger"] | t["finger_palm"]) + len(t["body_pair"]))


def mjx_clearance(hand: HandModel | MJCFHand, obj, *, report_range: float = DEFAULT_REPORT_RANGE) -> MJXClearance:
    """Host-side set-up of MJX's distances as the optimizer's non-penetration constraints.

    The palm–object pair that MJX 3.17 lacks for cylinders and ellipsoids is measured with
    :func:`graspjax.box_object_distance` (as in the check, ``unsupported="analytic"``); for a hand
    from an MJCF file every box of the hand against such an object.
    """
    mjx = _import_mjx()
    hm = make_hand_mjx(hand, obj, unsupported="analytic", report_range=report_range)
    return MJXClearance(hm, mjx.make_data(hm.mjx_model))


@functools.partial(jax.custom_jvp, nondiff_argnums=(0,))
def clearance_distances(mc: MJXClearance, obj, q: jax.Array, wrist: jax.Array) -> jax.Array:
    """MJX's signed distances [m] of every checked non-fingertip pair, for one posture.

    Rows: the finger–finger and finger–palm pairs (in :attr:`HandMJX.pair_names` order), then
    every non-fingertip hand geom against the object (:attr:`HandMJX.body_geom_names` order).
    What the rows mean is what MJX's ``Contact.dist`` means (module docstring): exact for
    closed-form pairs, an approximation for SDF pairs (anything with a cylinder or an
    ellipsoid), and for convex pairs (boxes) the overlap only -- a separated convex pair reads
    ``report_range``, with zero derivative. Differentiable JAX (``mjx.kinematics`` and
    ``mjx.collision``); used as constraints ``distance >= 0``. Derivatives with respect to q
    and wrist are forward-mode (a JVP rule with the 21-column Jacobian; reverse mode through
    MJX's collision functions gave NaN gradients here); none with respect to the object.
    """
    return _clearance_distances(mc, obj, q, wrist)


@clearance_distances.defjvp
def _clearance_distances_jvp(mc, primals, tangents):
    obj, q, wrist = primals
    _, dq, dwrist = tangents
    d = _clearance_distances(mc, obj, q, wrist)
    J_q, J_wrist = jax.jacfwd(lambda q_, w_: _clearance_distances(mc, obj, q_, w_), argnums=(0, 1))(q, wrist)
    return d, J_q @ dq + J_wrist @ dwrist


def _clearance_distances(mc: MJXClearance, obj, q: jax.Array, wrist: jax.Array) -> jax.Array:
    hm = mc.hand_mjx
    t = hm._tables
    pair_dist, body, _ = _distances(hm, hm.mjx_model, mc.data0, obj, q, wrist, separated_convex=hm.report_range)
    hand_pairs = np.flatnonzero(t["finger_finger"] | t["finger_palm"])
    return jnp.concatenate([pair_dist[hand_pairs], body])


@full_precision
def _check_batch(hm: HandMJX, mjx_model, data0, obj, q, wrist) -> ContactReport:
    """The traced batch check: full-precision products (float32 on a GPU would otherwise get
    TensorFloat-32 distances, ~1e-3 relative)."""
    return jax.vmap(lambda a, b: _check_one(hm, data0, mjx_model, obj, a, b))(q, wrist)


def _exported_check(hm: HandMJX, data0, obj, q, wrist):
    """(the check's traced program from the trace cache (graspjax.io.trace_cache) or None when the
    cache is off, the flat argument list it takes)."""
    run = functools.partial(_check_batch, hm)
    leaves, treedef = jax.tree.flatten((hm.mjx_model, data0, obj))

    def flat_run(leaves_, q_, wrist_):
        return tuple(run(*jax.tree.unflatten(treedef, leaves_), q_, wrist_))

    hand_digest = hashlib.sha256(b"".join(np.asarray(x).tobytes() for x in jax.tree.leaves(hm.hand))).hexdigest()
    fields = {"xml": hm.xml, "hand": hand_digest, "object_type": hm.object_type, "analytic_pairs": hm.analytic_pairs,
              "report_range": hm.report_range, "penetration_tol": hm.penetration_tol,
              "tip_gap_tol": hm.tip_gap_tol, "probes": hm.probes, "pair_names": hm.pair_names}
    # MJX's own code relies on NumPy rank promotion (e.g. box vertices (8, 3) x size (3,)):
    # allow it while tracing even where the caller's strict mode raises
    exp = _trace_cache.exported("mjx_check", flat_run, (leaves, q, wrist), fields,
                                trace_context=lambda: jax.numpy_rank_promotion("allow"))
    return exp, leaves


# XLA's CPU backend optimizations off (make_hand_mjx(fast_compile=True)): about 40 % less compile
# time for about twice the run time
FAST_COMPILE_OPTIONS = {"xla_backend_optimization_level": 0, "xla_llvm_disable_expensive_passes": True}


def _compiled(hm: HandMJX, obj, q, wrist):
    mjx = _import_mjx()

    key = (q.shape, str(q.dtype))
    if key not in hm._compiled:
        data0 = mjx.make_data(hm.mjx_model)
        options = FAST_COMPILE_OPTIONS if hm.fast_compile else None
        exp, leaves = _exported_check(hm, data0, obj, q, wrist)
        if exp is None:
            with jax.numpy_rank_promotion("allow"):
                lowered = jax.jit(functools.partial(_check_batch, hm)).lower(hm.mjx_model, data0, obj, q, wrist)
            hm._compiled[key] = (lowered.compile(compiler_options=options), data0)
        else:  # the traced program from the trace cache: no MJX tracing in this process
            flat = jax.jit(exp.call).lower(leaves, q, wrist).compile(compiler_options=options)

            def compiled_from_export(mjx_model, data0_, obj_, q_, wrist_):
                return ContactReport(*flat(jax.tree.leaves((mjx_model, data0_, obj_)), q_, wrist_))

            hm._compiled[key] = (compiled_from_export, data0)
    compiled, data0 = hm._compiled[key]
    return compiled(hm.mjx_model, data0, obj, q, wrist)


def check_contacts(hand_mjx: HandMJX, obj, q, wrist) -> ContactReport:
    """MJX contact check of a batch of grasps (module docstring; docs/model.md §5 "Caution").

    Args:
      hand_mjx: from :func:`make_hand_mjx` (the hand and this object).
      obj: the object the model was built with (checked host-side; a different size or pose
        raises -- rebuild the model); also used for pairs in ``hand_mjx.analytic_pairs``.
      q: (B, 15) or (15,) joint angles [rad]; wrist: (B, 6) or (6,) wrist poses.
    Returns:
      :class:`ContactReport` (batch axis B; none for unbatched input). Jitted + vmapped; the
      compilation is cached in ``hand_mjx`` per batch shape and dtype.
    Raises:
      ValueError naming the argument for wrong shapes, NaN/inf in concrete input, or an object
      that differs from the model's.
    """
    if not isinstance(hand_mjx, HandMJX):
        raise TypeError(f"hand_mjx: expected a HandMJX (make_hand_mjx), got {type(hand_mjx).__name__}")
    if _object_type(obj) != hand_mjx.object_type:
        raise ValueError(f"obj: a {_object_type(obj)}, but hand_mjx was built for a {hand_mjx.object_type}")
    for k, v in _object_fingerprint(obj).items():
        if not np.allclose(v, hand_mjx.object_fields[k], rtol=0.0, atol=1e-12):
            raise ValueError(f"obj.{k}: differs from the object hand_mjx was built with; rebuild it with make_hand_mjx")
    nq = hand_mjx.hand.n_q
    arrays = {}
    for name, x, n in (("q", q, nq), ("wrist", wrist, 6)):
        if is_concrete(x):
            x = np.asarray(x)
            if not np.issubdtype(x.dtype, np.floating) and not np.issubdtype(x.dtype, np.integer):
                raise ValueError(f"{name}: expected a real array, got dtype {x.dtype}")
            if not np.all(np.isfinite(x)):
                raise ValueError(f"{name}: contains NaN or inf")
        if x.ndim not in (1, 2) or x.shape[-1] != n:
            raise ValueError(f"{name}: expected shape ({n},) or (B, {n}), got {tuple(x.shape)}")
        arrays[name] = x
    q, wrist = arrays["q"], arrays["wrist"]
    if q.ndim != wrist.ndim or (q.ndim == 2 and q.shape[0] != wrist.shape[0]):
        raise ValueError(f"q, wrist: batch shapes differ ({tuple(q.shape)} vs {tuple(wrist.shape)})")
    dtype = jnp.zeros(()).dtype
    single = q.ndim == 1
    qb = jnp.asarray(q, dtype).reshape(-1, nq)
    wb = jnp.asarray(wrist, dtype).reshape(-1, 6)
    report = _compiled(hand_mjx, obj, qb, wb)
    if single:
        report = jax.tree.map(lambda a: a[0], report)
    return report
