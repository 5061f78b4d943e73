"""The squeeze before the physics test pushes: the servo targets that make the hand grip.

"internal" (the default): targets q + Jᵀ f_int / kp with f_int = c ½ Σ_k f_k*, f_k* the exact-cone
GFO optimum of push k at the grasp contacts, so that G f_int = 0 and f_int lies in the cones;
"normal": every fingertip target moved ``squeeze`` along its inward normal. The protocol, its
equations and its figures are in graspjax.verify.physics and docs/checks-and-physics.md."""

from __future__ import annotations

import functools
from typing import NamedTuple

import numpy as np

from graspjax.model.hand import HandModel
from graspjax.model.mjcf_hand import MJCFHand
from graspjax.model.kinematics import fingertip_positions
from graspjax.model.objects import PUSH_DIRECTIONS
from graspjax.model.surfaces import surface_normal
from graspjax.verify.mjcf import object_collision_geoms

__all__ = ["InternalSqueeze", "squeeze_targets", "internal_squeeze", "simulation_friction"]

_DIRECTION_VECTORS = PUSH_DIRECTIONS  # the rows of graspjax.push_wrenches, in DIRECTIONS' order


class InternalSqueeze(NamedTuple):
    """Outcome of :func:`internal_squeeze` (NumPy arrays, leading axis = grasp; B grasps, nf fingers).

    Attributes:
      targets: (B, nq) [rad] servo targets q + Jᵀ f_int / kp, clipped to the joint limits.
      f_int: (B, 3 nf) [N] the internal force c ½ Σ_k f_k*, contact frames (n, t, o) per finger.
      torque: (B, nq) [N m] Jᵀ f_int, the joint torques the servos are commanded.
      push_forces: (B, 6, 3 nf) [N] f_k*, the exact-cone GFO forces of the six pushes (NaN where
        the GFO has no solution).
      unresisted: (B, 6) bool: the GFO of that push has no solution (it and its opposite push are
        left out of f_int).
      wrench_residual: (B,) max |G f_int| [N, N m] (0 to rounding: internal).
      cone_margin: (B,) min_i (μ f_n,i - |f_t,i|) of f_int [N] (>= 0: inside the cones).
      clipped: (B,) bool: a target was clipped at a joint limit (the torque is then not Jᵀ f_int).
      p_world_contact: (B, nf, 3) [m]; R_world_contact: (B, nf, 3, 3): the contacts used.
    """

    targets: np.ndarray
    f_int: np.ndarray
    torque: np.ndarray
    push_forces: np.ndarray
    unresisted: np.ndarray
    wrench_residual: np.ndarray
    cone_margin: np.ndarray
    clipped: np.ndarray
    p_world_contact: np.ndarray
    R_world_contact: np.ndarray


def squeeze_targets(hand: HandModel, obj, q, wrist, squeeze: float) -> np.ndarray:
    """Servo targets that move every fingertip centre E by ``squeeze`` along the inward normal.

    One damped least-squares step Δq_i = J_iᵀ(J_i J_iᵀ + λ²I)⁻¹ (squeeze · n̂_i) per finger with
    the 3 × 3 Jacobian of E_i in (q0, q1, q2) (coupling included; λ = 1e-3 m), clipped to
    the joint limits.

    Args:
      q: (B, 15) [rad]; wrist: (B, 6); squeeze: [m].
    Returns:
      (B, 15) [rad].
    """
    import jax
    import jax.numpy as jnp

    q = np.asarray(q, np.float64).reshape(-1, hand.n_q)
    wrist = np.asarray(wrist, np.float64).reshape(-1, 6)
    with jax.enable_x64(True):  # float64 whatever the caller's jax_enable_x64 (the command line's precision)
        hand64, obj64 = _float64_tree(hand), _float64_tree(obj)
        out = _squeeze_targets_jit()(hand64, obj64, jnp.asarray(q), jnp.asarray(wrist), jnp.asarray(float(squeeze)))
        return np.asarray(out, np.float64)


def _float64_tree(tree):
    """``tree`` with its floating-point leaves in float64 (inside ``jax.enable_x64``)."""
    import jax
    import jax.numpy as jnp

    return jax.tree.map(lambda x: jnp.asarray(x, jnp.float64) if jnp.issubdtype(jnp.result_type(x), jnp.floating) else x,
                        tree)


@functools.cache
def _squeeze_targets_jit():
    """The jitted core of :func:`squeeze_targets` (hand and object are pytree arguments, so one
    compilation serves every object of a type)."""
    import jax
    import jax.numpy as jnp


    def one(hand, obj, q_, w_, squeeze):
        if isinstance(hand, MJCFHand):
            return _file_squeeze_step(hand, obj, q_, w_, squeeze)
        tips = fingertip_positions(hand, q_, w_)
        n_in = surface_normal(obj, tips)
        J = jax.jacfwd(fingertip_positions, argnums=1)(hand, q_, w_)  # (nf, 3, nq)
        nf = hand.n_fingers
        blocks = jnp.stack([J[i, :, 3 * i:3 * i + 3] for i in range(nf)])  # (nf, 3, 3)
        JJt = blocks @ jnp.swapaxes(blocks, -1, -2) + 1e-6 * jnp.eye(3)[None]
        dq = jnp.swapaxes(blocks, -1, -2) @ jnp.linalg.solve(JJt, squeeze * n_in[..., None])
        return jnp.clip(q_ + dq.reshape(-1), hand.q_min, hand.q_max)

    return jax.jit(jax.vmap(one, in_axes=(None, None, 0, 0, None)))


def _file_squeeze_step(hand, obj, q_, w_, squeeze):
    """:func:`squeeze_targets`' step for a hand read from an MJCF file: per finger the damped
    least-squares step of its tip with its 3 x na Jacobian (``tip_jacobian``; zero in the columns of
    joints that do not move it), summed over the fingers (for the DLR/HIT II file the same 3 x 3
    blocks as the built-in step)."""
    import jax.numpy as jnp

    from graspjax.model import mjcf_kinematics

    tips = mjcf_kinematics.tip_positions(hand, q_, w_)
    n_in = surface_normal(obj, tips)
    J = mjcf_kinematics.tip_jacobian(hand, q_, w_)[:, :3, :]  # (nt, 3, na)
    JJt = J @ jnp.swapaxes(J, -1, -2) + 1e-6 * jnp.eye(3)[None]
    dq = jnp.swapaxes(J, -1, -2) @ jnp.linalg.solve(JJt, squeeze * n_in[..., None])  # (nt, na, 1)
    return jnp.clip(q_ + jnp.sum(dq[..., 0], axis=0), hand.q_min, hand.q_max)


def simulation_friction(model) -> float:
    """The sliding friction coefficient μ between the hand and the object in a model of
    :func:`physics_model_xml`: MuJoCo takes the larger of the two geoms' coefficients; the least
    of these over the hand's geoms (0.8 for the DLR/HIT II's MJCF)."""
    obj_geoms = object_collision_geoms(model)  # a decomposed mesh's parts share the object's friction
    # the geoms that can touch it (a visual geom's friction plays no part)
    hand = [g for g in range(model.ngeom) if g not in obj_geoms and (model.geom_contype[g] or model.geom_conaffinity[g])]
    return float(np.min(np.maximum(model.geom_friction[hand, 0], model.geom_friction[obj_geoms[0], 0])))


def internal_squeeze(hand: HandModel, obj, mass: float, q, wrist, *, mu: float, kp: float, force_accel: float = 10.0,
                     factor: float = 1.0, p_world_contact=None, R_world_contact=None) -> InternalSqueeze:
    """The balanced internal squeeze of each grasp (module docstring): f_int = factor ½ Σ_k f_k*
    and the servo targets q + Jᵀ f_int / kp.

    Args:
      hand, obj: the hand and the object (its pose); mass: [kg] (the pushes are mass × force_accel).
      q: (B, nq) [rad]; wrist: (B, 6).
      mu: friction coefficient of the cones (the simulation's: :func:`simulation_friction`).
      kp: [N m/rad] the servo gain; force_accel: [m/s²]; factor: c of f_int (> 0).
      p_world_contact: optional (B, nf, 3) [m] contact points; R_world_contact: optional
        (B, nf, 3, 3) contact frames [n̂ t̂ ô] (e.g. a sweep's ``grasps.npz``). Missing ones come
        from the fingertips: c_i = E_i + r n̂_i, n̂_i the inward normal of the object at E_i, and
        R_i = :func:`graspjax.contact_frames` (n̂_i).
    Returns:
      :class:`InternalSqueeze`, computed in float64 whatever the caller's ``jax_enable_x64``.
    """
    import jax
    import jax.numpy as jnp

    q = np.asarray(q, np.float64).reshape(-1, hand.n_q)
    wrist = np.asarray(wrist, np.float64).reshape(-1, 6)
    n = q.shape[0]
    nf = hand.n_fingers
    for name, x, shape in (("p_world_contact", p_world_contact, (n, nf, 3)),
                           ("R_world_contact", R_world_contact, (n, nf, 3, 3))):
        if x is not None and (np.shape(x) != shape or not np.all(np.isfinite(x))):
            raise ValueError(f"{name}: expected finite values of shape {shape}, got {np.shape(x)}")
    for name, v in (("mu", mu), ("kp", kp), ("force_accel", force_accel), ("factor", factor), ("mass", mass)):
        if not (np.isfinite(v) and v > 0):
            raise ValueError(f"{name}: must be finite and > 0, got {v!r}")
    has_p, has_R = p_world_contact is not None, R_world_contact is not None
    with jax.enable_x64(True):
        p_in = jnp.asarray(p_world_contact if has_p else np.zeros((n, nf, 3)), jnp.float64)
        R_in = jnp.asarray(R_world_contact if has_R else np.zeros((n, nf, 3, 3)), jnp.float64)
        scalars = [jnp.asarray(float(v), jnp.float64) for v in (mass, force_accel, mu, kp, factor)]
        out = _internal_squeeze_jit(has_p, has_R)(_float64_tree(hand), _float64_tree(obj), jnp.asarray(q),
                                                  jnp.asarray(wrist), p_in, R_in, *scalars)
        return InternalSqueeze(*[np.asarray(x) for x in out])


@functools.cache
def _internal_squeeze_jit(has_p: bool, has_R: bool):
    """The jitted core of :func:`internal_squeeze` (hand and object are pytree arguments)."""
    import jax
    import jax.numpy as jnp

    from graspjax.grasp.contacts import contact_frames, grasp_matrix
    from graspjax.grasp.forces import GFOStatus, solve_gfo
    from graspjax.model.kinematics import hand_jacobian

    def one(hand, obj, q_, w_, p_in, R_in, mass, accel, mu, kp, factor):
        tips = fingertip_positions(hand, q_, w_)
        n_in = surface_normal(obj, tips)
        radius = hand.fingertip_radius[:, None] if isinstance(hand, MJCFHand) else hand.fingertip_radius  # (nt,) for a file hand
        p = p_in if has_p else tips + radius * n_in
        R = R_in if has_R else contact_frames(n_in)
        G = grasp_matrix(p, None, obj.position, frames=R)  # (6, 3 nf)
        u = jnp.asarray(_DIRECTION_VECTORS, G.dtype)
        W = jnp.concatenate([mass * accel * u, jnp.zeros_like(u)], axis=1)  # (6, 6), rows in DIRECTIONS' order
        gfo = solve_gfo(jnp.broadcast_to(G, (6,) + G.shape), W, mu)
        ok = GFOStatus.ok(gfo.status) & jnp.all(jnp.isfinite(gfo.f), axis=-1)
        pair_ok = ok[0::2] & ok[1::2]  # (+x, -x), (+y, -y), (+z, -z)
        f_k = jnp.where(ok[:, None], gfo.f, 0.0)
        f_int = 0.5 * factor * jnp.sum(jnp.where(pair_ok[:, None], f_k[0::2] + f_k[1::2], 0.0), axis=0)
        J = hand_jacobian(hand, q_, w_, R, p)  # (3 nf, nq), contact-frame rows
        tau = J.T @ f_int
        raw = q_ + tau / kp
        target = jnp.clip(raw, hand.q_min, hand.q_max)
        fc = f_int.reshape(-1, 3)
        margin = jnp.min(mu * fc[:, 0] - jnp.linalg.norm(fc[:, 1:], axis=-1))
        push = jnp.where(ok[:, None], gfo.f, jnp.nan)
        unresisted = ~ok
        residual = jnp.max(jnp.abs(G @ f_int))
        clipped = jnp.any(raw != target)
        return target, f_int, tau, push, unresisted, residual, margin, clipped, p, R

    return jax.jit(jax.vmap(one, in_axes=(None, None, 0, 0, 0, 0, None, None, None, None, None)))
