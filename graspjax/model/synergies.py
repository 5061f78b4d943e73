"""Synergy-driven (under-actuated) hand: postural synergies and the synergy force model (thesis ch. 5).

Kinematics: σ = W q (eq. 5.1) with W ∈ R^{ns×nq} the ns principal components of recorded
postures (:func:`postural_synergies`); the synergy Jacobian is Jσ = J Wᵀ.

Forces (Bicchi et al.; thesis eqs. 5.3-5.5, docs/model.md §4): with a contact stiffness K (3nc × 3nc,
K = k I with k = 1e5 N/m in the thesis), the K-weighted pseudo-inverse

    G_K^R = K Gᵀ (G K Gᵀ)⁻¹                      (5.4)

gives the particular solution of least elastic energy, and the internal forces reachable by
synergy displacements δσ are the columns of

    F_s = (I - G_K^R G) K J Wᵀ                    (5.5, the thesis drops the G)

so that f = G_K^R (-w_ext) + F_s δσ (5.3) balances w_ext for every δσ (G F_s = 0).

The thesis' synergy matrix came from CyberGlove recordings that are not published. graspjax
ships instead a small posture set that the project generated itself (``graspjax/data/
postures_generated.csv``: 59 collision-free optimized grasps of cylinders of five sizes, made
by ``benchmarks/make_postures.py``, whose docstring says how the set was chosen; they are
robot-hand optimizer output, not human recordings). :func:`load_postures` reads it or a user's CSV of recorded postures and
:func:`fit_synergies` / :func:`load_synergies` turn postures into W.
"""

from __future__ import annotations

import pathlib
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from graspjax._validation import as_array, is_concrete
from graspjax.solvers import linalg as _linalg
from graspjax.solvers.linalg import full_precision

__all__ = [
    "BUILTIN_POSTURES",
    "PosturalSynergies",
    "fit_synergies",
    "load_postures",
    "load_synergies",
    "k_weighted_pinv",
    "postural_synergies",
    "synergy_force_basis",
    "synergy_force_terms",
    "synergy_forces",
    "synergy_jacobian",
]


class PosturalSynergies(NamedTuple):
    """Result of :func:`postural_synergies`.

    Attributes:
      W: (ns, nq) orthonormal rows, the principal components in order of variance (eq. 5.1).
      mean: (nq,) mean posture [rad]; σ = W (q - mean) are the synergy coordinates.
      cumulative_variance: (nq,) cumulative explained-variance fractions (thesis Table 5.2).
    """

    W: jax.Array
    mean: jax.Array
    cumulative_variance: jax.Array


def postural_synergies(postures, ns: int = 5) -> PosturalSynergies:
    """Principal components of recorded postures (thesis §5.1.3): W = the first ns of them.

    Args:
      postures: (n_samples, nq) joint angles [rad], n_samples >= 2.
      ns: number of synergies (the thesis uses 5), 1 <= ns <= nq.
    Returns:
      :class:`PosturalSynergies`. Each component's sign is fixed so that its largest entry is
      positive (PCA leaves it free).
    """
    X = as_array("postures", postures, (None,))
    if X.ndim != 2 or X.shape[0] < 2:
        raise ValueError(f"postures: expected (n_samples >= 2, nq), got {tuple(X.shape)}")
    nq = X.shape[1]
    if not 1 <= int(ns) <= nq:
        raise ValueError(f"ns: expected 1 <= ns <= nq = {nq}, got {ns}")
    mean = jnp.mean(X, axis=0)
    _, sv, Vt = jnp.linalg.svd(X - mean[None, :], full_matrices=False)
    var = sv**2
    cumulative = jnp.cumsum(var) / jnp.sum(var)
    cumulative = jnp.concatenate([cumulative, jnp.ones(nq - cumulative.shape[0], X.dtype)])
    sign = jnp.sign(jnp.take_along_axis(Vt, jnp.argmax(jnp.abs(Vt), axis=1)[:, None], axis=1))
    W = (Vt * sign)[: int(ns)]
    return PosturalSynergies(W=W, mean=mean, cumulative_variance=cumulative)


@full_precision
def synergy_jacobian(J, W):
    """Jσ = J Wᵀ: contact velocities per unit synergy velocity (thesis §5.2).

    Args:
      J: (..., 3 nc, nq) hand Jacobian.
      W: (..., ns, nq) synergy matrix.
    Returns:
      (..., 3 nc, ns).
    """
    J = as_array("J", J, (None, None))
    W = as_array("W", W, (None, J.shape[-1]), dtype=J.dtype)
    return J @ jnp.swapaxes(W, -1, -2)


def _check_K(K, m: int, dtype) -> jax.Array:
    """K as a (..., m, m) matrix from a scalar k, a diagonal (..., m) or a matrix (..., m, m)."""
    K = jnp.asarray(K, dtype)
    if K.ndim >= 2 and K.shape[-2:] == (m, m):
        diag = jnp.diagonal(K, axis1=-2, axis2=-1)
    elif K.ndim == 0 or K.shape[-1] == m:
        diag = jnp.broadcast_to(K, K.shape[:-1] + (m,)) if K.ndim else jnp.full((m,), K)
        K = diag[..., :, None] * jnp.eye(m, dtype=dtype)
    else:
        raise ValueError(f"K: expected a scalar, (..., {m}) or (..., {m}, {m}) stiffness [N/m], got {tuple(K.shape)}")
    if is_concrete(diag) and bool(jnp.any(~(diag > 0))):
        raise ValueError("K: the contact stiffness must be positive (diagonal entries > 0) [N/m]")
    return K


@full_precision
def k_weighted_pinv(G, K=1e5):
    """K-weighted right pseudo-inverse G_K^R = K Gᵀ (G K Gᵀ)⁻¹ (eq. 5.4).

    Args:
      G: (..., 6, 3 nc) grasp matrix.
      K: contact stiffness [N/m]: a scalar k (K = k I, the thesis' 1e5), a diagonal (..., 3 nc)
        or a symmetric positive-definite (..., 3 nc, 3 nc).
    Returns:
      (..., 3 nc, 6); G G_K^R = I, and G_K^R (-w) is the balancing force of least energy
      fᵀ K⁻¹ f / 2.
    """
    G = as_array("G", G, (6, None))
    Km = _check_K(K, G.shape[-1], G.dtype)
    KGt = Km @ jnp.swapaxes(G, -1, -2)
    GKGt = G @ KGt
    return jnp.swapaxes(jnp.vectorize(_linalg.solve, signature="(m,m),(m,n)->(m,n)")(GKGt, jnp.swapaxes(KGt, -1, -2)), -1, -2)  # (GKGᵀ symmetric)


@full_precision
def synergy_force_terms(G, J, W, K=1e5):
    """(G_K^R, F_s) of the synergy force model, eqs. 5.4-5.5: f = G_K^R (-w_ext) + F_s δσ.

    The one implementation of the model: :func:`synergy_force_basis`, :func:`synergy_forces` and
    the sweep's "synergy" formulation use it. For a scalar k (K = k I, the sweep's case) F_s is
    formed as (I - G_K^R G)(k J Wᵀ), without the (3 nc)² matrix product by K.

    Args:
      G: (..., 6, 3 nc) grasp matrix; J: (..., 3 nc, nq) hand Jacobian (same contacts, contact
        frames); W: (..., ns, nq) synergy matrix; K: stiffness as in :func:`k_weighted_pinv`.
    Returns:
      (G_K^R (..., 3 nc, 6), F_s (..., 3 nc, ns)), with G G_K^R = I and G F_s = 0.
    """
    G = as_array("G", G, (6, None))
    m = G.shape[-1]
    J = as_array("J", J, (m, None), dtype=G.dtype)
    W = as_array("W", W, (None, J.shape[-1]), dtype=G.dtype)
    K = jnp.asarray(K, G.dtype)
    Km = _check_K(K, m, G.dtype)
    GR = k_weighted_pinv(G, Km)
    JWt = J @ jnp.swapaxes(W, -1, -2)
    KJWt = K * JWt if K.ndim == 0 else Km @ JWt
    P = jnp.eye(m, dtype=G.dtype) - GR @ G
    return GR, P @ KJWt


@full_precision
def synergy_force_basis(G, J, W, K=1e5):
    """F_s = (I - G_K^R G) K J Wᵀ (eq. 5.5, docs/model.md §4): internal forces per unit δσ [N].

    Args:
      G: (..., 6, 3 nc) grasp matrix; J: (..., 3 nc, nq) hand Jacobian (same contacts, contact
        frames); W: (..., ns, nq) synergy matrix; K: stiffness as in :func:`k_weighted_pinv`.
    Returns:
      (..., 3 nc, ns), with G F_s = 0.
    """
    return synergy_force_terms(G, J, W, K)[1]


@full_precision
def synergy_forces(G, J, W, w_ext, dsigma, K=1e5):
    """Contact forces f = G_K^R (-w_ext) + F_s δσ of the synergistic hand (eq. 5.3).

    Args:
      G, J, W, K: as in :func:`synergy_force_basis`.
      w_ext: (..., 6) external wrench; G f = -w_ext for every δσ.
      dsigma: (..., ns) synergy displacements δσ [rad].
    Returns:
      f: (..., 3 nc) contact-frame forces (fn, ft, fo) per contact [N].
    """
    G = as_array("G", G, (6, None))
    w_ext = as_array("w_ext", w_ext, (6,), dtype=G.dtype)
    W = as_array("W", W, (None, None), dtype=G.dtype)
    dsigma = as_array("dsigma", dsigma, (W.shape[-2],), dtype=G.dtype)
    GR, Fs = synergy_force_terms(G, J, W, K)
    f_weight = (GR @ (-w_ext)[..., None])[..., 0]
    f_internal = (Fs @ dsigma[..., None])[..., 0]
    shape = jnp.broadcast_shapes(f_weight.shape, f_internal.shape)
    return jnp.broadcast_to(f_weight, shape) + jnp.broadcast_to(f_internal, shape)


BUILTIN_POSTURES = pathlib.Path(__file__).parents[1] / "data" / "postures_generated.csv"


def fit_synergies(postures, ns: int = 5) -> tuple[jax.Array, jax.Array]:
    """PCA of postures (thesis §5.1.3): (W (ns, nq), cumulative explained variance (nq,)).

    The mean posture is :func:`postural_synergies`' ``mean``; use that function for all three.
    """
    res = postural_synergies(postures, ns)
    return res.W, res.cumulative_variance


def load_postures(source="builtin", n_q: int = 15) -> np.ndarray:
    """Postures from the built-in generated set or a CSV file: (n_samples, n_q) [rad].

    The CSV has one posture per row, n_q comma-separated joint angles in radians in the order
    of ``q`` (docs/model.md §2); lines starting with ``#`` and a header row of names are skipped.

    Raises:
      ValueError: the file is missing, a row has the wrong length or a value is not a finite
        number (the message names the file and the line).
    """
    path = BUILTIN_POSTURES if str(source) == "builtin" else pathlib.Path(source)
    try:
        lines = path.read_text().splitlines()
    except FileNotFoundError:
        raise ValueError(f"hand.synergies: {path}: no such file") from None
    except IsADirectoryError:
        raise ValueError(f"hand.synergies: {path}: is a directory, not a CSV file") from None
    except UnicodeDecodeError:
        raise ValueError(f"hand.synergies: {path}: not a text (UTF-8) CSV file") from None
    except OSError as exc:
        raise ValueError(f"hand.synergies: {path}: unreadable ({exc.strerror or exc})") from None
    rows = []
    for k, line in enumerate(lines, 1):
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        parts = [p.strip() for p in s.split(",")]
        try:
            vals = [float(p) for p in parts]
        except ValueError:
            if not rows:  # a header row of names
                continue
            raise ValueError(f"hand.synergies: {path}:{k}: not a number in {s[:60]!r}") from None
        if len(vals) != n_q or not all(np.isfinite(vals)):
            raise ValueError(f"hand.synergies: {path}:{k}: expected {n_q} finite joint angles, got {len(vals)} values")
        if max(abs(v) for v in vals) > np.pi:
            raise ValueError(f"hand.synergies: {path}:{k}: joint angles must be radians in [-pi, pi], got "
                             f"{max(vals, key=abs):g} (degrees?)")
        rows.append(vals)
    if len(rows) < 2:
        raise ValueError(f"hand.synergies: {path}: needs at least 2 postures, found {len(rows)}")
    X = np.asarray(rows, dtype=np.float64)
    if not np.any(np.ptp(X, axis=0) > 0):
        raise ValueError(f"hand.synergies: {path}: every posture is the same: no synergies to fit")
    return X


def load_synergies(source="builtin", ns: int = 5, n_q: int = 15) -> tuple[np.ndarray, np.ndarray]:
    """(W (ns, nq), mean posture (nq,)) from :func:`load_postures` (host-side, float64); n_q: the
    hand's actuated joints (a CSV for a hand from a file has one column per joint)."""
    X = load_postures(source, n_q)
    if not 1 <= ns <= X.shape[1]:
        raise ValueError(f"hand.n_synergies: expected 1 <= ns <= {X.shape[1]}, got {ns}")
    mean = X.mean(axis=0)
    _, _, Vt = np.linalg.svd(X - mean, full_matrices=False)
    if Vt.shape[0] < ns:
        raise ValueError(f"hand.n_synergies: {ns} synergies need at least {ns + 1} postures, got {X.shape[0]}")
    sign = np.sign(Vt[np.arange(Vt.shape[0]), np.argmax(np.abs(Vt), axis=1)])
    return (Vt * sign[:, None])[:ns], mean
