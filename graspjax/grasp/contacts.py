"""Grasp geometry: contact frames, the grasp matrix G and the hand-object Jacobian H (thesis §2.1-2.2).

Every function here is pure and jittable and is batched over any leading axes of its array
arguments (cores are written for one grasp and mapped with ``jnp.vectorize``; leading axes
broadcast against each other).

Frames: {N} the world, {C_i} the contact frames. ``R_world_contact[..., i, :, :]`` has the
columns [n̂ t̂ ô] of contact i in {N}, n̂ the surface normal pointing INTO the object (docs/model.md §2).

Force convention (eq. 2.23): the contact forces are stacked contact by contact in
contact-frame coordinates, f = (f_1, ..., f_nc) with f_i = (fn, ft, fo) for a hard finger,
(fn, ft, fo, τn) for a soft finger (τn the moment about n̂) and (fn,) for a frictionless
contact. The wrench g = G f = (force, moment about the centre of mass) is in {N}. The rows of
:func:`graspjax.hand_jacobian` use the same ordering, so J and G fit together.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from graspjax._validation import (
    as_array,
    broadcast_batch,
    check_choice,
    check_rotations,
    is_concrete,
)
from graspjax.model.kinematics import CONTACT_MODELS
from graspjax.solvers import linalg as _linalg
from graspjax.solvers.linalg import full_precision

__all__ = [
    "skew",
    "contact_frames",
    "DEFAULT_FRAME_REFERENCE",
    "CONTACT_DIMENSIONS",
    "grasp_matrix",
    "grasp_pinv",
    "hand_object_jacobian",
]

# Reference direction for the tangent axis t̂ (world y: the thesis' cylinder axis, docs/model.md §2).
DEFAULT_FRAME_REFERENCE = (0.0, 1.0, 0.0)
# Force components per contact, m, of each contact model (eqs. 2.17-2.19).
CONTACT_DIMENSIONS = {"hard": 3, "soft": 4, "frictionless": 1}


def skew(r: jax.Array) -> jax.Array:
    """Cross-product matrix S(r), S(r) x = r × x (eq. 2.5, with the misprint fixed, docs/model.md §4).

    S(r) = [[0, -rz, ry], [rz, 0, -rx], [-ry, rx, 0]].

    Args:
      r: (..., 3).
    Returns:
      (..., 3, 3).
    """
    r = as_array("r", r, (3,))
    x, y, z = r[..., 0], r[..., 1], r[..., 2]
    o = jnp.zeros_like(x)
    return jnp.stack([jnp.stack([o, -z, y], -1), jnp.stack([z, o, -x], -1), jnp.stack([-y, x, o], -1)], -2)


# --- contact frames ------------------------------------------------------------------------------


def _check_nonzero_rows(name: str, x: jax.Array) -> None:
    if is_concrete(x) and x.size and np.any(np.sum(np.asarray(x) ** 2, axis=-1) == 0):
        raise ValueError(f"{name}: contains a zero vector (a direction is needed)")


def _fallback_axis(reference: jax.Array) -> jax.Array:
    """The world axis least aligned with the reference (first on ties; world x for world y)."""
    return jax.nn.one_hot(jnp.argmin(jnp.abs(reference), axis=-1), 3, dtype=reference.dtype)


def _contact_frame_core(normal: jax.Array, reference: jax.Array, fallback: jax.Array) -> jax.Array:
    n_hat = normal / jnp.linalg.norm(normal)
    r_hat = reference / jnp.linalg.norm(reference)
    # ô ∝ n̂ × r and t̂ = ô × n̂ is the normalized projection of r onto the tangent plane
    # (r - (r·n̂) n̂ = (n̂ × r) × n̂). Built this way both are exactly orthogonal to n̂ even when
    # r is nearly parallel to n̂.
    o_raw = jnp.cross(n_hat, r_hat)
    # Fallback near n̂ ∥ r: the world axis least aligned with r (first on ties; world x for the
    # default y). It depends on r only, so it is at least 54.7° away from n̂ there.
    o_fallback = jnp.cross(n_hat, fallback)
    tol = jnp.sqrt(jnp.finfo(normal.dtype).eps)
    use_reference = jnp.sum(o_raw * o_raw) > tol * tol
    o = jnp.where(use_reference, o_raw, o_fallback)
    o_hat = o / jnp.linalg.norm(o)
    t_hat = jnp.cross(o_hat, n_hat)
    return jnp.stack([n_hat, t_hat, o_hat], axis=-1)


def contact_frames(normals: jax.Array, reference: jax.Array | None = None) -> jax.Array:
    """Contact frames R_i = [n̂_i t̂_i ô_i] (the R_i of eqs. 2.6-2.7) from surface normals.

    n̂ is the normalized normal (it must point INTO the object), t̂ the normalized projection
    of ``reference`` onto the tangent plane and ô = n̂ × t̂ (right-handed, det R = +1).

    Smoothness: the frame is a smooth (C^∞) function of the normal everywhere except where
    n̂ is parallel to the reference, |n̂ × r̂| ≤ sqrt(machine eps). There t̂ is undefined and the
    frame switches to the same construction with a second fixed axis, the world axis least
    aligned with the reference (world x for the default): the frame is discontinuous across
    that tiny cone (and t̂ turns quickly near it, |dt̂/dn̂| ~ 1/|n̂ × r̂|). With the default
    reference (world y, the thesis' cylinder axis) every contact on the side of a y-aligned
    cylinder gets t̂ = +y exactly, far from the switch; only its flat end caps hit it.

    Args:
      normals: (..., nc, 3) inward surface normals, any non-zero length.
      reference: (3,) or (..., nc, 3) reference direction for t̂; default
        :data:`DEFAULT_FRAME_REFERENCE` = world y (0, 1, 0).
    Returns:
      R_world_contact: (..., nc, 3, 3), columns [n̂ t̂ ô] in the world frame.
    """
    normals = as_array("normals", normals, (None, 3))
    _check_nonzero_rows("normals", normals)
    if reference is None:
        reference = jnp.asarray(DEFAULT_FRAME_REFERENCE, dtype=normals.dtype)
    reference = as_array("reference", reference, (3,), dtype=normals.dtype)
    _check_nonzero_rows("reference", reference)
    # the fallback axis is computed before broadcasting: per reference, not per contact (a
    # broadcast constant reference made XLA constant-fold a batch-sized argmin, 15 s to compile)
    return _contact_frames_batched(*broadcast_batch((normals, 1), (reference, 1), (_fallback_axis(reference), 1)))


# Jitted so that eager (host-side) callers such as the Ferrari-Canny ε compile once.
_contact_frames_batched = jax.jit(jnp.vectorize(_contact_frame_core, signature="(3),(3),(3)->(3,3)"))


# --- grasp matrix ----------------------------------------------------------------------------------


def _grasp_matrix_core(p_world_contact, R_world_contact, p_world_com, contact):
    lever = p_world_contact - p_world_com[None, :]  # c_i - cm, (nc, 3)
    S = skew(lever)
    moment = S @ R_world_contact  # S(c_i - cm) R_i: moments of the unit contact-frame forces
    forces_block = jnp.concatenate([R_world_contact, moment], axis=-2)  # P_i R̄_i Hᵢᵀ, (nc, 6, 3)
    if contact == "hard":
        blocks = forces_block
    elif contact == "soft":  # adds the pure moment about n̂: column (0, n̂)
        torsion = jnp.concatenate([jnp.zeros_like(R_world_contact[:, :, :1]), R_world_contact[:, :, :1]], axis=-2)
        blocks = jnp.concatenate([forces_block, torsion], axis=-1)
    else:  # frictionless: only n̂
        blocks = forces_block[:, :, :1]
    nc, _, m = blocks.shape
    return jnp.transpose(blocks, (1, 0, 2)).reshape(6, nc * m)


def _check_frames(frames: jax.Array, nc: int) -> jax.Array:
    frames = as_array("frames", frames, (nc, 3, 3))
    check_rotations("frames", frames)
    return frames


def _resolve_frames(points, normals, frames, reference):
    nc = points.shape[-2]
    if frames is not None:
        return _check_frames(frames, nc)
    if normals is None:
        raise ValueError("normals: needed when frames is not given")
    normals = as_array("normals", normals, (nc, 3))
    return contact_frames(normals, reference)


@full_precision
def grasp_matrix(
    points: jax.Array,
    normals: jax.Array | None,
    com: jax.Array,
    contact: str = "hard",
    *,
    frames: jax.Array | None = None,
    reference: jax.Array | None = None,
) -> jax.Array:
    """Grasp matrix G = G̃ Hᵀ (eqs. 2.3-2.10, 2.17-2.19).

    G̃_i = P_i R̄_i with P_i = [[I, 0], [S(c_i - cm), I]] and R̄_i = blockdiag(R_i, R_i); the
    contact model keeps the columns of the transmitted components: hard finger H_i = [I3 0]
    (block [[R_i], [S(c_i - cm) R_i]]), soft finger adds the column (0, n̂_i), frictionless
    keeps (n̂_i, (c_i - cm) × n̂_i) only. Column order: contact by contact, components
    (n, t, o[, τn]) within a contact -- the row order of :func:`graspjax.hand_jacobian`.

    Args:
      points: (..., nc, 3) contact points c_i in the world frame [m].
      normals: (..., nc, 3) inward normals; ignored (may be None) when ``frames`` is given.
      com: (..., 3) centre of mass cm, the reference point of the moments [m].
      contact: "hard" (m = 3), "soft" (m = 4) or "frictionless" (m = 1).
      frames: (..., nc, 3, 3) contact frames R_world_contact to use instead of
        ``contact_frames(normals, reference)``; must be proper rotations.
      reference: reference direction for :func:`contact_frames` (default world y).
    Returns:
      G: (..., 6, m nc); g = G f is the wrench (force [N], moment about cm [N m]) in {N}.
    """
    check_choice("contact", contact, CONTACT_MODELS)
    points = as_array("points", points, (None, 3))
    com = as_array("com", com, (3,))
    R = _resolve_frames(points, normals, frames, reference)
    fn = jnp.vectorize(
        lambda p_, R_, c_: _grasp_matrix_core(p_, R_, c_, contact), signature="(c,3),(c,3,3),(3)->(6,r)"
    )
    return fn(*broadcast_batch((points, 2), (R, 3), (com, 1)))


# --- pseudo-inverse and hand-object Jacobian ------------------------------------------------------


def _qr_of_transpose(G: jax.Array):
    """Gᵀ = Q R (reduced): G Gᵀ = Rᵀ R, so (G Gᵀ)⁻¹ needs only triangular solves with R.

    Also returns whether G has full row rank 6 numerically: min |R_kk| > sqrt(eps) max |R_kk|.
    """
    Q, R = _linalg.qr(jnp.swapaxes(G, -1, -2))
    d = jnp.abs(jnp.diagonal(R, axis1=-2, axis2=-1))
    full_rank = jnp.min(d, axis=-1) > jnp.sqrt(jnp.finfo(G.dtype).eps) * jnp.max(d, axis=-1)
    return Q, R, full_rank


def _solve_upper(R: jax.Array, B: jax.Array) -> jax.Array:
    return _linalg.solve_triangular(R, B, lower=False)


def _check_G(G) -> jax.Array:
    G = as_array("G", G, (6, None))
    if G.shape[-1] < 6:
        raise ValueError(f"G: needs at least 6 columns for G Gᵀ to be invertible, got shape {tuple(G.shape)}")
    return G


@full_precision
def grasp_pinv(G: jax.Array) -> jax.Array:
    """Right pseudo-inverse G† = Gᵀ (G Gᵀ)⁻¹ (eq. 2.39).

    Computed from the QR factorization Gᵀ = Q R as G† = Q R⁻ᵀ (a triangular solve; the
    condition number of G is not squared). Where G is numerically rank deficient (min |R_kk| <=
    sqrt(eps) max |R_kk|: no 6-D wrench space, e.g. contacts on a line) the result is NaN.

    Args:
      G: (..., 6, n) grasp matrix, n >= 6.
    Returns:
      G_pinv: (..., n, 6), G G† = I.
    """
    G = _check_G(G)

    def core(G_):
        Q, R, full_rank = _qr_of_transpose(G_)
        return jnp.where(full_rank, _solve_upper(R, Q.T).T, jnp.nan)

    return jnp.vectorize(core, signature="(6,n)->(n,6)")(G)


@full_precision
def hand_object_jacobian(G: jax.Array, J: jax.Array) -> jax.Array:
    """Hand-object Jacobian H = (G†)ᵀ J = (G Gᵀ)⁻¹ G J (eqs. 2.39-2.40), ν = H q̇ (eq. 2.41).

    Computed as R⁻¹ Qᵀ J from Gᵀ = Q R (triangular solve, no explicit inverse); NaN where G is
    numerically rank deficient (see :func:`grasp_pinv`).

    Args:
      G: (..., 6, n) grasp matrix of full row rank.
      J: (..., n, nq) hand Jacobian in the same contact frames and contact model
        (:func:`graspjax.hand_jacobian`).
    Returns:
      H: (..., 6, nq).
    """
    G = _check_G(G)
    J = as_array("J", J, (G.shape[-1], None))

    def core(G_, J_):
        Q, R, full_rank = _qr_of_transpose(G_)
        return jnp.where(full_rank, _solve_upper(R, Q.T @ J_), jnp.nan)

    return jnp.vectorize(core, signature="(6,n),(n,q)->(6,q)")(*broadcast_batch((G, 2), (J, 2)))
