"""Whole-grasp optimization over contacts, joint angles and wrist pose (thesis ch. 4a, 4b, 5, 6).

Each formulation maps a decision vector x to a grasp (joint angles q, wrist pose w, contact
points c_i with frames R_i = [n̂ t̂ ô], contact forces f_i) and from it to the objective
z = wF F + wM M_ref/M + wC C and the constraints; :func:`graspjax.augmented_lagrangian.al_solve`
solves all random restarts at once.

================ ============================ ===================== ==================================
formulation      x                            grasp from x          constraints (besides the common)
================ ============================ ===================== ==================================
``"surface"``    (λ 15, s 2nc, w 6)  eq. 4.2  c = s(coords) on ∂O,  IK reaches the tips (FK∘IK = tip),
  (4a)                                        q = IK(c - r n̂, w)    q_min <= IK <= q_max (eq. 4.4)
``"joint"``      (λ 15, q 15, w 6)   eq. 4.8  tips E(q, w) = FK     sd(E) = r: tips on ∂O (eq. 4.13),
  (4b, 6)                                                           q_min <= q <= q_max (bounds)
``"synergy"``    (δσ ns, σ ns, w 6)  ch. 5    q = q̄ + Wᵀσ, FK       as "joint", limits on q(σ)
``"bilevel"``    (s 2nc, w 6)                 as "surface"          as "surface"; f = exact GFO
================ ============================ ===================== ==================================

Forces: "surface"/"joint" use the thesis' parametrization f = G†(-w_ext) + (I - G†G) λ
(eqs. 4.1, 6.1; the projector V = I - G†G is smooth in G, a null-space basis is not), so
G f = -w_ext holds identically; "synergy" uses f = G_K^R(-w_ext) + F_s δσ (eqs. 5.3-5.5,
6.12-6.14); "bilevel" solves the exact second-order-cone GFO (:func:`graspjax.solve_gfo`) as
the inner problem and differentiates it implicitly (no λ in x).

Common constraints: Coulomb cones √(ft² + fo²) <= μ fn (eq. 4.3, smoothed by 1e-8 N under the
root, which only tightens them); the thesis' finger succession (eq. 4.5): neighbouring contacts
of index, middle, ring, pinky ordered along the hand's spread axis (wrist y) at least
``finger_gap`` apart, the thumb's contact at least ``finger_gap`` from every other; and, when
``non_penetration`` is on (the default), the clearances of :mod:`graspjax.clearance`: every link
capsule, the mounts and the palm box outside the object, the fingers' capsules clear of each
other and of the palm. With it off, results satisfy only the thesis' constraints -- links may
pass through the object (SPEC §5, "Caution") -- and are reported as a reproduction.

Disturbances (``[objective] disturbance`` = wD > 0; graspjax's addition, not in the thesis): x
ends with a block (λ_1 … λ_6, t) (δσ_k for "synergy"; not for "bilevel"), one force
parametrization per push w_k of the physics test (:func:`graspjax.push_wrenches`:
m × ``disturbance_accel`` along ±x, ±y, ±z) with its own cones, the rows F(f_k) - t <= 0, and
z gains wD t: at a solution t is the largest of the pushes' optimal F (components[3], "F_push").

All lengths in the constraints are divided by ``LENGTH_SCALE`` (1 cm) and forces by 1 N, so the
solver tolerance applies to comparable numbers; :func:`check_grasps` re-checks every returned
grasp independently in SI units.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import sys
import time
from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from graspjax import _linalg
from graspjax.augmented_lagrangian import ALResult, ALSettings, ALStatus, al_solve
from graspjax.config import SweepConfig, initial_penalty
from graspjax.contacts import contact_frames, grasp_matrix, hand_object_jacobian
from graspjax.force_optimization import solve_gfo
from graspjax.hand_model import HandModel, dlr_hit2
from graspjax.kinematics import fingertip_positions, hand_jacobian, inverse_kinematics, rotation_xyz_fixed
from graspjax.metrics import log_manipulability, task_compatibility
from graspjax.objects import (
    Cylinder,
    closest_surface_point,
    cylinder,
    ellipsoid,
    box,
    signed_distance,
    sphere,
    surface_coordinates,
    surface_frame,
    surface_normal,
    push_wrenches,
    weight_wrench,
)
from graspjax.synergies import k_weighted_pinv
from graspjax._linalg import full_precision

__all__ = [
    "GraspProblem",
    "GraspEvaluation",
    "GraspChecks",
    "SweepResult",
    "COMPONENTS",
    "build_problem",
    "evaluate_grasp",
    "initial_guesses",
    "solve_grasps",
    "check_grasps",
    "sweep",
    "apply_contact_check",
]

LENGTH_SCALE = 0.01  # [m] constraint scaling of lengths
COMPONENTS = ("F", "inv_M", "C", "F_push")  # objective terms: F, M_ref / M, C, worst-push F (unweighted)
_CONE_SMOOTHING = 1e-8  # [N]
_NEIGHBOURS = ((1, 2), (2, 3), (3, 4))  # index-middle, middle-ring, ring-pinky along wrist +y
RIM_MARGIN = 1e-3  # [m] lateral contacts stay this far (plus the fingertip radius) from a cylinder's rims
SYNERGY_TASK_EPS = 1e-8  # regularization of H Hᵀ for the synergistic hand's task index (rank ns < 6)
CHECK_TOL = 1e-6  # [m], [N], [rad]: tolerance of the independent checks


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class GraspProblem:
    """One grasp-optimization problem (a pytree: arrays are leaves, the structure is static).

    Build it with :func:`build_problem`. Array fields may be traced and differentiated.
    """

    hand: HandModel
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
    formulation: str = dataclasses.field(metadata=dict(static=True), default="joint")
    non_penetration: bool = dataclasses.field(metadata=dict(static=True), default=True)
    use_jacobian: bool = dataclasses.field(metadata=dict(static=True), default=False)
    use_task: bool = dataclasses.field(metadata=dict(static=True), default=False)
    # problem.clearance = "mjx": MJX's distances as the non-penetration rows (static, by identity)
    mjx_clearance: object = dataclasses.field(metadata=dict(static=True), default=None)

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
    return ellipsoid(o.semi_axes, **kw)


@jax.jit
def reference_log_manipulability(hand: HandModel) -> jax.Array:
    """log M at the middle of the joint range (wrist at the origin): the M_ref of z's wM term.

    For the square hard-finger J (15 x 15) M = |det J| does not depend on the contact frames.
    Jitted: run op by op it cost every first :func:`build_problem` of a process about 3 s of
    eager dispatch (2-core CPU), more than compiling it.
    """
    q = hand.q_mid
    R = jnp.broadcast_to(jnp.eye(3, dtype=q.dtype), (hand.n_fingers, 3, 3))
    return log_manipulability(hand_jacobian(hand, q, jnp.zeros(6, q.dtype), R))


def build_problem(cfg: SweepConfig, *, dtype=None, synergies=None) -> GraspProblem:
    """The :class:`GraspProblem` of a validated configuration (host-side).

    Args:
      cfg: a :class:`graspjax.config.SweepConfig`.
      dtype: float dtype (default: float64 if x64 is enabled, else float32).
      synergies: optional (W (ns, nq), q_mean (nq,)) overriding ``cfg.hand.synergies``.
    """
    dtype = jnp.zeros(()).dtype if dtype is None else dtype
    hand = dlr_hit2(cfg.hand.fingertip_radius, dtype=dtype)
    obj = _obj_from_config(cfg, dtype)
    t = cfg.task

    def dirs(d):
        return jnp.asarray(np.asarray(d, dtype=np.float64).reshape(-1, 6), dtype)

    task = (dirs(t.force_directions), jnp.asarray(t.force_weights, dtype).reshape(-1),
            jnp.asarray(t.force_signs, dtype).reshape(-1), dirs(t.velocity_directions),
            jnp.asarray(t.velocity_weights, dtype).reshape(-1), jnp.asarray(t.velocity_signs, dtype).reshape(-1))
    if cfg.problem.formulation == "synergy":
        if synergies is None:
            from graspjax.synergies import load_synergies

            synergies = load_synergies(cfg.hand.synergies, cfg.hand.n_synergies)
        W, q_mean = (jnp.asarray(a, dtype) for a in synergies)
    else:
        W, q_mean = jnp.zeros((0, hand.n_q), dtype), hand.q_mid
    return GraspProblem(
        hand=hand,
        obj=obj,
        mu=jnp.asarray(cfg.contact.mu, dtype),
        w_ext=weight_wrench(obj, jnp.asarray(cfg.contact.gravity, dtype)),
        weights=jnp.asarray([cfg.objective.force, cfg.objective.manipulability, cfg.objective.task,
                             cfg.objective.disturbance], dtype),
        log_m_ref=reference_log_manipulability(hand),
        finger_gap=jnp.asarray(cfg.constraints.finger_gap, dtype),
        task=task,
        W=W,
        q_mean=q_mean,
        stiffness=jnp.asarray(cfg.hand.stiffness, dtype),
        disturbances=push_wrenches(obj, cfg.objective.disturbance_accel) if cfg.objective.disturbance > 0
        else jnp.zeros((0, 6), dtype),
        formulation=cfg.problem.formulation,
        non_penetration=cfg.problem.non_penetration,
        use_jacobian=cfg.objective.manipulability > 0 or cfg.objective.task > 0,
        use_task=cfg.objective.task > 0,
        mjx_clearance=_mjx_clearance(cfg, hand, obj),
    )


def _mjx_clearance(cfg: SweepConfig, hand, obj):
    if not (cfg.problem.non_penetration and cfg.problem.clearance == "mjx"):
        return None
    from graspjax.mjx_check import mjx_clearance

    return mjx_clearance(hand, obj, report_range=cfg.contact_check.report_range)


# --- the formulations -----------------------------------------------------------------------------


def _safe_norm(v, axis=-1):
    s = jnp.sum(v * v, axis=axis)
    pos = s > 0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, s, 1.0)), 0.0)


def _pinv_forces(G, w_ext, lam):
    """f = G†(-w_ext) + (I - G†G) λ (eq. 4.1) with G† = Gᵀ(GGᵀ)⁻¹."""
    GGt = G @ G.T
    Gp = _linalg.spd_solve(GGt, G).T  # (3nc, 6)
    return Gp @ (-w_ext) + lam - Gp @ (G @ lam)


def _split_coords(x, nc):
    return jnp.stack([x[:nc], x[nc: 2 * nc]], axis=-1)


def _contacts_from_tips(prob: GraspProblem, tips):
    """Contact points, frames and the surface equality (sd(E_i) - r) / LENGTH_SCALE of fingertips E_i.

    On a cylinder the contacts are lateral (the rim constraint keeps them there), so the
    distance and normal are those of its lateral surface, (ρ - R) and -e_ρ, which equal the exact
    ones wherever the rim constraint holds. Using them everywhere keeps the equality smooth: with
    the exact distance a fingertip that strays beyond a cap sits on the kink of the rim, where the
    penalty's gradient vanishes and a lane stalls with the tip over the cap (seen in about a third of
    the collision-free 4b restarts).
    """
    obj = prob.obj
    r = prob.hand.fingertip_radius
    if isinstance(obj, Cylinder):
        rel = (tips - obj.position[None, :]) @ obj.rotation  # object frame, axis local y
        radial = rel * jnp.asarray([1.0, 0.0, 1.0], tips.dtype)[None, :]
        rho = _safe_norm(radial)
        e_radial = jnp.where((rho > 0)[:, None], radial / jnp.where(rho > 0, rho, 1.0)[:, None],
                             jnp.asarray([1.0, 0.0, 0.0], tips.dtype)[None, :])
        n = -(e_radial @ obj.rotation.T)
        sd = rho - obj.radius
    else:
        n = surface_normal(obj, tips)
        sd = signed_distance(obj, tips)
    p_c = tips + r * n
    R_c = contact_frames(n)
    return p_c, R_c, (sd - r) / LENGTH_SCALE


@full_precision
def evaluate_grasp(prob: GraspProblem, x) -> GraspEvaluation:
    """The grasp, objective terms and constraints of one decision vector x (no batch axes)."""
    hand, obj = prob.hand, prob.obj
    nc, nq = hand.n_fingers, hand.n_q
    r = hand.fingertip_radius
    dtype = x.dtype
    x, x_push = x[: prob.n_base], x[prob.n_base:]
    h_parts, g_parts = [], []
    if prob.formulation in ("surface", "bilevel"):
        off = 3 * nc if prob.formulation == "surface" else 0
        lam = x[:off]
        coords = _split_coords(x[off:], nc)
        wrist = x[off + 2 * nc:]
        p_c, R_c = surface_frame(obj, coords)
        tips = p_c - r * R_c[:, :, 0]
        ik = inverse_kinematics(hand, tips, wrist)
        q = ik.q
        h_parts.append(((fingertip_positions(hand, q, wrist) - tips) / LENGTH_SCALE).reshape(-1))
        g_parts += [hand.q_min - q, q - hand.q_max]
    elif prob.formulation == "joint":
        lam = x[: 3 * nc]
        q = x[3 * nc: 3 * nc + nq]
        wrist = x[3 * nc + nq:]
        tips = fingertip_positions(hand, q, wrist)
        p_c, R_c, on_surface = _contacts_from_tips(prob, tips)
        h_parts.append(on_surface)
    else:  # synergy
        ns = prob.W.shape[0]
        dsigma = x[:ns]
        sigma = x[ns: 2 * ns]
        wrist = x[2 * ns:]
        q = prob.q_mean + prob.W.T @ sigma
        tips = fingertip_positions(hand, q, wrist)
        p_c, R_c, on_surface = _contacts_from_tips(prob, tips)
        h_parts.append(on_surface)
        g_parts += [hand.q_min - q, q - hand.q_max]

    if isinstance(obj, Cylinder):
        # contacts on the lateral surface, |h| <= height/2 - r - 1 mm (the fingertip sphere clear
        # of the rims, where the normal is undefined), as the thesis' (h, φ) parametrization implies (eq. 4.2); without it 4b finds
        # "grasps" that hook a fingertip over the rim and beat the lateral-contact floor
        h_axis = (p_c - obj.position[None, :]) @ obj.rotation[:, 1]
        half = 0.5 * obj.height - r - RIM_MARGIN
        g_parts += [(h_axis - half) / LENGTH_SCALE, (-half - h_axis) / LENGTH_SCALE]
    G = grasp_matrix(p_c, None, obj.position, frames=R_c)
    J = None
    if prob.use_jacobian or prob.formulation == "synergy":
        J = hand_jacobian(hand, q, wrist, R_c, p_c)
    if prob.formulation in ("surface", "joint"):
        forces = functools.partial(_pinv_forces, G)
    elif prob.formulation == "synergy":
        K = prob.stiffness
        GR = k_weighted_pinv(G, K)
        Fs = (jnp.eye(3 * nc, dtype=dtype) - GR @ G) @ (K * (J @ prob.W.T))

        def forces(w, ds):
            return GR @ (-w) + Fs @ ds

        lam = dsigma
    if prob.formulation == "bilevel":
        f = solve_gfo(G, prob.w_ext, prob.mu).f.reshape(nc, 3)
    else:
        f = forces(prob.w_ext, lam).reshape(nc, 3)
        g_parts.append(_cone_rows(f, prob.mu))
    F_push = jnp.zeros((), dtype)
    n_push = prob.n_disturbances
    if n_push:
        # the disturbances (objective.disturbance > 0): forces f_k = G†(-w_k) + (I - G†G) λ_k
        # (eq. 4.1 per push; δσ_k for the synergistic hand, eq. 5.5) with their own cones, and the
        # epigraph variable t >= F(f_k) for every k (F as eq. 2.29): t is the worst push's F
        lam_push = x_push[:-1].reshape(n_push, -1)
        t = x_push[-1]
        f_push = jax.vmap(forces)(prob.disturbances, lam_push).reshape(n_push, nc, 3)
        g_parts.append(jax.vmap(_cone_rows, in_axes=(0, None))(f_push, prob.mu))
        F_k = jnp.sqrt(jnp.sum(f_push[:, :, 0] ** 2, axis=1) + jnp.finfo(dtype).tiny)
        g_parts.append(F_k - t)
        F_push = t

    # finger succession (eq. 4.5): order along the wrist's y axis (index at +y) and spacing
    y_world_wrist = rotation_xyz_fixed(wrist[3:])[:, 1]
    for i, j in _NEIGHBOURS:
        g_parts.append(jnp.reshape((prob.finger_gap - (p_c[i] - p_c[j]) @ y_world_wrist) / LENGTH_SCALE, (1,)))
    g_parts.append((prob.finger_gap - _safe_norm(p_c[1:] - p_c[0][None, :])) / LENGTH_SCALE)
    if prob.non_penetration and prob.mjx_clearance is not None:
        from graspjax.mjx_check import clearance_distances

        g_parts.append(-clearance_distances(prob.mjx_clearance, obj, q, wrist) / LENGTH_SCALE)
    elif prob.non_penetration:
        from graspjax.clearance import clearance_vector, clearances

        g_parts.append(-clearance_vector(clearances(hand, obj, q, wrist)) / LENGTH_SCALE)

    F = jnp.sqrt(jnp.sum(f[:, 0] ** 2) + jnp.finfo(dtype).tiny)
    inv_M = jnp.zeros((), dtype)
    C = jnp.zeros((), dtype)
    if prob.use_jacobian:
        inv_M = jnp.exp(prob.log_m_ref - log_manipulability(J))
    if prob.use_task:
        if prob.formulation == "synergy":
            # Jσ = J Wᵀ (eq. 6.11): H = (G†)ᵀ Jσ is 6 x ns with ns = 5 < 6, so H Hᵀ has rank 5 and
            # the velocity ratios β (eq. 6.3) need (H Hᵀ)⁻¹: regularize it to (H Hᵀ + ε I)⁻¹ by
            # appending √ε I to the columns of H (ε = SYNERGY_TASK_EPS)
            H = hand_object_jacobian(G, J @ prob.W.T)
            H = jnp.concatenate([H, jnp.sqrt(jnp.asarray(SYNERGY_TASK_EPS, dtype)) * jnp.eye(6, dtype=dtype)], axis=1)
        else:
            H = hand_object_jacobian(G, J)
        C = task_compatibility(H, *prob.task)
    comps = jnp.stack([F, inv_M, C, F_push])
    z = prob.weights @ comps
    h = jnp.concatenate(h_parts) if h_parts else jnp.zeros((0,), dtype)
    g = jnp.concatenate([jnp.reshape(v, (-1,)) for v in g_parts])
    return GraspEvaluation(q, wrist, tips, p_c, R_c, f, comps, z, h, g)


def _cone_rows(f, mu):
    """Coulomb cones √(ft² + fo²) - μ fn <= 0 per contact (eq. 4.3, smoothed by 1e-8 N)."""
    return jnp.sqrt(f[:, 1] ** 2 + f[:, 2] ** 2 + _CONE_SMOOTHING**2) - mu * f[:, 0]


def _al_fun(x, prob):
    ev = evaluate_grasp(prob, x)
    return ev.objective, ev.components, ev.h, ev.g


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


# --- random restarts ---------------------------------------------------------------------------------


def _angles_from_rotation(R):
    """X-Y-Z fixed angles (α, β, γ) with R = Rz(γ) Ry(β) Rx(α) (SPEC §2)."""
    beta = -np.arcsin(np.clip(R[..., 2, 0], -1.0, 1.0))
    alpha = np.arctan2(R[..., 2, 1], R[..., 2, 2])
    gamma = np.arctan2(R[..., 1, 0], R[..., 0, 0])
    return np.stack([alpha, beta, gamma], axis=-1)


def _random_wrists(prob: GraspProblem, cfg: SweepConfig, rng: np.random.Generator, n: int) -> np.ndarray:
    """Wrist poses that put the object in front of the palm, between the fingers.

    The palm normal (+x of {W}, where the fingers flex) points at the object centre from a
    random direction (perpendicular to the axis for a cylinder); the hand's spread axis (y of
    {W}) is the cylinder axis tilted by up to ``tilt`` (either way up), or uniform about the
    approach for other shapes; the object surface sits ``standoff`` in front of the palm and its
    centre ``reach`` along the fingers (z of {W}).
    """
    obj = prob.obj
    R_obj = np.asarray(obj.rotation, np.float64)
    centre = np.asarray(obj.position, np.float64)
    s = cfg.sweep
    if isinstance(obj, Cylinder):
        axis = R_obj[:, 1]
        e1, e2 = R_obj[:, 0], R_obj[:, 2]
        phi = rng.uniform(-np.pi, np.pi, n)
        radial = np.cos(phi)[:, None] * e1 + np.sin(phi)[:, None] * e2  # from the centre towards the palm
        x_w = -radial
        flip = np.where(rng.random(n) < 0.5, 1.0, -1.0)
        tilt = rng.uniform(-s.tilt, s.tilt, n)
        z_dir = np.cross(x_w, axis)
        y_w = flip[:, None] * (np.cos(tilt)[:, None] * axis + np.sin(tilt)[:, None] * z_dir)
        size = float(obj.radius)
    else:
        v = rng.normal(size=(n, 3))
        x_w = v / np.linalg.norm(v, axis=1, keepdims=True)
        u = rng.normal(size=(n, 3))
        u -= np.sum(u * x_w, axis=1, keepdims=True) * x_w
        y_w = u / np.linalg.norm(u, axis=1, keepdims=True)
        size = float(np.max(np.asarray(getattr(obj, "radius", None) if hasattr(obj, "radius") else
                                       getattr(obj, "semi_axes", getattr(obj, "half_extents", 0.02)))))
    z_w = np.cross(x_w, y_w)
    R = np.stack([x_w, y_w, z_w], axis=-1)  # columns: the wrist axes in the world
    palm_front = float(prob.hand.palm_center[0] + prob.hand.palm_half_extents[0])
    standoff = rng.uniform(*s.standoff, n)
    reach = rng.uniform(*s.reach, n)
    spread = rng.uniform(-0.01, 0.01, n)
    p_wrist_centre = np.stack([palm_front + size + standoff, spread, reach], axis=-1)  # the centre in {W}
    p_world_wrist = centre - np.einsum("nij,nj->ni", R, p_wrist_centre)
    return np.concatenate([p_world_wrist, _angles_from_rotation(R)], axis=-1)


def initial_guesses(prob: GraspProblem, cfg: SweepConfig, n: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Random restarts: (x0 (n, n_x), q0 (n, nq), wrist0 (n, 6)), reproducible from ``seed``.

    See :func:`_initial_guesses`. For "bilevel", whose objective (the exact GFO optimum F*) is
    undefined where no contact forces can balance the weight, candidates are drawn in rounds of
    4 n and the first n whose initial GFO is solvable are kept (the rest of the batch, if too
    few are found in 8 rounds, starts from unsolvable grasps and ends with status NAN).
    """
    if prob.formulation != "bilevel":
        return _initial_guesses(prob, cfg, n, seed)
    keep = [[], [], []]
    found = 0
    for k in range(8):
        x0, q0, w0 = _initial_guesses(prob, cfg, 4 * n, seed + 7919 * k)
        ok = np.asarray(_gfo_solvable(prob, jnp.asarray(x0, prob.mu.dtype)))
        for lst, arr in zip(keep, (x0, q0, w0)):
            lst.append(arr[ok])
        found += int(ok.sum())
        if found >= n:
            break
    if found < n:
        for lst, arr in zip(keep, (x0, q0, w0)):
            lst.append(arr[~ok])
    return tuple(np.concatenate(lst)[:n] for lst in keep)


@jax.jit
def _gfo_solvable(prob: GraspProblem, x0):
    from graspjax.force_optimization import GFOStatus

    def one(x):
        nc = prob.hand.n_fingers
        p_c, R_c = surface_frame(prob.obj, _split_coords(x, nc))
        G = grasp_matrix(p_c, None, prob.obj.position, frames=R_c)
        return solve_gfo(G, prob.w_ext, prob.mu).status

    return GFOStatus.solved(jax.vmap(one)(x0))


def _initial_guesses(prob: GraspProblem, cfg: SweepConfig, n: int, seed: int):
    """Random restarts: (x0 (n, n_x), q0 (n, nq), wrist0 (n, 6)), reproducible from ``seed``.

    Joint angles uniform within the limits (shrunk by 5 %), the wrist from
    :func:`_random_wrists`, λ = 0 and δσ = 0 (also per disturbance); for "surface"/"bilevel" the contact coordinates
    are those of the surface points closest to the initial fingertips; for "synergy" σ is the
    projection of the random posture onto the synergies.
    """
    hand = prob.hand
    rng = np.random.default_rng(seed)
    lo, hi = np.asarray(hand.q_min, np.float64), np.asarray(hand.q_max, np.float64)
    pad = 0.05 * (hi - lo)
    dtype = prob.mu.dtype
    if prob.non_penetration and prob.formulation != "synergy":
        q0 = _self_clear_postures(prob, rng, n, lo + pad, hi - pad)
    else:
        q0 = rng.uniform(lo + pad, hi - pad, size=(n, hand.n_q))
    wrist0 = _random_wrists(prob, cfg, rng, n)
    nc = hand.n_fingers
    if prob.formulation == "synergy":
        W = np.asarray(prob.W, np.float64)
        q_mean = np.asarray(prob.q_mean, np.float64)
        if prob.non_penetration:  # start from (projected) postures of the set the synergies came from
            spread = np.std((q0 - q_mean) @ W.T, axis=0)
            sigma = rng.normal(size=(n, W.shape[0])) * 0.5 * spread
        else:
            sigma = (q0 - q_mean) @ W.T
        q0 = q_mean + sigma @ W
        x0 = np.concatenate([np.zeros((n, W.shape[0])), sigma, wrist0], axis=1)
    elif prob.formulation == "joint":
        x0 = np.concatenate([np.zeros((n, 3 * nc)), q0, wrist0], axis=1)
    else:
        tips = np.asarray(_tips_batched(hand, jnp.asarray(q0, dtype), jnp.asarray(wrist0, dtype)))
        coords = np.array(_coords_batched(prob.obj, jnp.asarray(tips, dtype)))
        if isinstance(prob.obj, Cylinder):
            half = 0.5 * float(prob.obj.height) - float(hand.fingertip_radius) - RIM_MARGIN
            coords[..., 0] = np.clip(coords[..., 0], -half, half)
        flat = np.concatenate([coords[..., 0], coords[..., 1]], axis=1)
        lam = np.zeros((n, 3 * nc)) if prob.formulation == "surface" else np.zeros((n, 0))
        x0 = np.concatenate([lam, flat, wrist0], axis=1)
    k = prob.n_disturbances
    if k:  # λ_k = 0 (δσ_k = 0), t = the push's magnitude |m a| (a lower bound of every F(f_k))
        t0 = float(np.linalg.norm(np.asarray(prob.disturbances[0, :3], np.float64)))
        x0 = np.concatenate([x0, np.zeros((n, k * prob.n_force_params)), np.full((n, 1), t0)], axis=1)
    return x0, q0, wrist0


def _self_clear_postures(prob: GraspProblem, rng, n: int, lo, hi, margin: float = 1e-3) -> np.ndarray:
    """n joint vectors uniform in [lo, hi] whose fingers are clear of each other, of the palm and
    of the mounts by ``margin`` (rejection sampling; only ~2 % of uniform postures are). Falls
    back to the least-overlapping candidates if too few are found in 16 rounds.

    Each round draws max(64, 8 n) candidates and tests them in two stages: the closed-form capsule
    pairs (finger-finger and link-mount, which reject ~98 %), then the palm-box search for the
    survivors only, each in blocks of a power-of-two size (a few compilations serve every n). The
    accepted postures are those of testing every candidate at once with :func:`clearances` (the
    object is not involved; the wrist is at the origin).
    """
    dtype = prob.mu.dtype
    hand = prob.hand
    keep, rejected = [], []
    found = 0
    for _ in range(16):
        cand = rng.uniform(lo, hi, size=(max(64, 8 * n), hand.n_q))
        m = _padded_call(_self_pair_margin, hand, cand, _sample_block(cand.shape[0]), dtype)
        survivors = np.flatnonzero(m >= margin)
        if survivors.size:
            m[survivors] = np.minimum(m[survivors], _padded_call(
                _link_palm_margin, hand, cand[survivors], _sample_block(survivors.size), dtype))
        ok = m >= margin
        keep.append(cand[ok])
        rejected.append(cand[~ok])
        found += int(ok.sum())
        if found >= n:
            break
    q = np.concatenate(keep)
    if q.shape[0] < n:  # rare: rank the rejected candidates by their full self-clearance
        rest = np.concatenate(rejected)
        block = _sample_block(rest.shape[0])
        m_rest = np.minimum(_padded_call(_self_pair_margin, hand, rest, block, dtype),
                            _padded_call(_link_palm_margin, hand, rest, block, dtype))
        order = np.argsort(-m_rest, kind="stable")
        q = np.concatenate([q, rest[order[: n - q.shape[0]]]])
    return q[:n]


def _sample_block(k: int) -> int:
    """The block size of the start sampler's clearance tests: a power of two from 256 to 16 384, so
    that a few compiled shapes serve every restart count."""
    return int(min(16384, max(256, 1 << max(0, k - 1).bit_length())))


def _padded_call(fn, hand, q: np.ndarray, block: int, dtype) -> np.ndarray:
    """fn(hand, q) over q in blocks of ``block`` rows (the last padded by repeating its last row)."""
    out = []
    for start in range(0, q.shape[0], block):
        c = q[start:start + block]
        pad = block - c.shape[0]
        if pad:
            c = np.concatenate([c, np.repeat(c[-1:], pad, axis=0)])
        out.append(np.asarray(fn(hand, jnp.asarray(c, dtype)))[: block - pad])
    return np.concatenate(out) if out else np.zeros((0,))


@jax.jit
@full_precision
def _self_pair_margin(hand, q):
    from graspjax.clearance import _self_pair_margin_core

    return jax.vmap(lambda q_: _self_pair_margin_core(hand, q_))(q)


@jax.jit
@full_precision
def _link_palm_margin(hand, q):
    from graspjax.clearance import _link_palm_margin_core

    return jax.vmap(lambda q_: _link_palm_margin_core(hand, q_))(q)


@jax.jit
def _tips_batched(hand, q, wrist):
    return fingertip_positions(hand, q, wrist)


@jax.jit
def _coords_batched(obj, tips):
    return surface_coordinates(obj, closest_surface_point(obj, tips))


# --- solving and checking -----------------------------------------------------------------------------


def settings_from_config(cfg: SweepConfig, history: bool = True) -> ALSettings:
    s = cfg.solver
    return ALSettings(outer_iterations=s.outer_iterations, inner_iterations=s.inner_iterations, tol=s.tol,
                      penalty=initial_penalty(cfg), growth=s.growth, history=history, lanes=s.lanes,
                      stall_window=s.stall_window, stall_rtol=s.stall_rtol, polish_steps=s.polish_steps,
                      handoff_violation=s.handoff_violation)


def solve_grasps(prob: GraspProblem, x0, settings: ALSettings = ALSettings()) -> tuple[ALResult, GraspEvaluation]:
    """Run the augmented-Lagrangian solver from every row of x0 and evaluate the final grasps.

    Jittable (in ``settings`` the counts and switches are static, the numbers may be traced);
    batched over the leading axis of x0. Returns the solver's :class:`ALResult` and the batched
    :class:`GraspEvaluation` of its solutions.
    """
    lower, upper, scale = variable_bounds_and_scale(prob)
    res = al_solve(_al_fun, x0, prob, lower=lower, upper=upper, scale=scale, settings=settings, batched_data=False)
    ev = jax.vmap(lambda x: evaluate_grasp(prob, x))(res.x)
    return res, ev


class GraspChecks(NamedTuple):
    """Independent checks of returned grasps, in SI units (batched like the grasps).

    Each field is the worst violation over the grasp (0 or negative = satisfied), except
    ``min_clearance`` (>= 0 = satisfied; +inf when non-penetration is not checked).
    """

    joint_limits: jax.Array  # [rad] max(q_min - q, q - q_max)
    surface: jax.Array  # [m] max |sd(E_i) - r|: fingertip spheres touching ∂O
    cone: jax.Array  # [N] max(|f_t| - μ f_n)
    equilibrium: jax.Array  # [N, N m] max |Σ f_i + m g|, |Σ (c_i - c_m) × f_i|
    finger_order: jax.Array  # [m] max(gap - (c_i - c_j)·y_W), gap - |c_thumb - c_k|
    min_clearance: jax.Array  # [m] min clearance of links, palm, fingers (non-penetration)
    feasible: jax.Array  # bool: all within CHECK_TOL


def _check_one(prob: GraspProblem, q, wrist, R_world_contact, f, check_clearance: bool):
    hand, obj = prob.hand, prob.obj
    r = hand.fingertip_radius
    tips = fingertip_positions(hand, q, wrist)
    lim = jnp.max(jnp.maximum(hand.q_min - q, q - hand.q_max))
    surf = jnp.max(jnp.abs(signed_distance(obj, tips) - r))
    n = surface_normal(obj, tips)
    c = tips + r * n
    f_world = jnp.einsum("cij,cj->ci", R_world_contact, f)
    fn = jnp.sum(f_world * n, axis=-1)
    ft = _safe_norm(f_world - fn[:, None] * n)
    cone = jnp.max(ft - prob.mu * fn)
    force = jnp.sum(f_world, axis=0) + prob.w_ext[:3]
    moment = jnp.sum(jnp.cross(c - obj.position[None, :], f_world), axis=0) + prob.w_ext[3:]
    eq = jnp.maximum(jnp.max(jnp.abs(force)), jnp.max(jnp.abs(moment)))
    y_w = rotation_xyz_fixed(wrist[3:])[:, 1]
    order = jnp.stack([prob.finger_gap - (c[i] - c[j]) @ y_w for i, j in _NEIGHBOURS])
    order = jnp.maximum(jnp.max(order), jnp.max(prob.finger_gap - _safe_norm(c[1:] - c[0][None, :])))
    if check_clearance:
        from graspjax.clearance import clearance_vector, clearances

        clear = jnp.min(clearance_vector(clearances(hand, obj, q, wrist)))
    else:
        clear = jnp.asarray(jnp.inf, q.dtype)
    feasible = (lim <= CHECK_TOL) & (surf <= CHECK_TOL) & (cone <= CHECK_TOL) & (eq <= CHECK_TOL) \
        & (order <= CHECK_TOL) & (clear >= -CHECK_TOL)
    feasible &= jnp.all(jnp.isfinite(f)) & jnp.all(jnp.isfinite(q)) & jnp.all(jnp.isfinite(wrist))
    return GraspChecks(lim, surf, cone, eq, order, clear, feasible)


@full_precision
def check_grasps(prob: GraspProblem, q, wrist, R_world_contact, f, *, check_clearance: bool | None = None) -> GraspChecks:
    """Re-check grasps from (q, wrist, contact frames, contact forces) alone, in SI units.

    Independent of the formulation's constraint functions: the fingertips come from forward
    kinematics, contacts and normals from the object's exact distance field, the balance of
    forces and moments is summed directly (no grasp matrix). Batched over the leading axis.
    """
    check_clearance = prob.non_penetration if check_clearance is None else check_clearance
    return jax.vmap(lambda a, b, c, d: _check_one(prob, a, b, c, d, check_clearance))(q, wrist, R_world_contact, f)


# --- the sweep ------------------------------------------------------------------------------------------


class SweepResult(NamedTuple):
    """Every restart of a sweep (NumPy arrays, leading axis = restart) and its summary.

    Attributes:
      config: the :class:`graspjax.config.SweepConfig`.
      x, x0: (B, n_x) final and initial decision vectors.
      q, wrist, q0, wrist0: final and initial postures.
      p_world_contact (B, nc, 3), R_world_contact (B, nc, 3, 3), f (B, nc, 3) contact-frame
        forces, f_world (B, nc, 3).
      objective (B,), components (B, 4) (F, M_ref/M, C, F_push: see COMPONENTS), violation (B,) solver constraint
        violation (scaled units), status (B,) :class:`ALStatus`, outer/inner iteration counts.
      checks: :class:`GraspChecks`; feasible (B,) = solver finished feasibly and the checks pass.
      best: index of the feasible restart with the lowest objective (-1 if none).
      history: dict of (B, T) arrays (objective, violation, F, inv_M, C, F_push) or None.
      timings: dict of seconds: setup_s (the problem's arrays and the random starts, host side),
        compile_s (the solver program), solve_s (the chunks), total_s.
      contact_check: None, or after :func:`apply_contact_check` a dict with the MJX
        :class:`graspjax.mjx_check.ContactReport` (NumPy), ``collision`` (B,) bool (lanes that
        fail it: status "collision"), ``feasible_analytic`` (B,) (``feasible`` before the check),
        ``analytic_pairs`` and ``timings``.
      complete: False when the sweep was stopped (``sweep(stop=...)``): the arrays then hold
        the first restarts only, ``config.sweep.restarts`` the number asked for.
      devices: the devices the chunks ran on (names); sharding: "replicas" or "spmd".
    """

    config: SweepConfig
    x: np.ndarray
    x0: np.ndarray
    q: np.ndarray
    wrist: np.ndarray
    q0: np.ndarray
    wrist0: np.ndarray
    p_world_contact: np.ndarray
    R_world_contact: np.ndarray
    f: np.ndarray
    f_world: np.ndarray
    objective: np.ndarray
    components: np.ndarray
    violation: np.ndarray
    status: np.ndarray
    outer_iterations: np.ndarray
    inner_iterations: np.ndarray
    checks: GraspChecks
    feasible: np.ndarray
    best: int
    history: dict | None
    history_length: np.ndarray | None
    timings: dict
    contact_check: dict | None = None
    complete: bool = True
    devices: tuple = ()
    sharding: str = "replicas"

    @property
    def reproduction_only(self) -> bool:
        """True when non-penetration was off: thesis constraints only (SPEC §5)."""
        return not self.config.problem.non_penetration


_COMPILED: dict = {}

# The solver settings that are numbers inside the program (tolerances, penalties, the trust
# radius): arguments of the compiled solver, not constants in it, so that sweeps that differ only
# in them (say, configs with another stall_rtol) run one compilation. Counts and switches fix
# shapes and loops and stay in the cache key.
_TRACED_SETTINGS = ("tol", "gtol", "ftol", "penalty", "growth", "reduction", "max_penalty", "max_step",
                    "active_tol", "stall_rtol", "handoff_violation")


def _split_settings(settings: ALSettings, dtype) -> tuple[ALSettings, dict]:
    """(the static settings with the numbers set to None, {name: 0-d array of dtype})."""
    static = settings._replace(**dict.fromkeys(_TRACED_SETTINGS, None))
    return static, {k: np.asarray(getattr(settings, k), dtype) for k in _TRACED_SETTINGS}


def _compiled_program(packed, static: ALSettings, x0):
    """The compiled :func:`_solve_packed` for ``packed`` = (problem, numbers), keyed by the problem
    structure, the static settings and the batch's shape, dtype and devices (not by the numbers)."""
    key = (jax.tree.structure(packed), static, x0.shape, str(x0.dtype), tuple(sorted(d.id for d in x0.devices())),
           _linalg.use_plain(),
           tuple((a.shape, str(a.dtype)) for a in jax.tree.leaves(packed)))
    if key not in _COMPILED:
        _COMPILED[key] = jax.jit(functools.partial(_solve_packed, settings=static)).lower(packed, x0).compile()
    return _COMPILED[key]


def _compiled_solver(prob: GraspProblem, settings: ALSettings, x0):
    """``run(prob, x0)``: the compiled solve + check for this problem structure, settings and batch
    shape (cached: every sweep of the same formulation, switches and chunk size reuses one
    compilation, whatever its tolerances and penalties)."""
    static, numbers = _split_settings(settings, x0.dtype)
    exe = _compiled_program((prob, numbers), static, x0)
    numbers = jax.device_put(numbers, next(iter(x0.devices())))  # once, not per call
    return lambda p, x: exe((p, numbers), x)


def _solve_packed(packed, x0, settings: ALSettings):
    prob, numbers = packed
    return _solve_and_check(prob, x0, settings._replace(**numbers))


def _solve_and_check(prob: GraspProblem, x0, settings: ALSettings):
    """One chunk's program: solve from every start, evaluate and check the grasps."""
    res, ev = solve_grasps(prob, x0, settings)
    checks = check_grasps(prob, ev.q, ev.wrist, ev.R_world_contact, ev.f)
    return res, ev, checks


def _float64(fn):
    """Run a host-level job in float64 whatever the caller's ``jax_enable_x64``: the solver's
    tolerances (1e-7 in 1 cm units) and the 1e-6 checks need it; in float32 every lane would end
    infeasible. Results are NumPy arrays, so nothing float64 leaks into the caller's JAX code."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with jax.enable_x64(True):
            return fn(*args, **kwargs)

    return wrapper


def _print_progress(done: int, total: int, feasible: int, best: float) -> None:
    print(f"graspjax sweep: {done}/{total} restarts, {feasible} feasible, best z {best:.6g}", file=sys.stderr, flush=True)


def _chunk_arrays(out) -> dict[str, np.ndarray]:
    """One chunk's solver, grasp and check outputs as flat NumPy arrays (the chunk-file format)."""
    res, ev, chk = out
    arrays = {k: np.asarray(getattr(res, k)) for k in (
        "x", "objective", "components", "violation", "status", "outer_iterations", "inner_iterations")}
    arrays.update({f"ev_{k}": np.asarray(getattr(ev, k)) for k in ("q", "wrist", "p_world_contact", "R_world_contact", "f")})
    arrays.update({f"check_{k}": np.asarray(v) for k, v in chk._asdict().items()})
    if res.history is not None:
        arrays.update({f"history_{k}": np.asarray(v) for k, v in res.history._asdict().items()})
    return arrays


@_float64
def sweep(config: SweepConfig | None = None, *, restarts: int | None = None, seed: int | None = None,
          history: bool = True, chunk: int | None = None, progress: Callable | bool | None = None,
          synergies=None, checkpoint=None, stop: Callable[[], bool] | None = None, devices=None,
          sharding: str = "replicas") -> SweepResult:
    """Run a batched random-restart grasp optimization (the ``graspjax sweep`` job).

    Args:
      config: a :class:`SweepConfig` (default: the built-in default sweep).
      restarts, seed: override ``config.sweep``.
      history: keep the per-iteration history (objective, components, violation).
      chunk: restarts per compiled batch and device (default min(restarts, 256)); the last
        chunk is padded so that every chunk reuses one compilation.
      progress: optional callback ``progress(done, total, feasible, best_objective)`` after
        each chunk; ``True`` prints one line per chunk to stderr, ``False``/``None`` nothing.
      synergies: optional (W, q_mean) for the "synergy" formulation.
      checkpoint: optional directory (:class:`graspjax.checkpoint.ChunkStore`): every finished
        chunk is written there atomically, and chunks already recorded there by the same sweep
        (same configuration, restarts, chunk size, history switch and starts) are loaded, after
        their checksums are verified, instead of recomputed -- an interrupted sweep resumes.
      stop: optional callable polled after each chunk (e.g.
        :class:`graspjax.checkpoint.StopOnSignals`); when it returns True the sweep returns the
        restarts finished so far with ``complete=False``.
      devices: None (one device), "all", a device count N or a list of :class:`jax.Device`: the
        chunks are spread over a 1-D mesh of these devices, D chunks per step
        (:mod:`graspjax.sharding`; several hosts after :func:`graspjax.initialize_distributed`).
      sharding: "replicas" (default: the one-device program on every device -- bit-identical
        results whatever the device count) or "spmd" (one ``shard_map`` program; identical for
        every device count >= 2, not bitwise equal to a one-device run).
    Returns:
      :class:`SweepResult` (NumPy arrays). The sweep always runs in float64 (``jax.enable_x64``
        inside the call), whatever the caller's setting. The starts depend only on (config,
        restarts, seed) and are drawn all at once; with the same device and versions the result is
        bit-identical run to run, and with or without an interruption and resume.
    """
    cfg = SweepConfig() if config is None else config
    if not isinstance(cfg, SweepConfig):
        raise ValueError(f"config: expected a SweepConfig (graspjax.load_config), got {type(cfg).__name__}")
    if progress is True:
        progress = _print_progress
    elif progress is False:
        progress = None
    elif progress is not None and not callable(progress):
        raise ValueError(f"progress: expected a callable, True, False or None, got {type(progress).__name__}")
    if stop is not None and not callable(stop):
        raise ValueError(f"stop: expected a callable or None, got {type(stop).__name__}")
    if not isinstance(history, (bool, np.bool_)):
        raise ValueError(f"history: expected True or False, got {type(history).__name__}")
    for name, v in (("restarts", restarts), ("seed", seed), ("chunk", chunk)):
        if v is not None and (isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, np.integer))):
            raise ValueError(f"{name}: expected an integer, got {type(v).__name__}")
    if chunk is not None and chunk < 1:
        raise ValueError(f"chunk: must be >= 1, got {chunk}")
    from graspjax.sharding import MODES, StepRunner, resolve_devices

    if sharding not in MODES:
        raise ValueError(f"sharding: expected one of {', '.join(MODES)}, got {sharding!r}")
    devs = resolve_devices(devices)
    if restarts is not None or seed is not None:
        cfg = cfg.replace(sweep={"restarts": cfg.sweep.restarts if restarts is None else int(restarts),
                                 "seed": cfg.sweep.seed if seed is None else int(seed)})
    t_start = time.perf_counter()
    prob = build_problem(cfg, synergies=synergies)
    n = cfg.sweep.restarts
    x0, q0, wrist0 = initial_guesses(prob, cfg, n, cfg.sweep.seed)
    t_setup = time.perf_counter() - t_start  # the problem's arrays and the random starts (host side)
    settings = settings_from_config(cfg, history)
    chunk = min(n, 256) if chunk is None else min(int(chunk), n)
    n_chunks = math.ceil(n / chunk)
    pad = n_chunks * chunk - n
    x0_padded = np.concatenate([x0, np.repeat(x0[-1:], pad, axis=0)]) if pad else x0
    store, loaded = None, {}
    if checkpoint is not None:
        from graspjax.checkpoint import ChunkStore, array_digest, build_id
        from graspjax.config import config_to_dict

        fingerprint = {"config": config_to_dict(cfg), "restarts": n, "chunk": chunk, "history": bool(history),
                       "problem_sha256": array_digest(*jax.tree.leaves(prob)),
                       "x0_sha256": array_digest(x0, q0, wrist0), "build": build_id()}
        if sharding == "spmd" and len(devs) > 1:  # its chunks differ from one-device chunks
            fingerprint["spmd"] = True
        store = ChunkStore(checkpoint, fingerprint, n_chunks)
        loaded = store.load()
        if jax.process_index() == 0:
            store.begin()
    results = dict(loaded)
    runner, t_compile = None, 0.0
    feasible_so_far, best_so_far = 0, math.inf

    def tally(k, arrays):
        nonlocal feasible_so_far, best_so_far
        valid = slice(0, chunk - (pad if k == n_chunks - 1 else 0))
        ok = arrays["check_feasible"][valid] & ALStatus.feasible(arrays["status"][valid])
        feasible_so_far += int(ok.sum())
        if ok.any():
            best_so_far = min(best_so_far, float(np.min(arrays["objective"][valid][ok])))

    for k in sorted(loaded):
        tally(k, loaded[k])
    pending = [k for k in range(n_chunks) if k not in loaded]
    D = len(devs)
    for s in range(0, len(pending), D):
        ks = pending[s:s + D]
        slots = ks + [ks[-1]] * (D - len(ks))  # a short last step repeats its last chunk (discarded)
        x_step = np.concatenate([x0_padded[k * chunk:(k + 1) * chunk] for k in slots]).astype(prob.mu.dtype)
        if runner is None:
            t0 = time.perf_counter()
            static, numbers = _split_settings(settings, prob.mu.dtype)
            runner = StepRunner(functools.partial(_solve_packed, settings=static),
                                lambda p, x: _compiled_program(p, static, x), devs, sharding)
            runner.compile((prob, numbers), jnp.asarray(x_step[:chunk]))
            t_compile = time.perf_counter() - t0
        for k, out in zip(ks, runner(x_step)):
            arrays = _chunk_arrays(out)
            if store is not None and jax.process_index() == 0:  # several hosts: process 0 writes
                store.save(k, arrays)
            results[k] = arrays
            tally(k, arrays)
        if progress is not None:
            progress(min(len(results) * chunk, n), n, feasible_so_far, best_so_far)
        if stop is not None and s + D < len(pending) and stop():
            break
    outputs = []
    for k in range(n_chunks):  # the finished chunks from the first on
        if k not in results:
            break
        outputs.append(results[k])
    t_total = time.perf_counter() - t_start
    n_done = min(len(outputs) * chunk, n)

    def cat(key):
        return np.concatenate([o[key] for o in outputs])[:n_done]

    res_status = cat("status")
    checks = GraspChecks(*(cat(f"check_{k}") for k in GraspChecks._fields))
    feasible = checks.feasible & ALStatus.feasible(res_status)
    objective = cat("objective")
    best = int(np.argmin(np.where(feasible, objective, np.inf))) if feasible.any() else -1
    R_c = cat("ev_R_world_contact")
    f = cat("ev_f")
    hist, hist_len = None, None
    if history:
        comps = cat("history_components")
        hist = {"objective": cat("history_objective"), "violation": cat("history_violation")}
        hist.update({name: comps[..., i] for i, name in enumerate(COMPONENTS)})
        hist_len = cat("history_length")
    return SweepResult(
        config=cfg, x=cat("x"), x0=x0[:n_done], q=cat("ev_q"), wrist=cat("ev_wrist"), q0=q0[:n_done],
        wrist0=wrist0[:n_done], p_world_contact=cat("ev_p_world_contact"), R_world_contact=R_c, f=f,
        f_world=np.einsum("bcij,bcj->bci", R_c, f), objective=objective, components=cat("components"),
        violation=cat("violation"), status=res_status, outer_iterations=cat("outer_iterations"),
        inner_iterations=cat("inner_iterations"), checks=checks, feasible=feasible, best=best, history=hist,
        history_length=hist_len,
        timings={"setup_s": t_setup, "compile_s": t_compile, "solve_s": t_total - t_setup - t_compile, "total_s": t_total},
        complete=n_done == n, devices=tuple(str(d) for d in devs), sharding=sharding,
    )


# --- the MJX contact check of a sweep (stage "checks") -----------------------------------------------


@_float64
def apply_contact_check(result: SweepResult, hand_mjx=None) -> SweepResult:
    """Pass a sweep's grasps through the MJX contact check (:func:`graspjax.check_contacts`).

    Every restart is checked (one jitted, vmapped call); lanes that fail get the status
    "collision" (``contact_check["collision"]``), ``feasible`` becomes analytically feasible
    *and* collision-free in MJX, and ``best`` is re-chosen among those. Parameters from
    ``result.config.contact_check``.

    Args:
      result: a :class:`SweepResult` with non-penetration on and fingertip spheres (> 0).
      hand_mjx: optional prebuilt :class:`graspjax.mjx_check.HandMJX` for this hand and object.
    Returns:
      a new :class:`SweepResult`.
    Raises:
      ValueError for a reproduction-mode sweep (point fingertips) or an unsupported pair
      (``contact_check.unsupported = "raise"``).
    """
    import time

    from graspjax import mjx_check

    cfg = result.config
    if result.contact_check is not None:
        raise ValueError("result: the contact check was already applied")
    cc = cfg.contact_check
    t0 = time.perf_counter()
    prob = build_problem(cfg)
    if hand_mjx is None:
        hand_mjx = mjx_check.make_hand_mjx(prob.hand, prob.obj, unsupported=cc.unsupported,
                                           report_range=cc.report_range, penetration_tol=cc.penetration_tol,
                                           tip_gap_tol=cc.tip_gap_tol)
    report = jax.device_get(mjx_check.check_contacts(hand_mjx, prob.obj, result.q, result.wrist))
    report = mjx_check.ContactReport(*(np.asarray(a) for a in report))
    collision = ~report.passed
    feasible = np.asarray(result.feasible) & report.passed
    best = int(np.argmin(np.where(feasible, result.objective, np.inf))) if feasible.any() else -1
    info = {"report": report, "collision": collision, "feasible_analytic": np.asarray(result.feasible),
            "analytic_pairs": [list(p) for p in hand_mjx.analytic_pairs],
            "timings": {"check_s": time.perf_counter() - t0}}
    return result._replace(feasible=feasible, best=best, contact_check=info)
