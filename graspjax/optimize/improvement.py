"""Sequential grasp improvement (SGI) by KKT sensitivity analysis (thesis ch. 7, eqs. 7.1-7.22).

Parameters p = (h_1..h_nc, φ_1..φ_nc, wrist) ∈ R^{2nc+6} (R^16 for the DLR/HIT II, docs/model.md §7
erratum 5): surface coordinates of the contacts ((h, φ) on a cylinder, (θ, φ) on a sphere or
ellipsoid, :func:`graspjax.surface_frame`) and the wrist pose. The fingertips sit on the contact
points (fingertip radius r: the tip centre at c - r n̂), the joint angles follow by inverse
kinematics q = T(p) (eq. 7.11), and the inner problem is the exact-cone GFO (eq. 7.2-7.4). The
objective is eq. 7.12,

    z(f, p) = wF F(f) + wM M_ref / M(p) + wQ Q(p),

with M_ref a normalization of the manipulability (M ~ 1e-20 m^15 for this hand; the thesis'
"scaled manipulability inverse"), by default M at the initial grasp, so the term starts at wM.

:func:`kkt_sensitivities` builds the thesis' system U D = S (eqs. 7.17-7.20) with the smooth
cone form g_j = ft_j² + fo_j² - μ² fn_j² <= 0 and returns D = ∂(f, λ, μ, z)/∂p. It is
independent of the implicit differentiation in :mod:`graspjax.grasp.forces` (second-order-
cone KKT); the tests check that the two and finite differences of re-solves agree. The thesis
method assumes strict complementarity and a regular point. Unloaded contacts (fn = 0, common at
the optimum), where g has a zero gradient, are handled by holding their force at zero (df_j = 0,
valid while their cone dual is strictly interior); weakly active cones (g = 0 with μ = 0), an
unloaded contact whose dual is on its cone's boundary, and a singular U are reported in
``status`` (the D returned is then a regularized one).

:func:`improve` runs Algorithm 1 with the thesis' sign-step rule (Algorithm 2) or a
gradient step with a backtracking line search on the re-solved objective. Both stop on an
insignificant improvement, a finger collision (neighbouring fingertips closer than two distal
link radii, or their order reversed) or a joint limit (IK outside the limits), and return the
last grasp that satisfied all of them. These are the thesis' constraints: finger links may still
pass through the object (docs/model.md §5, "Caution"), so results are a reproduction of ch. 7, not
physically checked grasps.

Longer than 500 lines: thesis ch. 7 in one place -- the KKT sensitivities and the two SGI step
rules that use them, with their stopping rules.
"""

from __future__ import annotations

import enum
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from graspjax._validation import as_array, check_choice, check_positive
from graspjax.grasp.contacts import grasp_matrix
from graspjax.grasp.forces import GFOStatus, solve_gfo
from graspjax.grasp.metrics import force_norm, joint_limit_distance, log_manipulability
from graspjax.model.hand import HandModel
from graspjax.model.kinematics import hand_jacobian, inverse_kinematics
from graspjax.model.objects import Cylinder, weight_wrench
from graspjax.model.surfaces import surface_frame
from graspjax.solvers.linalg import full_precision
from graspjax.status import Status, StatusFlags

__all__ = [
    "GraspState",
    "SGIResult",
    "SGIStatus",
    "SensitivityStatus",
    "Sensitivities",
    "grasp_state",
    "improve",
    "kkt_sensitivities",
    "sgi_objective",
]


class SensitivityStatus(StatusFlags):
    """Bit flags of :func:`kkt_sensitivities` (0 = regular point, D is the exact sensitivity)."""

    REGULAR = 0
    GFO_UNSOLVED = 1
    APEX_CONTACT = 2
    WEAKLY_ACTIVE = 4
    SINGULAR_U = 8
    JOINT_LIMITS = 16

    MESSAGES = enum.nonmember({
        "REGULAR": "a regular point: D is the exact sensitivity",
        "GFO_UNSOLVED": "no optimal force (infeasible, not converged, NaN)",
        "APEX_CONTACT": "a contact carries no force and its dual is not strictly inside the cone",
        "WEAKLY_ACTIVE": "a cone on its boundary with a zero multiplier",
        "SINGULAR_U": "U (eq. 7.18) numerically singular",
        "JOINT_LIMITS": "q = T(p) outside the joint limits (or unreachable)",
    })


class GraspState(NamedTuple):
    """Everything z(p) is made of, at one parameter vector p (see :func:`grasp_state`)."""

    p_world_contact: jax.Array  # (nc, 3) contact points [m]
    R_world_contact: jax.Array  # (nc, 3, 3) contact frames [n̂ t̂ ô]
    wrist: jax.Array  # (6,)
    q: jax.Array  # (nq,) joint angles from IK [rad]
    within_limits: jax.Array  # () bool, all fingers reachable and within limits
    G: jax.Array  # (6, 3 nc)
    log_M: jax.Array  # () log manipulability
    Q: jax.Array  # () joint-limit distance (eq. 2.36)


def _split(p, nc: int):
    coords = jnp.stack([p[:nc], p[nc : 2 * nc]], axis=-1)
    return coords, p[2 * nc :]


@full_precision
def grasp_state(hand: HandModel, obj, p) -> GraspState:
    """Contacts, joint angles (IK, eq. 7.11), grasp matrix and the metrics M, Q at p.

    Args:
      hand: the hand model (one contact per finger, nc = hand.n_fingers).
      obj: a Cylinder, Sphere or Ellipsoid (objects with surface coordinates).
      p: (2 nc + 6,) parameters (coordinates 1 of all contacts, coordinates 2, wrist).
    """
    nc = hand.n_fingers
    coords, wrist = _split(p, nc)
    p_c, R_c = surface_frame(obj, coords)
    p_tip = p_c - hand.fingertip_radius * R_c[:, :, 0]
    ik = inverse_kinematics(hand, p_tip, wrist)
    J = hand_jacobian(hand, ik.q, wrist, R_c, p_c)
    return GraspState(
        p_world_contact=p_c,
        R_world_contact=R_c,
        wrist=wrist,
        q=ik.q,
        within_limits=jnp.all(ik.within_limits),
        G=grasp_matrix(p_c, None, obj.position, frames=R_c),
        log_M=log_manipulability(J),
        Q=joint_limit_distance(ik.q, hand.q_min, hand.q_max),
    )


def _pose_terms(weights, log_m_ref, state: GraspState):
    """wM M_ref/M + wQ Q, the f-independent part of z (eq. 7.12)."""
    return weights[1] * jnp.exp(log_m_ref - state.log_M) + weights[2] * state.Q


@full_precision
def sgi_objective(hand: HandModel, obj, p, *, mu=0.8, weights=(1.0, 1.0, 1.0), log_m_ref=0.0, gravity=(0.0, -9.81, 0.0)):
    """z(p) = wF F*(p) + wM M_ref/M(p) + wQ Q(p) (eq. 7.12) with F* the exact-cone GFO optimum.

    Differentiable in p (implicit differentiation of the GFO). Returns (z, F*, M_ref/M, Q, GFO status).
    """
    weights = jnp.asarray(weights, dtype=jnp.asarray(p).dtype)
    state = grasp_state(hand, obj, p)
    res = solve_gfo(state.G, weight_wrench(obj, gravity), mu)
    inv_m = jnp.exp(log_m_ref - state.log_M)
    return weights[0] * res.F + weights[1] * inv_m + weights[2] * state.Q, res.F, inv_m, state.Q, res.status


class Sensitivities(NamedTuple):
    """Result of :func:`kkt_sensitivities` (no batch axes).

    Attributes:
      D: (4 nc + 7, 2 nc + 6) = ∂(f, λ, μ, z)/∂p, eq. 7.20. Rows: f (3 nc, contact frames),
        λ (6, multipliers of G f + w_ext = 0), μ (nc, multipliers of g_j <= 0), z (1). The
        multipliers are those of min_f z (wF times those of min F).
      var: (4 nc + 7,) the optimal state (f*, λ*, μ*, z*), Alg. 1's ``var``.
      active: (nc,) bool, cones on their boundary with a positive multiplier.
      status: () int32, :class:`SensitivityStatus` bit flags.
      gfo_status: () int32, the GFO's :class:`graspjax.GFOStatus`.
      u_rcond: () reciprocal condition estimate of U (columns scaled to unit norm).
    """

    D: jax.Array
    var: jax.Array
    active: jax.Array
    status: jax.Array
    gfo_status: jax.Array
    u_rcond: jax.Array


def _cone_g(f, mu):
    fb = f.reshape(-1, 3)
    return fb[:, 1] ** 2 + fb[:, 2] ** 2 - mu**2 * fb[:, 0] ** 2


@full_precision
def kkt_sensitivities(hand: HandModel, obj, p, *, mu=0.8, weights=(1.0, 1.0, 1.0), log_m_ref=0.0,
                      gravity=(0.0, -9.81, 0.0)) -> Sensitivities:
    """Thesis ch. 7 sensitivities D = U⁻¹ S of the optimal state (eqs. 7.13-7.20).

    At the GFO optimum f* with multipliers λ* (equalities h = G(p) f + w_ext = 0) and μ*
    (cones g_j = ft² + fo² - μ² fn² <= 0), differentiating the KKT conditions (7.5)-(7.9) and
    z = wF F + wM M_ref/M + wQ Q gives

        U = [[z_f, 0, 0, -1], [z_ff + Σ μ_j g_j,ff, h_f, g_f, 0], [h_fᵀ, 0, 0, 0], [g_fᵀ, 0, 0, 0]]
        S = [-z_p; -Σ λ_k h_k,fp; -h_pᵀ; 0]

    (7.18, 7.19; rows of inactive cones are replaced by dμ_j = 0). λ*, μ* come from the
    second-order-cone duals: λ* = wF y, μ*_j = wF z_j0 / (2 μ fn_j). Jittable; no batch axes.

    Args:
      hand, obj, p: as in :func:`grasp_state`.
      mu: friction coefficient.
      weights: (wF, wM, wQ) of eq. 7.12.
      log_m_ref: log of the manipulability normalization M_ref.
      gravity: gravitational acceleration [m/s²] for the weight w_ext.
    Returns:
      :class:`Sensitivities`.
    """
    p = as_array("p", p, (2 * hand.n_fingers + 6,))
    if p.ndim != 1:
        raise ValueError(f"p: expected one parameter vector of shape ({2 * hand.n_fingers + 6},), got {tuple(p.shape)}")
    dtype = p.dtype
    nc = hand.n_fingers
    nf, npar = 3 * nc, p.shape[0]
    wF, wM, wQ = (jnp.asarray(v, dtype) for v in weights)
    mu = jnp.asarray(mu, dtype)
    w_ext = weight_wrench(obj, gravity).astype(dtype)
    eps = jnp.finfo(dtype).eps

    state = grasp_state(hand, obj, p)
    res = solve_gfo(state.G, w_ext, mu)
    solved = GFOStatus.ok(res.status)
    f = jax.lax.stop_gradient(jnp.where(solved, res.f, 0.0))
    fn = f[0::3]
    F = force_norm(f)
    lam = jax.lax.stop_gradient(jnp.where(solved, wF * res.eq_multipliers, 0.0))
    z0 = jnp.where(solved, res.cone_duals[:, 0], 0.0)
    f_scale = jnp.maximum(F, jnp.finfo(dtype).tiny)
    apex = fn <= jnp.sqrt(eps) * f_scale
    mult = jnp.where(apex, 0.0, wF * z0 / (2.0 * mu * jnp.where(apex, 1.0, fn)))
    mult_scale = jnp.maximum(jnp.max(jnp.abs(mult)), jnp.finfo(dtype).tiny)
    g_val = _cone_g(f, mu)
    on_boundary = jnp.abs(g_val) <= 1e-6 * f_scale**2
    active = (mult > 1e-6 * mult_scale) & ~apex
    weakly = on_boundary & ~active & ~apex
    zc = res.cone_duals
    dual_interior = zc[:, 0] - jnp.linalg.norm(zc[:, 1:], axis=1) > 1e-6 * jnp.maximum(jnp.max(jnp.abs(zc)), jnp.finfo(dtype).tiny)

    def pose_z(p_):
        return _pose_terms(jnp.stack([wF, wM, wQ]), log_m_ref, grasp_state(hand, obj, p_))

    def h(f_, p_):
        return grasp_state(hand, obj, p_).G @ f_ + w_ext

    z_f = wF * jax.grad(force_norm)(f)
    z_ff = wF * jax.hessian(force_norm)(f)
    g_f = jax.jacfwd(_cone_g)(f, mu).T  # (3nc, nc)
    g_ff = jax.hessian(lambda f_: jnp.dot(mult * active, _cone_g(f_, mu)))(f)
    h_f = state.G.T  # (3nc, 6) = ∇_f h
    z_p = jax.grad(pose_z)(p)  # F(f) does not depend on p
    lam_h_fp = jax.jacfwd(lambda p_: jax.grad(lambda f_: jnp.dot(lam, h(f_, p_)))(f))(p)  # (3nc, npar)
    h_p = jax.jacfwd(lambda p_: h(f, p_))(p)  # (6, npar)

    act = active.astype(dtype)
    n_var = nf + 6 + nc + 1
    U = jnp.zeros((n_var, n_var), dtype)
    U = U.at[0, :nf].set(z_f).at[0, n_var - 1].set(-1.0)  # (7.13)
    U = U.at[1 : 1 + nf, :nf].set(z_ff + g_ff)  # (7.14)
    U = U.at[1 : 1 + nf, nf : nf + 6].set(h_f)
    U = U.at[1 : 1 + nf, nf + 6 : nf + 6 + nc].set(g_f * act[None, :])
    U = U.at[1 + nf : 7 + nf, :nf].set(h_f.T)  # (7.15)
    r0 = 7 + nf  # (7.16): active cones stay active; inactive: dμ_j = 0
    U = U.at[r0 : r0 + nc, :nf].set(g_f.T * act[:, None])
    U = U.at[r0 + jnp.arange(nc), nf + 6 + jnp.arange(nc)].set(1.0 - act)
    S = jnp.concatenate([-z_p[None, :], -lam_h_fp, -h_p, jnp.zeros((nc, npar), dtype)], axis=0)
    # Contacts at the apex (fn = 0, their SOC dual strictly inside the cone): the smooth form g
    # has a zero gradient there, so U would be singular. The force stays zero under small
    # perturbations, so their stationarity rows (which only define the multiplier of f_j = 0)
    # are replaced by df_j = 0.
    apex3 = jnp.repeat(apex, 3)
    rows = jnp.where(apex3[:, None], jnp.eye(nf, n_var, dtype=dtype), U[1 : 1 + nf])
    U = U.at[1 : 1 + nf].set(rows)
    S = S.at[1 : 1 + nf].set(jnp.where(apex3[:, None], 0.0, S[1 : 1 + nf]))
    col_scale = 1.0 / jnp.maximum(jnp.linalg.norm(U, axis=0), jnp.finfo(dtype).tiny)
    Us = U * col_scale[None, :]
    sv = jnp.linalg.svd(Us, compute_uv=False)
    u_rcond = sv[-1] / sv[0]
    singular = ~(u_rcond > 1e3 * eps)
    # where U is singular, a Tikhonov-regularized least-squares solve keeps D finite
    reg = jnp.sqrt(eps) * sv[0]
    D_exact = jnp.linalg.solve(jnp.where(singular, jnp.eye(n_var, dtype=dtype), Us), S)
    D_reg = jnp.linalg.solve(Us.T @ Us + reg**2 * jnp.eye(n_var, dtype=dtype), Us.T @ S)
    D = jnp.where(singular, D_reg, D_exact) * col_scale[:, None]
    mult_out = jnp.where(active, mult, 0.0)
    z_star = wF * F + pose_z(p)
    var = jnp.concatenate([f, lam, mult_out, z_star[None]])
    status = (
        jnp.where(solved, 0, SensitivityStatus.GFO_UNSOLVED)
        | jnp.where(jnp.any(apex & ~dual_interior) & solved, SensitivityStatus.APEX_CONTACT, 0)
        | jnp.where(jnp.any(weakly) & solved, SensitivityStatus.WEAKLY_ACTIVE, 0)
        | jnp.where(singular & solved, SensitivityStatus.SINGULAR_U, 0)
        | jnp.where(state.within_limits, 0, SensitivityStatus.JOINT_LIMITS)
    ).astype(jnp.int32)
    nan = jnp.full_like(D, jnp.nan)
    return Sensitivities(D=jnp.where(solved, D, nan), var=jnp.where(solved, var, jnp.nan), active=active,
                         status=status, gfo_status=res.status, u_rcond=u_rcond)


# --- Algorithm 1 (SGI) -------------------------------------------------------------------------


class SGIStatus(Status):
    """Why :func:`improve` stopped (``SGIResult.status``); ``SGIStatus.ok`` = it stopped by one of
    Algorithm 1's rules: no significant improvement is left, or the next step would violate a
    constraint (the returned grasp satisfies them all). MAX_ITERATIONS (still improving when the
    cap was reached) and SENSITIVITIES_UNAVAILABLE are not ok."""

    MAX_ITERATIONS = 0, "max iterations"
    INSIGNIFICANT_PREDICTED_IMPROVEMENT = 1, "insignificant predicted improvement"
    NO_IMPROVEMENT = 2, "no improvement of the re-solved z in `patience` steps"
    INSIGNIFICANT_IMPROVEMENT = 3, "insignificant improvement"
    NO_ACCEPTABLE_STEP = 4, "no acceptable step (line search)"
    JOINT_LIMIT = 5, "joint limit"
    FORCE_CLOSURE_LOST = 6, "force closure lost"
    FINGER_COLLISION = 7, "finger collision"
    SENSITIVITIES_UNAVAILABLE = 8, "sensitivities unavailable (GFO unsolved)"

    OK = enum.nonmember((1, 2, 3, 4, 5, 6, 7))


class SGIResult(NamedTuple):
    """Result of :func:`improve` (host arrays).

    Attributes:
      method: "sign" (Alg. 2) or "line_search".
      p: (2 nc + 6,) the best grasp found that satisfies every stopping constraint.
      q: (nq,) its joint angles (IK).
      iterations: steps taken (accepted).
      status: why the loop ended, an :class:`SGIStatus` (``stop_reason`` is its message).
      history: per iterate (the initial one first), arrays "p", "z", "F", "inv_M" (M_ref/M),
        "Q", "predicted_dz" (first-order prediction D_z·dp of the step that led there; NaN for
        the start), "step" (max |dp_i| / ε_i).
      log_m_ref: the manipulability normalization used.
    """

    method: str
    p: np.ndarray
    q: np.ndarray
    iterations: int
    status: int
    history: dict
    log_m_ref: float

    @property
    def stop_reason(self) -> str:
        """Why the loop ended, in words: the message of :attr:`status` (what ``improve.json`` records)."""
        return SGIStatus(int(self.status)).message


def default_steps(obj, nc: int = 5) -> np.ndarray:
    """Per-parameter step sizes ε of Alg. 2: 0.5 mm along h (cylinder) or 0.01 rad in θ, 0.01 rad
    in φ, 0.5 mm and 0.005 rad for the wrist."""

    first = 5e-4 if isinstance(obj, Cylinder) else 1e-2
    return np.concatenate([np.full(nc, first), np.full(nc, 1e-2), np.full(3, 5e-4), np.full(3, 5e-3)])


def _coordinate_bounds(obj, nc: int):
    """Box bounds on the contact coordinates (cylinder: |h| <= H/2 - 5 mm; θ ∈ [0.05, π - 0.05])."""

    if isinstance(obj, Cylinder):
        half = 0.5 * float(obj.height) - 5e-3
        lo1, hi1 = -half, half
    else:
        lo1, hi1 = 0.05, math.pi - 0.05
    lo = np.concatenate([np.full(nc, lo1), np.full(nc, -np.inf), np.full(6, -np.inf)])
    hi = np.concatenate([np.full(nc, hi1), np.full(nc, np.inf), np.full(6, np.inf)])
    return lo, hi


def fingertip_collision(hand: HandModel, p_world_contact, reference_world_contact, d_min=None) -> bool:
    """Alg. 1's collision rule, made geometric: neighbouring fingers (index..pinky, in order)
    closer than two distal link radii, or their order reversed relative to the reference grasp
    (the sign of (c_{k+1} - c_k) · (c⁰_{k+1} - c⁰_k) turns negative). ``d_min`` overrides the
    distance [m]. Host-side."""
    c = np.asarray(p_world_contact)
    c0 = np.asarray(reference_world_contact)
    d_min = 2.0 * float(np.asarray(hand.link_radii)[2]) if d_min is None else float(d_min)
    for k in range(1, c.shape[0] - 1):
        d = c[k + 1] - c[k]
        if np.linalg.norm(d) < d_min or float(d @ (c0[k + 1] - c0[k])) <= 0.0:
            return True
    return False


def improve(hand: HandModel, obj, p0, *, mu=0.8, weights=(1.0, 1.0, 1.0), method: str = "sign", steps=None,
            delta: float = 1e-5, max_iterations: int = 400, gravity=(0.0, -9.81, 0.0), log_m_ref=None,
            patience: int = 10, min_fingertip_distance=None) -> SGIResult:
    """Sequential grasp improvement (Algorithm 1) from a feasible grasp p0.

    Each iteration computes the sensitivities D (:func:`kkt_sensitivities`), picks a step dp,
    predicts the change of the optimal state D·dp (eq. 7.21), moves p (eq. 7.22) and re-solves
    the GFO exactly at the new p (the thesis propagates ``var + dvar``; the re-solve keeps the
    reported F exact and costs one small cone program).

    Methods:
      "sign": Algorithm 2, dp_i = -ε_i sign(∂z/∂p_i). Stops when the predicted decrease
        -D_z·dp < δ, or when the re-solved z has not improved on the best for ``patience`` steps.
      "line_search": projected gradient, dp = -α ε ⊙ (ε ⊙ ∇z) / ‖ε ⊙ ∇z‖∞ with a backtracking
        (Armijo) line search on the re-solved z; α starts at 2× the last accepted one (≤ 64);
        the contact coordinates are clipped to the object's box. Stops when the accepted
        decrease is below δ or no α ≥ 1/64 is acceptable.
    Both stop at a finger collision (:func:`fingertip_collision`), a joint limit (IK outside
    the limits) or a lost force closure, keeping the last grasp that satisfied them.

    Args:
      hand, obj, p0: as in :func:`grasp_state`; p0 must satisfy the constraints.
      mu: friction coefficient.
      weights: (wF, wM, wQ) of eq. 7.12.
      method: "sign" or "line_search".
      steps: (2 nc + 6,) ε; default :func:`default_steps`.
      delta: δ, the significant improvement of z.
      max_iterations: iteration cap.
      gravity: for the weight.
      log_m_ref: log M_ref; default log M(p0) (the "scaled manipulability inverse" starts at 1).
      patience: "sign" only, see above.
      min_fingertip_distance: collision distance of neighbouring fingertips [m]; default two
        distal link radii (16 mm on the DLR/HIT II).
    Returns:
      :class:`SGIResult`.
    Raises:
      ValueError: p0 is not a valid starting grasp (joint limits, force closure, collision).
    """
    check_choice("method", method, ("sign", "line_search"))
    nc = hand.n_fingers
    p0 = np.asarray(as_array("p0", p0, (2 * nc + 6,)), np.float64).copy()
    if p0.ndim != 1:
        raise ValueError(f"p0: expected one parameter vector of shape ({2 * nc + 6},), got {p0.shape}")
    eps_steps = default_steps(obj, nc) if steps is None else np.asarray(steps, np.float64)
    if eps_steps.shape != p0.shape:
        raise ValueError(f"steps: expected shape {p0.shape}, got {eps_steps.shape}")
    check_positive("steps", eps_steps)
    check_positive("delta", delta, allow_zero=True)
    lo, hi = _coordinate_bounds(obj, nc)
    state0 = grasp_state(hand, obj, p0)
    if log_m_ref is None:
        log_m_ref = float(state0.log_M)
    kw = dict(mu=mu, weights=tuple(float(w) for w in weights), log_m_ref=log_m_ref, gravity=gravity)
    sens_fn, eval_fn = _compiled(hand, obj, kw)

    def evaluate(p):
        z, F, inv_m, Q, gfo_status, within, p_c, _ = (np.asarray(v) for v in eval_fn(jnp.asarray(p)))
        valid = bool(within) and bool(GFOStatus.ok(int(gfo_status)))
        return dict(z=float(z), F=float(F), inv_M=float(inv_m), Q=float(Q)), valid, p_c, within, gfo_status

    start, valid, c_ref, within, gfo_status = evaluate(p0)
    if not bool(within):
        raise ValueError("p0: the initial grasp violates the joint limits (IK outside the limits)")
    if not GFOStatus.ok(int(gfo_status)):
        raise ValueError("p0: no optimal grasp force at the initial grasp (GFO status %d)" % int(gfo_status))
    d_min = min_fingertip_distance
    if fingertip_collision(hand, c_ref, c_ref, d_min):
        raise ValueError("p0: neighbouring fingertips of the initial grasp collide")

    hist = {k: [v] for k, v in start.items()}
    hist["p"], hist["predicted_dz"], hist["step"] = [p0.copy()], [np.nan], [0.0]
    p, cur = p0.copy(), start
    best_p, best_z, since_best = p0.copy(), start["z"], 0
    alpha, stop = 1.0, SGIStatus.MAX_ITERATIONS
    it = 0
    while it < max_iterations:
        sens = sens_fn(jnp.asarray(p))
        grad = np.asarray(sens.D)[-1]
        if not np.all(np.isfinite(grad)):
            stop = SGIStatus.SENSITIVITIES_UNAVAILABLE
            break
        if method == "sign":
            dp = np.where(grad > 0, -eps_steps, eps_steps)  # Algorithm 2
            predicted = float(grad @ dp)
            if predicted >= -delta:
                stop = SGIStatus.INSIGNIFICANT_PREDICTED_IMPROVEMENT
                break
            p_new = p + dp
            new, valid, c_new, within, _ = evaluate(p_new)
            reason = _violation(valid, within, hand, c_new, c_ref, d_min)
            if reason:
                stop = reason
                break
        else:
            scaled = eps_steps * grad
            direction = -eps_steps * scaled / max(np.max(np.abs(scaled)), 1e-300)
            alpha = min(2.0 * alpha, 64.0)
            accepted = False
            reason = None
            while alpha >= 1.0 / 64.0:
                p_new = np.clip(p + alpha * direction, lo, hi)
                new, valid, c_new, within, _ = evaluate(p_new)
                reason = _violation(valid, within, hand, c_new, c_ref, d_min)
                if reason is None and new["z"] <= cur["z"] + 1e-4 * float(grad @ (p_new - p)):
                    accepted = True
                    break
                alpha *= 0.5
            if not accepted:
                stop = reason or SGIStatus.NO_ACCEPTABLE_STEP
                break
            dp = p_new - p
            predicted = float(grad @ dp)
        it += 1
        p, cur = p_new, new
        for k, v in cur.items():
            hist[k].append(v)
        hist["p"].append(p.copy())
        hist["predicted_dz"].append(predicted)
        hist["step"].append(float(np.max(np.abs(dp) / eps_steps)))
        if cur["z"] < best_z - (delta if method == "sign" else 0.0):
            best_p, best_z, since_best = p.copy(), cur["z"], 0
        else:
            since_best += 1
        if method == "sign" and since_best >= patience:
            stop = SGIStatus.NO_IMPROVEMENT
            break
        if method == "line_search" and hist["z"][-2] - cur["z"] < delta:
            stop = SGIStatus.INSIGNIFICANT_IMPROVEMENT
            break
    if method == "line_search":
        best_p = p
    q_best = np.asarray(grasp_state(hand, obj, jnp.asarray(best_p)).q)
    return SGIResult(method=method, p=best_p, q=q_best, iterations=it, status=stop,
                     history={k: np.asarray(v) for k, v in hist.items()}, log_m_ref=float(log_m_ref))


def _violation(valid_gfo_and_limits, within, hand, c_new, c_ref, d_min):
    """The stopping constraint a trial grasp violates (:class:`SGIStatus`), checked in this order, or None."""
    if not bool(within):
        return SGIStatus.JOINT_LIMIT
    if not valid_gfo_and_limits:
        return SGIStatus.FORCE_CLOSURE_LOST
    if fingertip_collision(hand, c_new, c_ref, d_min):
        return SGIStatus.FINGER_COLLISION
    return None


@jax.jit
def _sens_jit(hand, obj, p, mu, weights, log_m_ref, gravity):
    return kkt_sensitivities(hand, obj, p, mu=mu, weights=weights, log_m_ref=log_m_ref, gravity=gravity)


def _evaluate(hand, obj, p, mu, weights, log_m_ref, gravity):
    """z, F, M_ref/M, Q, GFO status, within limits, contact points, forces f* at p."""
    state = grasp_state(hand, obj, p)
    res = solve_gfo(state.G, weight_wrench(obj, gravity), mu)
    inv_m = jnp.exp(log_m_ref - state.log_M)
    z = weights[0] * res.F + weights[1] * inv_m + weights[2] * state.Q
    return z, res.F, inv_m, state.Q, res.status, state.within_limits, state.p_world_contact, res.f


_eval_jit = jax.jit(_evaluate)


def _compiled(hand, obj, kw):
    """The jitted sensitivity and evaluation functions with the settings bound (traced, so one
    compilation serves every hand, object pose and setting of the same types)."""
    args = (jnp.asarray(kw["mu"], jnp.float64 if jax.config.jax_enable_x64 else jnp.float32),
            jnp.asarray(kw["weights"]), jnp.asarray(kw["log_m_ref"]), jnp.asarray(kw["gravity"]))
    return (lambda p: _sens_jit(hand, obj, p, *args)), (lambda p: _eval_jit(hand, obj, p, *args))
