"""Grasp quality measures (thesis §2.3-2.4): F, M, Q, the transmission ratios α, β, the task
compatibility index C, and force closure with the Ferrari-Canny ε.

F, M, Q, α, β, C and :func:`primitive_wrenches` are pure, jittable and differentiable, and are
batched over leading axes. :func:`ferrari_canny_epsilon`, :func:`is_force_closure` and
:func:`wrench_hull_epsilon` are host-side (NumPy + Qhull, not jittable); they loop over leading
axes on the host.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
from scipy.spatial import ConvexHull, QhullError

from graspjax._validation import (
    as_array,
    broadcast_batch,
    check_choice,
    check_positive,
    is_concrete,
)
from graspjax.grasp.contacts import CONTACT_DIMENSIONS, _resolve_frames
from graspjax.model.kinematics import CONTACT_MODELS
from graspjax.solvers import linalg as _linalg
from graspjax.solvers.linalg import full_precision

__all__ = [
    "force_norm",
    "manipulability",
    "log_manipulability",
    "joint_limit_distance",
    "transmission_ratios",
    "task_compatibility",
    "primitive_wrenches",
    "wrench_hull_epsilon",
    "ferrari_canny_epsilon",
    "is_force_closure",
]


# --- F, M, Q ---------------------------------------------------------------------------------------


def force_norm(f: jax.Array, contact: str = "hard") -> jax.Array:
    """Norm of the normal contact force components F(f) = sqrt(Σ_i fn_i²) (eq. 2.29).

    fn_i is the first component of contact i's block of f (contact-frame coordinates, see
    :mod:`graspjax.grasp.contacts`). The square root is "safe": F(0) = 0 with a zero (finite)
    gradient.

    Args:
      f: (..., m nc) contact forces, m = 3 (hard), 4 (soft) or 1 (frictionless) per contact [N].
      contact: the contact model of f.
    Returns:
      F: (...,) [N].
    """
    check_choice("contact", contact, CONTACT_MODELS)
    f = as_array("f", f, (None,))
    m = CONTACT_DIMENSIONS[contact]
    if f.shape[-1] % m:
        raise ValueError(f"f: length {f.shape[-1]} is not a multiple of {m} ({contact} contacts)")
    fn = f[..., ::m]
    s = jnp.sum(fn * fn, axis=-1)
    positive = s > 0
    return jnp.where(positive, jnp.sqrt(jnp.where(positive, s, 1.0)), 0.0)


def _check_jacobian(J) -> jax.Array:
    J = as_array("J", J, (None, None))
    return J


@full_precision
def log_manipulability(J: jax.Array) -> jax.Array:
    """log M = ½ log det(J Jᵀ), the log of the manipulability measure of eq. 2.35.

    Square J: log |det J| (``slogdet``). Wide J (r < nq rows): from Jᵀ = Q R,
    det(J Jᵀ) = det(R)², so log M = Σ log |R_kk| -- exact for a Gram matrix, never the log of
    a slightly negative determinant. Tall J (r > nq, e.g. soft-finger rows on the DLR hand):
    J Jᵀ is singular and log M = -inf. -inf also at a singular posture.

    Args:
      J: (..., r, nq) hand Jacobian.
    Returns:
      (...,).
    """
    J = _check_jacobian(J)
    r, n = J.shape[-2:]
    if r > n:
        return jnp.full(J.shape[:-2], -jnp.inf, dtype=J.dtype)
    if r == n:
        return jnp.vectorize(lambda J_: _linalg.slogdet(J_)[1], signature="(n,n)->()")(J)
    R = jnp.vectorize(_linalg.qr_r, signature="(n,r)->(r,r)")(jnp.swapaxes(J, -1, -2))
    return jnp.sum(jnp.log(jnp.abs(jnp.diagonal(R, axis1=-2, axis2=-1))), axis=-1)


@full_precision
def manipulability(J: jax.Array) -> jax.Array:
    """Manipulability measure M(q) = sqrt(det(J Jᵀ)) (eq. 2.35).

    Computed without forming J Jᵀ: for square J, M = |det J| (its derivative uses a cofactor
    solve and stays finite at singular J, where M = 0); for wide J (r < nq), M = |det R| with
    Jᵀ = Q R. For tall J (r > nq) J Jᵀ is singular and M = 0.

    Args:
      J: (..., r, nq) hand Jacobian (:func:`graspjax.hand_jacobian`).
    Returns:
      M: (...,) >= 0 (units m^r for the translational rows).
    """
    J = _check_jacobian(J)
    r, n = J.shape[-2:]
    if r > n:
        return jnp.zeros(J.shape[:-2], dtype=J.dtype)
    if r == n:
        return jnp.abs(jnp.linalg.det(J))
    R = jnp.linalg.qr(jnp.swapaxes(J, -1, -2), mode="r")
    return jnp.abs(jnp.prod(jnp.diagonal(R, axis1=-2, axis2=-1), axis=-1))


def joint_limit_distance(q: jax.Array, q_min: jax.Array, q_max: jax.Array) -> jax.Array:
    """Distance from the joint limits Q(q) = Σ_i ((q_i - q̄_i) / (q_max,i - q_min,i))² (eq. 2.36).

    q̄ = (q_min + q_max) / 2 is the middle of the range (``hand.q_mid``). Q = 0 at the middle
    and nq/4 at a corner of the joint box. For the hand: ``joint_limit_distance(q,
    hand.q_min, hand.q_max)``.

    Args:
      q: (..., nq) joint angles [rad].
      q_min, q_max: (..., nq) limits, q_max > q_min.
    Returns:
      Q: (...,), dimensionless.
    """
    q = as_array("q", q, (None,))
    nq = q.shape[-1]
    q_min = as_array("q_min", q_min, (nq,))
    q_max = as_array("q_max", q_max, (nq,))
    if is_concrete(q_min) and is_concrete(q_max) and np.any(np.asarray(q_max) <= np.asarray(q_min)):
        raise ValueError("q_max: every upper limit must exceed its lower limit q_min")

    def core(q_, lo, hi):
        x = (q_ - 0.5 * (lo + hi)) / (hi - lo)
        return jnp.sum(x * x)

    return jnp.vectorize(core, signature="(n),(n),(n)->()")(*broadcast_batch((q, 1), (q_min, 1), (q_max, 1)))


# --- transmission ratios and task compatibility -----------------------------------------------------


def _check_H(H) -> jax.Array:
    H = as_array("H", H, (6, None))
    if H.shape[-1] < 6:
        raise ValueError(f"H: needs nq >= 6 columns for H Hᵀ to be invertible, got shape {tuple(H.shape)}")
    return H


def _check_directions(name: str, eta) -> jax.Array:
    eta = as_array(name, eta, (None, 6))
    if is_concrete(eta) and eta.size and np.any(np.sum(np.asarray(eta) ** 2, axis=-1) == 0):
        raise ValueError(f"{name}: contains a zero direction")
    return eta


def _inverse_squared_ratios(H: jax.Array, eta: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(α⁻², β⁻²) = (η̂ᵀ H Hᵀ η̂, η̂ᵀ (H Hᵀ)⁻¹ η̂) for the rows of eta, one H (6, nq).

    η̂ᵀ H Hᵀ η̂ = |Hᵀ η̂|²; with Hᵀ = Q R, (H Hᵀ)⁻¹ = R⁻¹ R⁻ᵀ and η̂ᵀ (H Hᵀ)⁻¹ η̂ = |R⁻ᵀ η̂|²
    (one triangular solve; H Hᵀ is never formed or inverted).
    """
    eta_hat = eta / jnp.linalg.norm(eta, axis=-1, keepdims=True)  # (k, 6)
    force = H.T @ eta_hat.T  # (nq, k)
    R = _linalg.qr_r(H.T)  # (6, 6)
    d = jnp.abs(jnp.diagonal(R))
    full_rank = jnp.min(d) > jnp.sqrt(jnp.finfo(H.dtype).eps) * jnp.max(d)  # else NaN: no 6-D ellipsoid
    velocity = _linalg.solve_triangular(R.T, eta_hat.T, lower=True)  # (6, k)
    return jnp.sum(force * force, axis=0), jnp.where(full_rank, jnp.sum(velocity * velocity, axis=0), jnp.nan)


@full_precision
def transmission_ratios(H: jax.Array, eta: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Force and velocity transmission ratios along task directions (eqs. 2.49-2.52).

    α = (η̂ᵀ H Hᵀ η̂)^(-1/2) (eq. 2.51) is the distance from the centre to the surface of the
    force ellipsoid gᵀ H Hᵀ g = 1 along η̂, β = (η̂ᵀ (H Hᵀ)⁻¹ η̂)^(-1/2) (eq. 2.52) that of the
    velocity ellipsoid νᵀ (H Hᵀ)⁻¹ ν = 1. The directions are normalized internally,
    η̂ = η / |η| (the thesis requires unit η), so any non-zero length may be passed. Note that
    η mixes force [N] and moment [N m] (or linear and angular velocity) components: the ratios
    depend on the length unit.

    Args:
      H: (..., 6, nq) hand-object Jacobian (:func:`graspjax.grasp.contacts.hand_object_jacobian`), rank 6.
      eta: (..., k, 6) task directions (non-zero).
    Returns:
      (alpha, beta): each (..., k).
    """
    H = _check_H(H)
    eta = _check_directions("eta", eta)

    def core(H_, eta_):
        inv_a2, inv_b2 = _inverse_squared_ratios(H_, eta_)
        return jax.lax.rsqrt(inv_a2), jax.lax.rsqrt(inv_b2)

    return jnp.vectorize(core, signature="(6,n),(k,6)->(k),(k)")(*broadcast_batch((H, 2), (eta, 2)))


def _check_group(prefix: str, directions, weights, signs):
    directions = _check_directions(f"{prefix}_directions", directions)
    k = directions.shape[-2]
    weights = as_array(f"{prefix}_weights", weights, (k,), dtype=directions.dtype)
    check_positive(f"{prefix}_weights", weights, allow_zero=True)
    signs = as_array(f"{prefix}_signs", signs, (k,), dtype=directions.dtype)
    if is_concrete(signs) and signs.size and not np.all(np.isin(np.asarray(signs), (-1.0, 1.0))):
        raise ValueError(f"{prefix}_signs: entries must be +1 (magnitude) or -1 (accuracy), got {np.asarray(signs)}")
    return directions, weights, signs


@full_precision
def task_compatibility(
    H: jax.Array,
    force_directions: jax.Array,
    force_weights: jax.Array,
    force_signs: jax.Array,
    velocity_directions: jax.Array,
    velocity_weights: jax.Array,
    velocity_signs: jax.Array,
) -> jax.Array:
    """Task compatibility index C = Σ_i w_i α_i^(±2) + Σ_j w_j β_j^(±2) (eq. 2.53, after Chiu).

    α_i are the force transmission ratios along the force directions, β_j the velocity ratios
    along the velocity directions (:func:`transmission_ratios`, directions normalized
    internally). Sign +1 selects α², β² (the magnitude of force/velocity along that direction
    matters: maximize C to align the major axis of the ellipsoid), -1 selects α⁻², β⁻²
    (accuracy matters: minor axis). Either group may be empty (directions of shape (0, 6),
    weights and signs of shape (0,)). C is to be maximized.

    Args:
      H: (..., 6, nq) hand-object Jacobian, rank 6.
      force_directions: (..., l, 6) wrench directions; force_weights, force_signs: (..., l).
      velocity_directions: (..., v, 6) twist directions; velocity_weights, velocity_signs: (..., v).
        Weights must be >= 0, signs ±1.
    Returns:
      C: (...,).
    """
    H = _check_H(H)
    fd, fw, fs = _check_group("force", force_directions, force_weights, force_signs)
    vd, vw, vs = _check_group("velocity", velocity_directions, velocity_weights, velocity_signs)

    def core(H_, fd_, fw_, fs_, vd_, vw_, vs_):
        inv_a2, _ = _inverse_squared_ratios(H_, fd_)
        _, inv_b2 = _inverse_squared_ratios(H_, vd_)
        a_term = jnp.where(fs_ > 0, 1.0 / inv_a2, inv_a2)  # α^(+2) or α^(-2)
        b_term = jnp.where(vs_ > 0, 1.0 / inv_b2, inv_b2)
        return jnp.sum(fw_ * a_term) + jnp.sum(vw_ * b_term)

    fn = jnp.vectorize(core, signature="(6,n),(l,6),(l),(l),(v,6),(v),(v)->()")
    args = broadcast_batch((H, 2), (fd, 2), (fw, 1), (fs, 1), (vd, 2), (vw, 1), (vs, 1))
    return fn(*args)


# --- force closure and the Ferrari-Canny epsilon ------------------------------------------------


def _check_k(k) -> int:
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 3:
        raise ValueError(f"k: the friction cone needs an integer number of edges >= 3, got {k!r}")
    return int(k)


def primitive_wrenches(
    points: jax.Array,
    normals: jax.Array | None,
    com: jax.Array,
    mu: jax.Array,
    *,
    frames: jax.Array | None = None,
    reference: jax.Array | None = None,
    k: int = 8,
    torque_scale: jax.Array | None = None,
) -> jax.Array:
    """Primitive contact wrenches of hard-finger contacts with linearized friction cones.

    The Coulomb cone of eq. 2.26 is replaced by its inscribed pyramid with k edges
    f_ij = n̂_i + μ (cos(2πj/k) t̂_i + sin(2πj/k) ô_i) (unit normal component), j = 0..k-1;
    the wrench of each edge about the centre of mass is w_ij = G_i (1, μ cos, μ sin) (eqs.
    2.19, 2.23) = (f_ij, (c_i - cm) × f_ij / ρ), the moment divided by a length ρ
    (``torque_scale``) so that force and moment components are commensurate.

    Args:
      points: (..., nc, 3) contact points [m].
      normals: (..., nc, 3) inward normals (or None with ``frames``).
      com: (..., 3) centre of mass [m].
      mu: (...,) friction coefficient, > 0.
      frames: (..., nc, 3, 3) contact frames to use instead of ``contact_frames(normals,
        reference)``; only the edge angles (not the set of edges as k grows) depend on t̂.
      reference: reference direction for :func:`graspjax.contact_frames`.
      k: number of cone edges (static), >= 3.
      torque_scale: (...,) ρ [m], > 0. Default: the largest distance from the centre of mass
        to a contact, max_i |c_i - cm| (so ε is unchanged by scaling the whole grasp).
    Returns:
      W: (..., nc, k, 6) wrenches (force [N], moment / ρ [N]) per unit normal force.
    """
    k = _check_k(k)
    points = as_array("points", points, (None, 3))
    com = as_array("com", com, (3,))
    mu = as_array("mu", mu, ())
    check_positive("mu", mu)
    R = _resolve_frames(points, normals, frames, reference)
    if torque_scale is not None:
        torque_scale = as_array("torque_scale", torque_scale, ())
        check_positive("torque_scale", torque_scale)
        args = broadcast_batch((points, 2), (R, 3), (com, 1), (mu, 0), (torque_scale, 0))
    else:
        args = broadcast_batch((points, 2), (R, 3), (com, 1), (mu, 0))
    return _primitive_wrenches_batched(*args, k=k)


def _primitive_wrenches_core(p_world_contact, R_world_contact, p_world_com, mu, torque_scale=None, *, k):
    angles = 2.0 * jnp.pi * jnp.arange(k, dtype=p_world_contact.dtype) / k
    f_contact = jnp.stack([jnp.ones_like(angles), mu * jnp.cos(angles), mu * jnp.sin(angles)], -1)  # (k, 3)
    force = jnp.einsum("cab,jb->cja", R_world_contact, f_contact)  # (nc, k, 3), world frame
    lever = p_world_contact - p_world_com[None, :]  # c_i - cm, (nc, 3)
    if torque_scale is None:  # max_i |c_i - cm|, safe at 0 (all moments are 0 then)
        d2 = jnp.max(jnp.sum(lever * lever, axis=-1))
        positive = d2 > 0
        torque_scale = jnp.where(positive, jnp.sqrt(jnp.where(positive, d2, 1.0)), 1.0)
    moment = jnp.cross(jnp.broadcast_to(lever[:, None, :], force.shape), force)
    return jnp.concatenate([force, moment / torque_scale], axis=-1)


@functools.partial(jax.jit, static_argnames="k")
def _primitive_wrenches_batched(points, R, com, mu, torque_scale=None, *, k):
    core = functools.partial(_primitive_wrenches_core, k=k)
    if torque_scale is None:
        return jnp.vectorize(core, signature="(c,3),(c,3,3),(3),()->(c,k,6)")(points, R, com, mu)
    return jnp.vectorize(core, signature="(c,3),(c,3,3),(3),(),()->(c,k,6)")(points, R, com, mu, torque_scale)


# Affine rank test: the hull is flat when its smallest spread is below this fraction of the largest.
_FLAT_RTOL = 1e-10


def _hull_epsilon_one(W: np.ndarray) -> float:
    n, d = W.shape
    if n <= d:
        return 0.0
    spread = np.linalg.svd(W - W.mean(axis=0), compute_uv=False)
    if spread[0] == 0 or spread[-1] <= _FLAT_RTOL * spread[0]:
        return 0.0  # flat hull (affine rank < d): no ball fits, not force closure
    for options in (None, "QJ"):
        try:
            hull = ConvexHull(W, qhull_options=options)
        except QhullError:
            continue
        # Facets: unit outward normal a and offset b with a·x + b <= 0 inside; the signed
        # distance of the origin to facet plane f is -b_f (positive on the inner side).
        return float(np.min(-hull.equations[:, -1]))
    return 0.0


@full_precision
def wrench_hull_epsilon(wrenches) -> float | np.ndarray:
    """ε of the convex hull of a set of points: min over hull facets of the origin's distance.

    For points spanning a full-dimensional hull with the origin strictly inside, ε > 0 is the
    radius of the largest ball centred at the origin inside the hull. Otherwise ε <= 0: with
    the origin outside, ε = -(largest violation of a facet inequality), a lower bound on minus
    the distance from the origin to the hull; for a flat hull (affine rank < d, e.g. too few
    contacts), ε = 0. Host-side (Qhull via ``scipy.spatial.ConvexHull``, retried with the
    joggle option ``QJ`` if Qhull rejects the input).

    Args:
      wrenches: (..., n, d) points (d = 6 for wrenches).
    Returns:
      float for a single set, else an array (...,).
    """
    W = np.asarray(as_array("wrenches", wrenches, (None, None)))
    batch = W.shape[:-2]
    flat = W.reshape((-1,) + W.shape[-2:])
    eps = np.array([_hull_epsilon_one(w) for w in flat]).reshape(batch)
    return float(eps) if eps.ndim == 0 else eps


@full_precision
def ferrari_canny_epsilon(
    points,
    normals,
    com,
    mu,
    *,
    frames=None,
    reference=None,
    k: int = 8,
    torque_scale=None,
) -> float | np.ndarray:
    """Ferrari-Canny ε (the L1 / "Q1" metric) of a hard-finger grasp with linearized cones.

    The grasp wrench space of unit total normal force (Σ_i fn_i <= 1) is the convex hull of
    the primitive wrenches w_ij of :func:`primitive_wrenches`; ε is the radius of the largest
    ball centred at the origin inside it, = min over hull facets of the origin's distance
    (:func:`wrench_hull_epsilon`). ε > 0 iff the grasp is force closure with the k-edge pyramid
    cones (which are inscribed in the Coulomb cones, so force closure then holds for the true
    cones too); ε <= 0 otherwise (0 for a flat grasp wrench space, e.g. fewer than 3 contacts
    or 2 antipodal contacts, negative when the origin lies outside). ε depends on
    ``torque_scale`` ρ (default max_i |c_i - cm|, see :func:`primitive_wrenches`): pass an
    explicit ρ to compare grasps of different sizes.

    Host-side and not jittable: arguments must be concrete; leading axes are looped over.

    Args:
      points: (..., nc, 3) contact points [m].
      normals: (..., nc, 3) inward normals (or None with ``frames``).
      com: (..., 3) centre of mass [m].
      mu: (...,) friction coefficient, > 0.
      frames, reference: contact frames, as in :func:`graspjax.grasp_matrix`.
      k: number of friction-cone edges, >= 3 (default 8).
      torque_scale: ρ [m] (default: largest distance from the centre of mass to a contact).
    Returns:
      ε: float for one grasp, else an array (...,) [N per unit total normal force].
    """
    W = primitive_wrenches(
        points, normals, com, mu, frames=frames, reference=reference, k=k, torque_scale=torque_scale
    )
    W = W.reshape(W.shape[:-3] + (W.shape[-3] * W.shape[-2], 6))
    return wrench_hull_epsilon(W)


@full_precision
def is_force_closure(
    points,
    normals,
    com,
    mu,
    *,
    frames=None,
    reference=None,
    k: int = 8,
    torque_scale=None,
    tol: float = 1e-9,
) -> bool | np.ndarray:
    """Force closure (eqs. 2.27-2.28 solvable for every external wrench) with k-edge cones.

    True iff :func:`ferrari_canny_epsilon` > ``tol``. Host-side, as that function.

    Returns:
      bool for one grasp, else a bool array (...,).
    """
    eps = ferrari_canny_epsilon(
        points, normals, com, mu, frames=frames, reference=reference, k=k, torque_scale=torque_scale
    )
    out = np.asarray(eps) > tol
    return bool(out) if out.ndim == 0 else out
