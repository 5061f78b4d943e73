"""The formulations of whole-grasp optimization (thesis ch. 4a, 4b, 5, 6): decision vector -> grasp -> objective and constraints.

One decode function per formulation, registered in :data:`FORMULATIONS`; :func:`evaluate_grasp` adds
the rows all formulations share.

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

Common constraints: Coulomb cones √(ft² + fo²) <= μ fn (eqs. 4.5, 4.11, smoothed by 1e-8 N under the
root, which only tightens them); the thesis' finger succession (the set S of eqs. 4.7, 4.14): neighbouring contacts
of index, middle, ring, pinky ordered along the hand's spread axis (wrist y) at least
``finger_gap`` apart, the thumb's contact at least ``finger_gap`` from every other; and, when
``non_penetration`` is on (the default), the clearances of :mod:`graspjax.clearance`: every link
capsule, the mounts and the palm box outside the object, the fingers' capsules clear of each
other and of the palm. With it off, results satisfy only the thesis' constraints -- links may
pass through the object (docs/model.md §5, "Caution") -- and are reported as a reproduction.

Disturbances (``[objective] disturbance`` = wD > 0; graspjax's addition, not in the thesis): x
ends with a block (λ_1 … λ_6, t) (δσ_k for "synergy"; not for "bilevel"), one force
parametrization per push w_k of the physics test (:func:`graspjax.push_wrenches`:
m × ``disturbance_accel`` along ±x, ±y, ±z) with its own cones, the rows F(f_k) - t <= 0, and
z gains wD t: at a solution t is the largest of the pushes' optimal F (components[3], "F_push").

All lengths in the constraints are divided by ``LENGTH_SCALE`` (1 cm) and forces by 1 N, so the
solver tolerance applies to comparable numbers; :func:`graspjax.check_grasps` re-checks every returned
grasp independently in SI units.
"""

from __future__ import annotations

import functools
from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp

from graspjax.grasp.clearance import clearance_vector, clearances
from graspjax.grasp.contacts import contact_frames, grasp_matrix, hand_object_jacobian
from graspjax.grasp.forces import solve_gfo
from graspjax.grasp.metrics import log_manipulability, task_compatibility
from graspjax.model.kinematics import (
    fingertip_positions,
    hand_jacobian,
    inverse_kinematics,
    rotation_xyz_fixed,
)
from graspjax.model.objects import Box, Cylinder
from graspjax.model.surfaces import signed_distance, surface_frame, surface_normal
from graspjax.model.synergies import synergy_force_terms
from graspjax.optimize.problem import (
    _CONE_SMOOTHING,
    LENGTH_SCALE,
    RIM_MARGIN,
    SYNERGY_TASK_EPS,
    GraspEvaluation,
    GraspProblem,
)
from graspjax.solvers import linalg as _linalg
from graspjax.solvers.linalg import full_precision
from graspjax.verify.mjx_check import clearance_distances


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
    r = tip_radius(prob.hand)  # (nc, 1) or (1, 1)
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
    return p_c, R_c, (sd - r[:, 0]) / LENGTH_SCALE


class Decoded(NamedTuple):
    """What a formulation's decision vector means: the grasp it encodes and its own constraints."""

    lam: jax.Array  # (m,) force parameters: λ (3 nc, eq. 4.1) or δσ (ns, eq. 5.5); empty for "bilevel"
    q: jax.Array  # (nq,) joint angles
    wrist: jax.Array  # (6,) wrist pose
    tips: jax.Array  # (nc, 3) fingertip sphere centres E_i
    p_c: jax.Array  # (nc, 3) contact points
    R_c: jax.Array  # (nc, 3, 3) contact frames [n̂ t̂ ô]
    h_parts: list  # the formulation's equality rows (scaled)
    g_parts: list  # the formulation's inequality rows (scaled)


def _decode_surface(prob: GraspProblem, x) -> Decoded:
    """4a (and "bilevel", which has no λ): x = (λ, s, w); c = s(coords) on ∂O, q = IK(c - r n̂, w)
    (eq. 4.2), with FK∘IK = tip and the joint limits as constraints (eq. 4.4)."""
    hand = prob.hand
    nc = hand.n_fingers
    off = 3 * nc if prob.formulation == "surface" else 0
    lam = x[:off]
    coords = _split_coords(x[off:], nc)
    wrist = x[off + 2 * nc:]
    p_c, R_c = surface_frame(prob.obj, coords)
    tips = p_c - hand.fingertip_radius * R_c[:, :, 0]
    q = inverse_kinematics(hand, tips, wrist).q
    h = [((fingertip_positions(hand, q, wrist) - tips) / LENGTH_SCALE).reshape(-1)]
    return Decoded(lam, q, wrist, tips, p_c, R_c, h, [hand.q_min - q, q - hand.q_max])


def _decode_joint(prob: GraspProblem, x) -> Decoded:
    """4b and 6: x = (λ, q, w); the tips E(q, w) by FK on ∂O (eq. 4.13); the joint limits are bounds."""
    hand = prob.hand
    nc, nq = hand.n_fingers, hand.n_q
    lam = x[: 3 * nc]
    q = x[3 * nc: 3 * nc + nq]
    wrist = x[3 * nc + nq:]
    tips = fingertip_positions(hand, q, wrist)
    p_c, R_c, on_surface = _contacts_from_tips(prob, tips)
    return Decoded(lam, q, wrist, tips, p_c, R_c, [on_surface], [])


def _decode_synergy(prob: GraspProblem, x) -> Decoded:
    """Ch. 5: x = (δσ, σ, w); q = q̄ + Wᵀσ (eq. 5.1), tips by FK on ∂O, the joint limits on q(σ)."""
    hand = prob.hand
    ns = prob.W.shape[0]
    dsigma = x[:ns]
    sigma = x[ns: 2 * ns]
    wrist = x[2 * ns:]
    q = prob.q_mean + prob.W.T @ sigma
    tips = fingertip_positions(hand, q, wrist)
    p_c, R_c, on_surface = _contacts_from_tips(prob, tips)
    return Decoded(dsigma, q, wrist, tips, p_c, R_c, [on_surface], [hand.q_min - q, q - hand.q_max])


def _pinv_force_map(prob: GraspProblem, G, J):
    """f(w, λ) = G†(-w) + (I - G†G) λ (eqs. 4.1, 6.1)."""
    return functools.partial(_pinv_forces, G)


def _synergy_force_map(prob: GraspProblem, G, J):
    """f(w, δσ) = G_K^R(-w) + F_s δσ with F_s = (I - G_K^R G) K J Wᵀ (eqs. 5.3-5.5, 6.12-6.14)."""
    GR, Fs = synergy_force_terms(G, J, prob.W, prob.stiffness)

    def forces(w, ds):
        return GR @ (-w) + Fs @ ds

    return forces


class Formulation(NamedTuple):
    """One formulation: how x decodes to a grasp, and how its forces follow from (w, force
    parameters) -- ``None`` for the exact inner GFO of "bilevel"."""

    decode: Callable[[GraspProblem, jax.Array], Decoded]
    force_map: Callable | None
    needs_jacobian: bool = False  # J is needed even without the M and C objective terms


FORMULATIONS: dict[str, Formulation] = {
    "surface": Formulation(_decode_surface, _pinv_force_map),
    "joint": Formulation(_decode_joint, _pinv_force_map),
    "synergy": Formulation(_decode_synergy, _synergy_force_map, needs_jacobian=True),
    "bilevel": Formulation(_decode_surface, None),
}


@full_precision
def evaluate_grasp(prob: GraspProblem, x) -> GraspEvaluation:
    """The grasp, objective terms and constraints of one decision vector x (no batch axes).

    The formulation's decode function (:data:`FORMULATIONS`) gives the grasp and its own rows;
    the rows every formulation shares follow: the cylinder's rim rows, the cones (eqs. 4.5, 4.11), the
    disturbances, the finger succession (eqs. 4.7, 4.14) and the non-penetration clearances.
    """
    hand, obj = prob.hand, prob.obj
    nc = hand.n_fingers
    r = hand.fingertip_radius
    dtype = x.dtype
    form = FORMULATIONS[prob.formulation]
    x, x_push = x[: prob.n_base], x[prob.n_base:]
    lam, q, wrist, tips, p_c, R_c, h_parts, g_parts = form.decode(prob, x)
    h_parts, g_parts = list(h_parts), list(g_parts)

    if isinstance(obj, Cylinder):
        # contacts on the lateral surface, |h| <= height/2 - r - 1 mm (the fingertip sphere clear
        # of the rims, where the normal is undefined), as the thesis' (h, φ) parametrization implies
        # (eq. 4.2); without it 4b finds "grasps" that hook a fingertip over the rim and beat the
        # lateral-contact floor
        h_axis = (p_c - obj.position[None, :]) @ obj.rotation[:, 1]
        half = 0.5 * obj.height - r - RIM_MARGIN
        g_parts += [(h_axis - half) / LENGTH_SCALE, (-half - h_axis) / LENGTH_SCALE]
    if isinstance(obj, Box) and prob.face_contacts:
        # every fingertip centre projects into a face, face_margin from its edges: the sphere then
        # touches the face's interior and the contact normal is the face normal (at an edge or a
        # corner it tilts by up to atan μ and puts the force on its cone's edge; docs/model.md §8)
        g_parts.append(face_excess(obj, tips, prob.face_margin) / LENGTH_SCALE)
    G = grasp_matrix(p_c, None, obj.position, frames=R_c)
    J = None
    if prob.use_jacobian or form.needs_jacobian:
        J = hand_jacobian(hand, q, wrist, R_c, p_c)
    if form.force_map is None:
        f = solve_gfo(G, prob.w_ext, prob.mu).f.reshape(nc, 3)
    else:
        forces = form.force_map(prob, G, J)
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

    # finger succession (eqs. 4.7, 4.14): order along the wrist's y axis (index at +y) and spacing
    # (the row and the thumb per hand: prob.neighbours, prob.thumb)
    y_world_wrist = rotation_xyz_fixed(wrist[3:])[:, 1]
    for i, j in prob.neighbours:
        g_parts.append(jnp.reshape((prob.finger_gap - (p_c[i] - p_c[j]) @ y_world_wrist) / LENGTH_SCALE, (1,)))
    if prob.thumb >= 0:
        g_parts.append((prob.finger_gap - _safe_norm(_others(p_c, prob.thumb) - p_c[prob.thumb][None, :])) / LENGTH_SCALE)
    if prob.non_penetration and prob.mjx_clearance is not None:
        g_parts.append(-clearance_distances(prob.mjx_clearance, obj, q, wrist) / LENGTH_SCALE)
    elif prob.non_penetration:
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


def tip_radius(hand) -> jax.Array:
    """The fingertip radius as a column, (nc, 1) for a file hand's per-finger radii or (1, 1) for the
    built-in hand's one, so that ``tips + tip_radius(hand) * n`` broadcasts over (nc, 3)."""
    return jnp.reshape(hand.fingertip_radius, (-1, 1))


def _others(p, k: int):
    """The rows of p except row k (k static; a slice for the DLR/HIT II's thumb, row 0)."""
    return p[1:] if k == 0 else jnp.concatenate([p[:k], p[k + 1:]])


def face_excess(obj: Box, tips, margin):
    """(nc,) [m] per fingertip centre E_i: the second largest of |u_j| - h_j + margin over the box's
    axes j, u = R_Oᵀ(E_i - p_O) in the box frame. <= 0 exactly when at most one coordinate is beyond
    its half extent less the margin, i.e. E_i projects into a face at least ``margin`` from its
    edges (the touched face's own axis is the largest term)."""
    u = (tips - obj.position[None, :]) @ obj.rotation
    e = jnp.abs(u) - obj.half_extents[None, :] + margin
    return jnp.sum(e, axis=-1) - jnp.max(e, axis=-1) - jnp.min(e, axis=-1)


def _cone_rows(f, mu):
    """Coulomb cones √(ft² + fo²) - μ fn <= 0 per contact (eqs. 4.5, 4.11, smoothed by 1e-8 N)."""
    return jnp.sqrt(f[:, 1] ** 2 + f[:, 2] ** 2 + _CONE_SMOOTHING**2) - mu * f[:, 0]


def al_objective(x, prob):
    """(z, components, h, g) of one decision vector: the function :func:`graspjax.solvers.augmented_lagrangian.al_solve` minimizes."""
    ev = evaluate_grasp(prob, x)
    return ev.objective, ev.components, ev.h, ev.g
