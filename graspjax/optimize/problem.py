"""The grasp-optimization problem: :class:`GraspProblem` (a pytree), :func:`build_problem` from a
validated configuration, the per-formulation size and bounds of the decision vector x, and the
constants of the constraint scaling (lengths in ``LENGTH_SCALE`` = 1 cm, forces in N).
"""

from __future__ import annotations

import dataclasses
import functools
import pathlib
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from graspjax._pytree import pytree_dataclass
from graspjax.grasp.metrics import log_manipulability
from graspjax.io.config import SweepConfig
from graspjax.model.hand import HandModel, dlr_hit2
from graspjax.model.kinematics import (
    hand_jacobian,
)
from graspjax.model.meshes import mesh
from graspjax.model.mjcf_hand import MJCFHand, hand_from_mjcf
from graspjax.model.objects import (
    Cylinder,
    box,
    cylinder,
    ellipsoid,
    push_wrenches,
    sphere,
    weight_wrench,
)
from graspjax.model.synergies import load_synergies
from graspjax.verify.mjx_check import mjx_clearance

LENGTH_SCALE = 0.01  # [m] constraint scaling of lengths

COMPONENTS = ("F", "inv_M", "C", "F_push")  # objective terms: F, M_ref / M, C, worst-push F (unweighted)

_CONE_SMOOTHING = 1e-8  # [N]

_NEIGHBOURS = ((1, 2), (2, 3), (3, 4))  # index-middle, middle-ring, ring-pinky along wrist +y (the DLR/HIT II)

RIM_MARGIN = 1e-3  # [m] lateral contacts stay this far (plus the fingertip radius) from a cylinder's rims
# [m] on a mesh, every reported contact lies within this of the triangles (exact, trimesh; the sweep's
# check, graspjax.optimize.sweep.exact_mesh_contacts, docs/meshes.md)
MESH_CONTACT_TOL = 1e-4

SYNERGY_TASK_EPS = 1e-8  # regularization of H Hᵀ for the synergistic hand's task index (rank ns < 6)


@pytree_dataclass
@dataclasses.dataclass(frozen=True)


class GraspProblem:
    """One grasp-optimization problem (a pytree: arrays are leaves, the structure is static).

    Build it with :func:`build_problem`. Array fields may be traced and differentiated.
    """

    hand: HandModel | MJCFHand  # the built-in DLR/HIT II or a hand from an MJCF file
    obj: object
    mu: jax.Array  # ()
    w_ext: jax.Array  # (6,) the weight (m g, 0) at the centre of mass
    weights: jax.Array  # (4,) wF, wM, wC, wD
    log_m_ref: jax.Array  # () log M_ref (manipulability normalization)
    finger_gap: jax.Array  # () [m]
    task: tuple  # (force dirs (l,6), weights (l,), signs (l,), velocity dirs (v,6), weights, signs)
    W: jax.Array  # (ns, nq) synergy matrix (rows orthonormal), zeros(0, nq) if unused
    q_mean: jax.Array  # (nq,) mean posture of the synergies
    stiffness: jax.Array  # () k [N/m]
    # (K, 6) disturbance wrenches the grasp must also resist, each with its own forces (K = 0: none)
    disturbances: jax.Array = None
    # (6, 6) the physics test's pushes m a u_k, u_k = ±x, ±y, ±z, a = [physics] force_accel: whether the
    # grasp's contacts can resist each is reported per restart (docs/checks-and-physics.md), not constrained
    test_pushes: jax.Array = None
    face_margin: jax.Array = None  # () [m] box contacts stay this far inside a face (see face_contacts)
    formulation: str = dataclasses.field(metadata=dict(static=True), default="joint")
    # on a box: every fingertip's contact inside a face, face_margin from its edges (False: edge and
    # corner contacts allowed, [constraints] edge_contacts = true)
    face_contacts: bool = dataclasses.field(metadata=dict(static=True), default=True)
    non_penetration: bool = dataclasses.field(metadata=dict(static=True), default=True)
    use_jacobian: bool = dataclasses.field(metadata=dict(static=True), default=False)
    use_task: bool = dataclasses.field(metadata=dict(static=True), default=False)
    # problem.clearance = "mjx": MJX's distances as the non-penetration rows (static, by identity)
    mjx_clearance: object = dataclasses.field(metadata=dict(static=True), default=None)
    # the finger succession (eqs. 4.7, 4.14): neighbouring pairs (i, j) of the row along the wrist's
    # +y (contact i at least finger_gap beyond j) and the thumb's index (-1: none; its contact at
    # least finger_gap from every other); the DLR/HIT II's by default, () and -1 drop the rows
    neighbours: tuple = dataclasses.field(metadata=dict(static=True), default=_NEIGHBOURS)
    thumb: int = dataclasses.field(metadata=dict(static=True), default=0)

    @property
    def n_base(self) -> int:
        """Length of the formulation's own x (the table above), before the disturbance block."""
        nc, nq = self.hand.n_fingers, self.hand.n_q
        ns = self.W.shape[0]
        return {"surface": 3 * nc + 2 * nc + 6, "joint": 3 * nc + nq + 6, "synergy": 2 * ns + 6,
                "bilevel": 2 * nc + 6}[self.formulation]

    @property
    def n_disturbances(self) -> int:
        return 0 if self.disturbances is None else int(self.disturbances.shape[0])

    @property
    def n_force_params(self) -> int:
        """Force parameters per disturbance: λ (3 nc) or δσ (ns)."""
        return self.W.shape[0] if self.formulation == "synergy" else 3 * self.hand.n_fingers

    @property
    def n_x(self) -> int:
        k = self.n_disturbances
        return self.n_base + (k * self.n_force_params + 1 if k else 0)


class GraspEvaluation(NamedTuple):
    """A grasp and its terms at one decision vector (no batch axes)."""

    q: jax.Array  # (nq,)
    wrist: jax.Array  # (6,)
    p_world_tip: jax.Array  # (nc, 3) fingertip (sphere centre) E_i
    p_world_contact: jax.Array  # (nc, 3)
    R_world_contact: jax.Array  # (nc, 3, 3)
    f: jax.Array  # (nc, 3) contact-frame forces (fn, ft, fo)
    components: jax.Array  # (4,) F, M_ref/M, C, F_push (see COMPONENTS)
    objective: jax.Array  # ()
    h: jax.Array  # equality constraints (scaled)
    g: jax.Array  # inequality constraints g <= 0 (scaled)


def _obj_from_config(cfg: SweepConfig, dtype):
    o = cfg.object
    kw = dict(position=o.position, orientation=o.orientation, mass=o.mass, dtype=dtype)
    if o.type == "cylinder":
        return cylinder(o.radius, o.height, **kw)
    if o.type == "sphere":
        return sphere(o.radius, **kw)
    if o.type == "box":
        return box(o.half_extents, **kw)
    if o.type == "mesh":  # docs/meshes.md; the grid is cached on disk by the file's hash
        if o.density > 0:
            kw = dict(kw, mass=None, density=o.density)
        return mesh(o.file, scale=o.scale, resolution=o.resolution, collision=o.collision, **kw)
    return ellipsoid(o.semi_axes, **kw)


@jax.jit
def reference_log_manipulability(hand: HandModel) -> jax.Array:
    """log M at the middle of the joint range (wrist at the origin): the M_ref of z's wM term.

    For the square hard-finger J (15 x 15) M = |det J| does not depend on the contact frames.
    Jitted: run op by op it cost every first :func:`build_problem` of a process about 3 s of
    eager dispatch (2-core CPU), more than compiling it.
    """
    q = 0.5 * (hand.q_min + hand.q_max)
    R = jnp.broadcast_to(jnp.eye(3, dtype=q.dtype), (hand.n_fingers, 3, 3))
    return log_manipulability(hand_jacobian(hand, q, jnp.zeros(6, q.dtype), R))


def build_problem(cfg: SweepConfig, *, dtype=None, synergies=None) -> GraspProblem:
    """The :class:`GraspProblem` of a validated configuration (host-side).

    Args:
      cfg: a :class:`graspjax.io.config.SweepConfig`.
      dtype: float dtype (default: float64 if x64 is enabled, else float32).
      synergies: optional (W (ns, nq), q_mean (nq,)) overriding ``cfg.hand.synergies``.
    """
    dtype = jnp.zeros(()).dtype if dtype is None else dtype
    hand = hand_from_config(cfg, dtype)
    neighbours, thumb = finger_succession(cfg, hand)
    obj = _obj_from_config(cfg, dtype)
    t = cfg.task

    def dirs(d):
        return jnp.asarray(np.asarray(d, dtype=np.float64).reshape(-1, 6), dtype)

    task = (dirs(t.force_directions), jnp.asarray(t.force_weights, dtype).reshape(-1),
            jnp.asarray(t.force_signs, dtype).reshape(-1), dirs(t.velocity_directions),
            jnp.asarray(t.velocity_weights, dtype).reshape(-1), jnp.asarray(t.velocity_signs, dtype).reshape(-1))
    if cfg.problem.formulation == "synergy":
        if synergies is None:
            synergies = load_synergies(cfg.hand.synergies, cfg.hand.n_synergies, hand.n_q)
        W, q_mean = (jnp.asarray(a, dtype) for a in synergies)
    else:
        W, q_mean = jnp.zeros((0, hand.n_q), dtype), jnp.asarray(0.5 * (np.asarray(hand.q_min) + np.asarray(hand.q_max)), dtype)
    return GraspProblem(
        hand=hand,
        obj=obj,
        mu=jnp.asarray(cfg.contact.mu, dtype),
        w_ext=weight_wrench(obj, jnp.asarray(cfg.contact.gravity, dtype)),
        weights=jnp.asarray([cfg.objective.force, cfg.objective.manipulability, cfg.objective.task,
                             cfg.objective.disturbance], dtype),
        log_m_ref=reference_log_manipulability(hand),
        finger_gap=jnp.asarray(cfg.constraints.finger_gap, dtype),
        face_margin=jnp.asarray(cfg.constraints.face_margin, dtype),
        face_contacts=not cfg.constraints.edge_contacts,
        task=task,
        W=W,
        q_mean=q_mean,
        stiffness=jnp.asarray(cfg.hand.stiffness, dtype),
        disturbances=push_wrenches(obj, cfg.objective.disturbance_accel) if cfg.objective.disturbance > 0
        else jnp.zeros((0, 6), dtype),
        test_pushes=push_wrenches(obj, cfg.physics.force_accel),
        formulation=cfg.problem.formulation,
        non_penetration=cfg.problem.non_penetration,
        use_jacobian=cfg.objective.manipulability > 0 or cfg.objective.task > 0,
        use_task=cfg.objective.task > 0,
        mjx_clearance=_mjx_clearance(cfg, hand, obj),
        neighbours=neighbours,
        thumb=thumb,
    )


def hand_from_config(cfg: SweepConfig, dtype=None):
    """The configuration's hand: the built-in DLR/HIT II, or ``[hand] mjcf``'s file
    (:func:`graspjax.model.mjcf_hand.hand_from_mjcf`, cached per file content and options)."""
    dtype = jnp.zeros(()).dtype if dtype is None else dtype
    if not cfg.hand.mjcf:
        return dlr_hit2(cfg.hand.fingertip_radius, dtype=dtype)
    path = pathlib.Path(cfg.hand.mjcf)
    return _file_hand(str(path), path.stat().st_mtime_ns, cfg.hand.tip_sites, cfg.hand.wrist_body, jnp.dtype(dtype).name)


@functools.lru_cache(maxsize=16)
def _file_hand(path: str, mtime_ns: int, tip_sites: tuple, wrist_body: str, dtype: str) -> MJCFHand:
    return hand_from_mjcf(path, tip_sites=tip_sites or None, wrist_body=wrist_body or None, dtype=jnp.dtype(dtype))


def tip_spheres(cfg: SweepConfig) -> bool:
    """Whether the configuration's fingertips are spheres, which the MJX contact check needs (a point
    fingertip cannot touch the object without its link entering it). A file hand's radii come from
    its tip geoms; ``fingertip_radius = 0`` (as ``--thesis-constraints`` sets) marks the thesis'
    reproduction for either hand, whose contact check is skipped."""
    if cfg.hand.fingertip_radius <= 0:
        return False
    return not cfg.hand.mjcf or float(np.min(np.asarray(hand_from_config(cfg).fingertip_radius))) > 0


def finger_columns(hand) -> list[tuple[str, list[int]]]:
    """(finger name, the indices into q of its actuated joints) per finger, for tables: the built-in
    hand's three per finger, a file hand's actuated joints on each finger's chain (host-side)."""
    if isinstance(hand, MJCFHand):
        names = hand.actuated_joint_names
        return [(f, [names.index(j) for j in joints if j in names]) for f, joints in zip(hand.finger_names, hand.finger_joints)]
    return [(f, [3 * i, 3 * i + 1, 3 * i + 2]) for i, f in enumerate(hand.finger_names)]


def finger_succession(cfg: SweepConfig, hand) -> tuple[tuple, int]:
    """(neighbours, thumb) of the finger succession rows for the configuration's hand
    (``[hand] finger_row``, ``thumb``, ``finger_order``; defaults in graspjax.io.config.HandConfig)."""
    if not cfg.hand.finger_order:
        return (), -1
    names = list(hand.finger_names)
    if cfg.hand.thumb:
        thumb = cfg.hand.thumb
    else:
        thumb = next((t for t in ("thumb", "th") if t in names), "")
    row = list(cfg.hand.finger_row) or [n for n in names if n != thumb]
    idx = [names.index(n) for n in row]
    return tuple(zip(idx[:-1], idx[1:])), (names.index(thumb) if thumb else -1)


def _mjx_clearance(cfg: SweepConfig, hand, obj):
    if not (cfg.problem.non_penetration and cfg.problem.clearance == "mjx"):
        return None

    return mjx_clearance(hand, obj, report_range=cfg.contact_check.report_range)


def variable_bounds_and_scale(prob: GraspProblem):
    """(lower, upper, scale) of x: joint limits on q for "joint", unbounded otherwise.

    The disturbance block (λ_k or δσ_k per push, then t) is unbounded, scaled like λ or δσ.
    """
    lo, hi, scale = _base_bounds_and_scale(prob)
    k = prob.n_disturbances
    if not k:
        return lo, hi, scale
    dtype = scale.dtype
    m = prob.n_force_params
    s_lam = 1e-4 if prob.formulation == "synergy" else 1.0
    extra = jnp.concatenate([jnp.full((k * m,), s_lam, dtype), jnp.ones((1,), dtype)])
    inf = jnp.full(extra.shape, jnp.inf, dtype)
    return jnp.concatenate([lo, -inf]), jnp.concatenate([hi, inf]), jnp.concatenate([scale, extra])


def _base_bounds_and_scale(prob: GraspProblem):
    hand = prob.hand
    nc, nq = hand.n_fingers, hand.n_q
    dtype = prob.mu.dtype
    inf = jnp.inf
    wrist_scale = jnp.asarray([0.05, 0.05, 0.05, 1.0, 1.0, 1.0], dtype)
    if prob.formulation in ("surface", "bilevel"):
        first = 0.05 if isinstance(prob.obj, Cylinder) else 1.0
        coord_scale = jnp.concatenate([jnp.full((nc,), first, dtype), jnp.ones((nc,), dtype)])
        scale = jnp.concatenate([jnp.ones((3 * nc,), dtype), coord_scale, wrist_scale]) if prob.formulation == "surface" \
            else jnp.concatenate([coord_scale, wrist_scale])
        n = scale.shape[0]
        return jnp.full((n,), -inf, dtype), jnp.full((n,), inf, dtype), scale
    if prob.formulation == "joint":
        lo = jnp.concatenate([jnp.full((3 * nc,), -inf, dtype), hand.q_min, jnp.full((6,), -inf, dtype)])
        hi = jnp.concatenate([jnp.full((3 * nc,), inf, dtype), hand.q_max, jnp.full((6,), inf, dtype)])
        scale = jnp.concatenate([jnp.ones((3 * nc,), dtype), jnp.ones((nq,), dtype), wrist_scale])
        return lo, hi, scale
    ns = prob.W.shape[0]
    scale = jnp.concatenate([jnp.full((ns,), 1e-4, dtype), jnp.ones((ns,), dtype), wrist_scale])
    n = scale.shape[0]
    return jnp.full((n,), -inf, dtype), jnp.full((n,), inf, dtype), scale
