"""Forward and inverse kinematics and the hand Jacobian (thesis §2.1.1, Appendix A).

Every function here is pure and jittable and is batched over any leading axes of its array
arguments (the core is written for one hand posture and mapped with ``jnp.vectorize``; leading
axes of ``q`` and ``wrist`` broadcast against each other). The hand model is not batched: vmap
over it yourself when you need a batch of hands.

Frames: {N} the world, {W} the wrist, {b_i} finger bases, {0..3} the modified-DH joint frames,
{E} the fingertip, {C_i} the contact frames [n̂ t̂ ô] with n̂ pointing INTO the object.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from graspjax._validation import as_array, check_choice, check_rotations, vectorize
from graspjax.model import mjcf_kinematics
from graspjax.model.hand import HandModel
from graspjax.model.mjcf_hand import MJCFHand
from graspjax.model.rotations import (  # noqa: F401 (re-exported: the public names and the helpers other modules use)
    _homogeneous,
    _mm,
    _mv,
    _rot_x,
    _rot_y,
    _rot_z,
    _rotation_xyz_fixed_host,
    rotation_xyz_fixed,
    wrist_transform,
)
from graspjax.solvers.linalg import full_precision

__all__ = [
    "rotation_xyz_fixed",
    "wrist_transform",
    "dh_transform",
    "expand_coupling",
    "link_frames",
    "fingertip_frames",
    "fingertip_positions",
    "IKSolution",
    "inverse_kinematics",
    "finger_inverse_kinematics",
    "hand_jacobian",
    "CONTACT_MODELS",
]

CONTACT_MODELS = ("hard", "soft", "frictionless")
# Index of each frame in the output of :func:`link_frames`.
FRAME_BASE, FRAME_J0, FRAME_J1, FRAME_J2, FRAME_J3, FRAME_TIP = range(6)


# --- elementary transforms -----------------------------------------------------------------


def dh_transform(alpha: jax.Array, a: jax.Array, theta: jax.Array, d: jax.Array) -> jax.Array:
    """Modified (Craig) DH link transform T_{j-1,j} = RotX(α) TransX(a) RotZ(θ) TransZ(d).

    All arguments broadcast; returns (..., 4, 4).
    """
    alpha, a, theta, d = jnp.broadcast_arrays(alpha, a, theta, d)
    ca, sa, ct, st = jnp.cos(alpha), jnp.sin(alpha), jnp.cos(theta), jnp.sin(theta)
    z, o = jnp.zeros_like(a), jnp.ones_like(a)
    rows = [
        jnp.stack([ct, -st, z, a], -1),
        jnp.stack([st * ca, ct * ca, -sa, -sa * d], -1),
        jnp.stack([st * sa, ct * sa, ca, ca * d], -1),
        jnp.stack([z, z, z, o], -1),
    ]
    return jnp.stack(rows, -2)


def expand_coupling(q: jax.Array) -> jax.Array:
    """Joint angles of all four joints per finger from the actuated ones (1:1 coupling q3 = q2).

    Args:
      q: (..., 3 nf) actuated angles (q0, q1, q2) finger by finger [rad].
    Returns:
      (..., nf, 4) angles (q0, q1, q2, q3 = q2).
    """
    qf = q.reshape(q.shape[:-1] + (q.shape[-1] // 3, 3))
    return jnp.concatenate([qf, qf[..., 2:3]], axis=-1)


# --- forward kinematics ----------------------------------------------------------------------


def _link_frames_core(hand: HandModel, q: jax.Array, wrist: jax.Array) -> jax.Array:
    T_world_wrist = _homogeneous(rotation_xyz_fixed(wrist[3:]), wrist[:3])
    theta = hand.dh_theta + jnp.concatenate([expand_coupling(q), jnp.zeros((hand.n_fingers, 1), q.dtype)], -1)
    T_links = dh_transform(hand.dh_alpha, hand.dh_a, theta, hand.dh_d)  # (nf, 5, 4, 4)
    T = _mm(jnp.broadcast_to(T_world_wrist, hand.T_wrist_base.shape), hand.T_wrist_base)  # T_world_base
    frames = [T]
    for j in range(5):
        T = _mm(T, T_links[:, j])
        frames.append(T)
    return jnp.stack(frames, axis=1)  # (nf, 6, 4, 4)


def _finger_geometry_core(hand: HandModel, q: jax.Array, wrist: jax.Array):
    """Joint origins, joint axes and tips of every finger in {N}, in closed form.

    Equivalent to the DH chain of :func:`link_frames` for the finger structure that
    :func:`graspjax.make_hand` enforces, at a fraction of its cost: in {b_i} the tip is
    t = r u + z ẑ with u = (cos q0, sin q0, 0) and r + i z the planar chain of
    :func:`_planar_fk`; joint 0 turns about ẑ_b, joints 1-3 about (sin q0, -cos q0, 0).

    Returns:
      origins (nf, 4, 3): ζ_0 = ζ_1 (the base), ζ_2, ζ_3 and the tip E;
      axes (nf, 4, 3): ẑ_0 ... ẑ_3.
    """
    R_world_wrist = rotation_xyz_fixed(wrist[3:])
    R_world_base = _mm(jnp.broadcast_to(R_world_wrist, (hand.n_fingers, 3, 3)), hand.T_wrist_base[:, :3, :3])
    p_world_base = _mv(jnp.broadcast_to(R_world_wrist, (hand.n_fingers, 3, 3)), hand.T_wrist_base[:, :3, 3]) + wrist[None, :3]
    qf = q.reshape(hand.n_fingers, 3)
    q0, q1, q2 = qf[:, 0], qf[:, 1], qf[:, 2]
    l1, l2, l3 = hand.dh_a[:, 2], hand.dh_a[:, 3], hand.dh_d[:, 4]
    zero, one = jnp.zeros_like(q0), jnp.ones_like(q0)
    u = jnp.stack([jnp.cos(q0), jnp.sin(q0), zero], -1)
    e_z = jnp.stack([zero, zero, one], -1)
    a_flex = jnp.stack([jnp.sin(q0), -jnp.cos(q0), zero], -1)
    angles = jnp.stack([q1, q1 + q2, q1 + 2 * q2], -1)  # (nf, 3): the three planar links
    lengths = jnp.stack([l1, l2, l3], -1)
    steps = lengths[:, :, None] * (jnp.cos(angles)[:, :, None] * u[:, None, :] + jnp.sin(angles)[:, :, None] * e_z[:, None, :])
    p_base = jnp.concatenate([jnp.zeros((hand.n_fingers, 1, 3), q.dtype), jnp.cumsum(steps, axis=1)], axis=1)
    origins = jnp.sum(R_world_base[:, None, :, :] * p_base[:, :, None, :], -1) + p_world_base[:, None, :]
    axes_base = jnp.stack([e_z, a_flex, a_flex, a_flex], axis=1)
    axes = jnp.sum(R_world_base[:, None, :, :] * axes_base[:, :, None, :], -1)
    return origins, axes


def _check_q(hand: HandModel, q) -> jax.Array:
    return as_array("q", q, (hand.n_q,))


@full_precision
def link_frames(hand: HandModel, q: jax.Array, wrist: jax.Array) -> jax.Array:
    """World frames of every finger link (thesis eq. A.1).

    Args:
      hand: the hand model.
      q: (..., nq) actuated joint angles [rad], docs/model.md §2 order.
      wrist: (..., 6) wrist pose (x, y, z, α, β, γ).
    Returns:
      T_world_frames: (..., nf, 6, 4, 4); along axis -3 the frames are
      (base {b_i}, joint 0, joint 1, joint 2, joint 3, tip {E}). Joint j rotates about the z
      axis of its frame, at its origin.
    """
    q = _check_q(hand, q)
    wrist = as_array("wrist", wrist, (6,))
    return vectorize(lambda q_, w_: _link_frames_core(hand, q_, w_), "(n),(6)->(f,k,4,4)", q, wrist)


@full_precision
def fingertip_frames(hand: HandModel, q: jax.Array, wrist: jax.Array) -> jax.Array:
    """T_world_tip of each fingertip frame {E_i}: (..., nf, 4, 4)."""
    return link_frames(hand, q, wrist)[..., FRAME_TIP, :, :]


@full_precision
def fingertip_positions(hand: HandModel, q: jax.Array, wrist: jax.Array) -> jax.Array:
    """Fingertip points E_i in the world frame (thesis eq. 2.1, A.1).

    With a non-zero ``hand.fingertip_radius`` this is the centre of the fingertip sphere; the
    contact point on a surface with inward normal n̂ is E + r n̂.

    Args:
      hand: the hand model.
      q: (..., nq) actuated joint angles [rad].
      wrist: (..., 6) wrist pose.
    Returns:
      p_world_tip: (..., nf, 3) [m].

    A hand read from an MJCF file (:class:`graspjax.model.mjcf_hand.MJCFHand`) gives its tip sites,
    :func:`graspjax.model.mjcf_kinematics.tip_positions` (docs/adding-a-hand.md).
    """
    if isinstance(hand, MJCFHand):
        return mjcf_kinematics.tip_positions(hand, q, wrist)
    q = _check_q(hand, q)
    wrist = as_array("wrist", wrist, (6,))
    return vectorize(lambda q_, w_: _finger_geometry_core(hand, q_, w_)[0][:, 3], "(n),(6)->(f,3)", q, wrist)


# --- inverse kinematics ----------------------------------------------------------------------


class IKSolution(NamedTuple):
    """Result of :func:`inverse_kinematics`.

    Attributes:
      q: (..., nq) joint angles; always finite. Where a target is out of reach, the angles of
        the nearest point along the solution branch (clipped), not a solution.
      reachable: (..., nf) bool, the target lies in the workspace of the unlimited finger
        (on the flexion branch q2 ∈ (0, π)) and the solution reproduces it.
      within_limits: (..., nf) bool, ``reachable`` and all three angles within the joint
        limits (to ``limit_tol``).
      position_error: (..., nf) distance between FK(q) and the target [m].
    """

    q: jax.Array
    reachable: jax.Array
    within_limits: jax.Array
    position_error: jax.Array


def _planar_fk(q1, q2, l1, l2, l3):
    """Planar chain of one finger in joint-1 coordinates: angles q1, q1 + q2, q1 + 2 q2."""
    r = l1 * jnp.cos(q1) + l2 * jnp.cos(q1 + q2) + l3 * jnp.cos(q1 + 2 * q2)
    z = l1 * jnp.sin(q1) + l2 * jnp.sin(q1 + q2) + l3 * jnp.sin(q1 + 2 * q2)
    return r, z


def _safe_sqrt(x):
    """sqrt(max(x, 0)) with a finite (zero) derivative where x <= 0: out-of-reach targets give
    finite IK gradients (the grasp optimizer differentiates through IK, thesis ch. 4a)."""
    pos = x > 0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, x, 1.0)), 0.0)


def _finger_ik_core(p_base, l1, l2, l3):
    """Closed-form IK of one finger in its base frame (Appendix A.2, eqs. A.5-A.37).

    The tip in {b} is (r cos q0, r sin q0, z) with r + i z = e^{i q1} (l1 + l2 e^{i q2} +
    l3 e^{2 i q2}) (the coupling q3 = q2). Hence q0 = atan2(py, px) (A.12-A.13), and
    |r + i z|^2 = ρ^2 gives the quadratic K3 c^2 + K2 c + K1 = 0 in c = cos q2 (A.26) with
    K3 = 4 l1 l3, K2 = 2 l2 (l1 + l3), K1 = l1^2 + l2^2 + l3^2 - 2 l1 l3 - ρ^2. (The thesis'
    A.24 prints K2 = 2 l1^2 + 2 l1 l2; for its l2 = l3 the correct value is 2 l1 l2 + 2 l2^2.)
    q1 is the angle of (r, z) minus the angle of the planar chain at q1 = 0 (A.29-A.37).
    """
    px, py, pz = p_base[..., 0], p_base[..., 1], p_base[..., 2]
    # A.13: q0 = atan(py / px), i.e. the azimuth folded into (-π/2, π/2]; the planar reach r is
    # then signed (a strongly flexed finger puts its tip behind the base axis, r < 0).
    sign = jnp.where(px >= 0, 1.0, -1.0).astype(p_base.dtype)
    q0 = jnp.arctan2(sign * py, sign * px)
    r = px * jnp.cos(q0) + py * jnp.sin(q0)
    rho2 = r * r + pz * pz
    K3 = 4 * l1 * l3
    K2 = 2 * l2 * (l1 + l3)
    K1 = l1 * l1 + l2 * l2 + l3 * l3 - 2 * l1 * l3 - rho2
    disc = K2 * K2 - 4 * K3 * K1
    c = (-K2 + _safe_sqrt(disc)) / (2 * K3)
    in_range = (disc >= 0) & (c <= 1.0) & (c >= -1.0)
    c = jnp.clip(c, -1.0, 1.0)
    q2 = jnp.arctan2(_safe_sqrt(1.0 - c * c), c)
    # One Newton step on g(q2) = |chain(q2)|^2 - ρ^2 in angle space: the quadratic formula loses
    # digits to cancellation near the limits (c -> 1); this restores full precision.
    g = l1 * l1 + l2 * l2 + l3 * l3 + 2 * l2 * (l1 + l3) * jnp.cos(q2) + 2 * l1 * l3 * jnp.cos(2 * q2) - rho2
    dg = -2 * l2 * (l1 + l3) * jnp.sin(q2) - 4 * l1 * l3 * jnp.sin(2 * q2)
    safe = in_range & (jnp.abs(dg) > 1e-3 * (l1 + l2 + l3) ** 2)
    q2 = q2 - jnp.where(safe, g / jnp.where(safe, dg, 1.0), 0.0)
    c = jnp.cos(q2)
    chain_r = l1 + l2 * c + l3 * jnp.cos(2 * q2)
    chain_z = l2 * jnp.sin(q2) + l3 * jnp.sin(2 * q2)
    q1 = jnp.arctan2(pz, r) - jnp.arctan2(chain_z, chain_r)
    q1 = jnp.arctan2(jnp.sin(q1), jnp.cos(q1))  # wrap to (-π, π]
    return jnp.stack([q0, q1, q2], -1), in_range


def _default_limit_tol(dtype) -> float:
    """1e-9 rad in float64; in float32 IK∘FK errs by ~1e-6 rad, so allow 1e-4 rad (0.006°)."""
    return 1e-9 if jnp.finfo(dtype).eps < 1e-10 else 1e-4


@full_precision
def finger_inverse_kinematics(hand: HandModel, p_base_tip: jax.Array, *, limit_tol: float | None = None) -> IKSolution:
    """Per-finger closed-form inverse kinematics in the finger base frames (Appendix A.2).

    Args:
      hand: the hand model.
      p_base_tip: (..., nf, 3) target tip points E_i, each in its own base frame {b_i} [m].
      limit_tol: tolerance [rad] on the joint limits for ``within_limits`` (default 1e-9 in
        float64, 1e-4 in float32).
    Returns:
      :class:`IKSolution` (its ``q`` stacks the fingers in the order of ``q``).
    """
    p = as_array("p_base_tip", p_base_tip, (hand.n_fingers, 3))
    limit_tol = _default_limit_tol(p.dtype) if limit_tol is None else limit_tol
    l1, l2, l3 = hand.dh_a[:, 2], hand.dh_a[:, 3], hand.dh_d[:, 4]

    def core(p_):
        qf, in_range = _finger_ik_core(p_, l1, l2, l3)
        r, z = _planar_fk(qf[:, 1], qf[:, 2], l1, l2, l3)
        p_fk = jnp.stack([r * jnp.cos(qf[:, 0]), r * jnp.sin(qf[:, 0]), z], -1)
        err = jnp.linalg.norm(p_fk - p_, axis=-1)
        scale = l1 + l2 + l3
        reachable = in_range & (err <= 1e-6 * scale)
        lo = hand.q_min.reshape(-1, 3) - limit_tol
        hi = hand.q_max.reshape(-1, 3) + limit_tol
        within = reachable & jnp.all((qf >= lo) & (qf <= hi), axis=-1)
        return qf.reshape(-1), reachable, within, err

    q, reachable, within, err = vectorize(core, "(f,3)->(n),(f),(f),(f)", p)
    return IKSolution(q, reachable, within, err)


@full_precision
def inverse_kinematics(
    hand: HandModel,
    p_world_tip: jax.Array,
    wrist: jax.Array,
    *,
    limit_tol: float | None = None,
) -> IKSolution:
    """Joint angles placing every fingertip E_i at a world point, for a given wrist pose.

    The targets are mapped into each finger base frame, (N_T_W W_T_bi)^{-1} (eq. A.4), and
    solved in closed form by :func:`finger_inverse_kinematics`. To place a spherical fingertip
    of radius r on a contact point c with inward normal n̂, pass ``c - r n̂``.

    Args:
      hand: the hand model.
      p_world_tip: (..., nf, 3) targets [m].
      wrist: (..., 6) wrist pose.
      limit_tol: tolerance [rad] on the joint limits for ``within_limits`` (default 1e-9 in
        float64, 1e-4 in float32).
    Returns:
      :class:`IKSolution`; ``q`` is finite even where a target is unreachable.
    """
    p = as_array("p_world_tip", p_world_tip, (hand.n_fingers, 3))
    wrist = as_array("wrist", wrist, (6,))

    def to_base(p_, w_):
        T_world_wrist = _homogeneous(rotation_xyz_fixed(w_[3:]), w_[:3])
        T_world_base = _mm(jnp.broadcast_to(T_world_wrist, hand.T_wrist_base.shape), hand.T_wrist_base)
        R, t = T_world_base[:, :3, :3], T_world_base[:, :3, 3]
        return jnp.sum(R * (p_ - t)[:, :, None], axis=1)  # R^T (p - t)

    p_base = vectorize(to_base, "(f,3),(6)->(f,3)", p, wrist)
    return finger_inverse_kinematics(hand, p_base, limit_tol=limit_tol)


# --- hand Jacobian -----------------------------------------------------------------------------


def _hand_jacobian_core(hand, q, wrist, R_world_contact, p_world_contact, contact):
    points, z_axes = _finger_geometry_core(hand, q, wrist)  # ζ_0 = ζ_1, ζ_2, ζ_3, E; ẑ_0..ẑ_3
    origins = jnp.concatenate([points[:, :1], points[:, :3]], axis=1)  # (nf, 4, 3) ζ_j
    lever = p_world_contact[:, None, :] - origins  # c_i - ζ_j
    v = jnp.cross(z_axes, lever)  # = S(c_i - ζ_j)ᵀ ẑ_j, eq. 2.12 (translational rows)
    # 1:1 coupling: the column of the actuated q2 is the sum of the columns of joints 2 and 3.
    v = jnp.stack([v[:, 0], v[:, 1], v[:, 2] + v[:, 3]], axis=1)  # (nf, 3 joints, 3 xyz)
    w = jnp.stack([z_axes[:, 0], z_axes[:, 1], z_axes[:, 2] + z_axes[:, 3]], axis=1)
    # J̃_i = R̄_iᵀ Z_i (eq. 2.15), then keep the rows of the contact model (eq. 2.20).
    v_c = jnp.sum(R_world_contact[:, None, :, :] * v[:, :, :, None], axis=2).transpose(0, 2, 1)  # (nf, n t o, joints)
    if contact == "hard":
        blocks = v_c
    elif contact == "soft":
        w_n = jnp.sum(R_world_contact[:, None, :, 0] * w, axis=-1)[:, None, :]
        blocks = jnp.concatenate([v_c, w_n], axis=1)
    else:  # frictionless
        blocks = v_c[:, :1, :]
    nf, m, _ = blocks.shape
    eye = jnp.eye(nf, dtype=blocks.dtype)
    return (blocks[:, :, None, :] * eye[:, None, :, None]).reshape(nf * m, nf * 3)


@full_precision
def hand_jacobian(
    hand: HandModel,
    q: jax.Array,
    wrist: jax.Array,
    R_world_contact: jax.Array,
    p_world_contact: jax.Array | None = None,
    contact: str = "hard",
) -> jax.Array:
    """Geometric hand Jacobian in contact frames, coupling folded in (eqs. 2.12-2.20).

    Column j of Z_i holds S(c_i - ζ_j)ᵀ ẑ_j = ẑ_j × (c_i - ζ_j) (translational part) and ẑ_j
    (rotational part) for the joints of finger i; J̃_i = R̄_iᵀ Z_i and J = H J̃. With the 1:1
    coupling the column of the actuated q2 is the sum of the columns of joints 2 and 3. Contact
    i is made by finger i (one fingertip contact per finger), so J is block diagonal.

    Args:
      hand: the hand model.
      q: (..., nq) joint angles [rad].
      wrist: (..., 6) wrist pose.
      R_world_contact: (..., nf, 3, 3) contact frames, columns [n̂ t̂ ô], n̂ into the object.
      p_world_contact: (..., nf, 3) contact points [m]; default E_i + r n̂_i (the fingertip
        point, or the sphere's contact point for a fingertip radius r).
      contact: "hard" (3 rows per contact: n, t, o velocity), "soft" (adds the angular velocity
        about n̂) or "frictionless" (normal velocity only).
    Returns:
      J: (..., m nf, nq) with m = 3, 4 or 1 rows per contact; 15 x 15 for the hard-finger
      DLR/HIT II grasp.
    """
    check_choice("contact", contact, CONTACT_MODELS)
    if isinstance(hand, MJCFHand):  # a hand from a file: the same rows from its tree (docs/adding-a-hand.md)
        return mjcf_kinematics.contact_jacobian(hand, q, wrist, R_world_contact, p_world_contact, contact)
    q = _check_q(hand, q)
    wrist = as_array("wrist", wrist, (6,))
    R = as_array("R_world_contact", R_world_contact, (hand.n_fingers, 3, 3))
    check_rotations("R_world_contact", R)
    if p_world_contact is None:

        def core(q_, w_, R_):
            p_tip = _finger_geometry_core(hand, q_, w_)[0][:, 3]
            p_ = p_tip + hand.fingertip_radius * R_[:, :, 0]
            return _hand_jacobian_core(hand, q_, w_, R_, p_, contact)

        return vectorize(core, "(n),(6),(f,3,3)->(r,n)", q, wrist, R)
    p = as_array("p_world_contact", p_world_contact, (hand.n_fingers, 3))
    return vectorize(
        lambda q_, w_, R_, p_: _hand_jacobian_core(hand, q_, w_, R_, p_, contact),
        "(n),(6),(f,3,3),(f,3)->(r,n)",
        q,
        wrist,
        R,
        p,
    )
