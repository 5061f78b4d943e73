"""Primal-dual interior-point solver of the GFO cone program, one problem, fixed shapes.

The problem (``graspjax.grasp.forces`` states it and owns the public API) is

    min t  s.t.  [G 0] x = -w,   s = -Gc x ∈ K,   K = Q^{nc+1} × (Q³)^nc,

x = (f (3 nc), t), with Gc's rows (t, fn_1..fn_nc) and (μ fn_i, ft_i, fo_i). It is solved on the
homogeneous self-dual embedding (Mehrotra predictor-corrector with Nesterov-Todd scaling, as
ECOS and Clarabel do), which certifies infeasibility (no force-closure force exists) instead
of returning a plausible force.

The Newton systems are solved by dense LU of the scaled quasi-definite form
[[δI, Aᵀ, Mᵀ], [A, -δI, 0], [M, 0, -I]], M = W⁻¹ Gc, plus iterative refinement (:func:`_dense_kkt`).
In float64, ``NEWTON_SOLVE = "structured"`` selects block elimination instead
(:func:`_structured_kkt`: each contact's 6 × 6 block in closed form, then a 13 × 13 LU for five
contacts), faster but not yet robust on degenerate problems (docs/solver.md). The normal equations
(Gcᵀ W⁻² Gc, condition up to 1e18 near the optimum) stalled at ~1e-9 (docs/solver.md).

Everything here is private: the public wrapper adds validation, batching, NaN masking of
unsolved problems and implicit differentiation.
"""

from __future__ import annotations

import enum
from typing import NamedTuple

import jax
import jax.numpy as jnp

from graspjax.solvers import linalg as _linalg
from graspjax.status import Status

_REFINEMENT_STEPS = 3  # iterative-refinement steps of each Newton solve
# the float64 Newton solve, read when solve_socp is traced: "dense" (_dense_kkt, the default) or
# "structured" (_structured_kkt: 2.2-2.4x faster at batches >= 1024 on the 2-core CPU, but not robust
# on degenerate problems -- a box grasp's push that the dense solve converges in 10 iterations ended
# NUMERICAL_FAILURE after 20, and 1 of 4 096 random grasps; docs/solver.md). Opt-in until that is fixed;
# benchmarks/gfo.py times both in one run.
NEWTON_SOLVE = "dense"


class IPMStatus(Status):
    """Status of the interior point method (:func:`solve_socp`); ``IPMStatus.ok`` = CONVERGED."""

    CONVERGED = 0, "primal and dual residuals and the gap within the tolerance"
    INFEASIBLE = 1, "a primal infeasibility certificate"
    MAX_ITERATIONS = 2, "the iteration bound was reached"
    NUMERICAL_FAILURE = 3, "NaN/inf in the data or the iterates"

    OK = enum.nonmember((0,))


class IPMSolution(NamedTuple):
    """Final iterate in the caller's scale, always finite (the last finite iterate).

    x = (f, t), y (6) multipliers of [G 0] x = -w, z (m) cone duals, s = -Gc x (m) slacks,
    with c + Aᵀy + Gcᵀz = 0 and s ∘ z ≈ 0 at convergence.
    """

    x: jax.Array
    y: jax.Array
    z: jax.Array
    s: jax.Array
    iterations: jax.Array
    status: jax.Array
    primal_residual: jax.Array
    dual_residual: jax.Array
    gap: jax.Array


# --- second-order-cone algebra, for a group of k cones of equal dimension d: arrays (k, d) ------


def _jdot(u, v):
    return u[:, 0] * v[:, 0] - jnp.sum(u[:, 1:] * v[:, 1:], axis=1)


def jordan_product(u, v):
    """u ∘ v = (uᵀv, u0 v1 + v0 u1)."""
    return jnp.concatenate([jnp.sum(u * v, axis=1, keepdims=True), u[:, :1] * v[:, 1:] + v[:, :1] * u[:, 1:]], axis=1)


def _jordan_solve(lam, d):
    """x with lam ∘ x = d."""
    det = _jdot(lam, lam)
    x0 = (lam[:, 0] * d[:, 0] - jnp.sum(lam[:, 1:] * d[:, 1:], axis=1)) / det
    x1 = (d[:, 1:] - x0[:, None] * lam[:, 1:]) / lam[:, :1]
    return jnp.concatenate([x0[:, None], x1], axis=1)


def nt_scaling(s, z):
    """Nesterov-Todd scaling of each cone: matrices W (k, d, d) with W z = W⁻¹ s = λ, and λ."""
    k, d = s.shape
    s_norm = jnp.sqrt(_jdot(s, s))
    z_norm = jnp.sqrt(_jdot(z, z))
    s_bar = s / s_norm[:, None]
    z_bar = z / z_norm[:, None]
    gamma = jnp.sqrt(0.5 * (1.0 + jnp.sum(s_bar * z_bar, axis=1)))
    J = jnp.concatenate([jnp.ones((1,), s.dtype), -jnp.ones((d - 1,), s.dtype)])
    w_bar = (s_bar + z_bar * J[None, :]) / (2.0 * gamma[:, None])  # w̄ᵀ J w̄ = 1
    eta = jnp.sqrt(s_norm / z_norm)

    def hyperbolic(wb):  # M(w̄) = [[w̄0, w̄1ᵀ], [w̄1, I + w̄1 w̄1ᵀ / (1 + w̄0)]]
        w0, w1 = wb[:, :1], wb[:, 1:]
        top = jnp.concatenate([w0, w1], axis=1)[:, None, :]
        eye = jnp.broadcast_to(jnp.eye(d - 1, dtype=s.dtype), (k, d - 1, d - 1))
        bottom = jnp.concatenate([w1[:, :, None], eye + w1[:, :, None] * w1[:, None, :] / (1.0 + w0[:, :, None])], axis=2)
        return jnp.concatenate([top, bottom], axis=1)

    W = eta[:, None, None] * hyperbolic(w_bar)
    W_inv = hyperbolic(w_bar * J[None, :]) / eta[:, None, None]
    lam = jnp.sum(W * z[:, None, :], axis=2)
    return W, W_inv, lam


def _max_step(x, dx):
    """Largest α >= 0 with x + α dx in the cones (x interior); +inf if unbounded. (k,)"""
    sq = jnp.sqrt(_jdot(x, x))
    x_bar = x / sq[:, None]
    rho0 = (x_bar[:, 0] * dx[:, 0] - jnp.sum(x_bar[:, 1:] * dx[:, 1:], axis=1)) / sq
    rho1 = dx[:, 1:] / sq[:, None] - ((rho0 + dx[:, 0] / sq) / (x_bar[:, 0] + 1.0))[:, None] * x_bar[:, 1:]
    denom = jnp.linalg.norm(rho1, axis=1) - rho0
    return jnp.where(denom > 0, 1.0 / jnp.where(denom > 0, denom, 1.0), jnp.inf)


# --- the conic program --------------------------------------------------------------------------


class Cones(NamedTuple):
    nc: int

    @property
    def m(self):
        return (self.nc + 1) + 3 * self.nc

    def split(self, v):
        return v[: self.nc + 1][None, :], v[self.nc + 1 :].reshape(self.nc, 3)

    def join(self, a, b):
        return jnp.concatenate([a.reshape(-1), b.reshape(-1)])

    def map2(self, fn, u, v):
        ua, ub = self.split(u)
        va, vb = self.split(v)
        return self.join(fn(ua, va), fn(ub, vb))

    def identity(self, dtype):
        e = jnp.zeros(self.m, dtype)
        return e.at[0].set(1.0).at[self.nc + 1 + 3 * jnp.arange(self.nc)].set(1.0)


def cone_matrix(nc: int, mu, dtype):
    """Gc with s = -Gc x: rows (t, fn_1..fn_nc) then (μ fn_i, ft_i, fo_i); x = (f (3nc), t)."""
    n = 3 * nc + 1
    rows0 = jnp.zeros((nc + 1, n), dtype).at[0, n - 1].set(-1.0)
    rows0 = rows0.at[1 + jnp.arange(nc), 3 * jnp.arange(nc)].set(-1.0)
    rows = jnp.zeros((3 * nc, n), dtype)
    idx = jnp.arange(nc)
    rows = rows.at[3 * idx, 3 * idx].set(-mu)
    rows = rows.at[3 * idx + 1, 3 * idx + 1].set(-1.0)
    rows = rows.at[3 * idx + 2, 3 * idx + 2].set(-1.0)
    return jnp.concatenate([rows0, rows], axis=0)


def solve_socp(G, w, mu, max_iterations: int, tol) -> IPMSolution:
    """Interior-point solve of one GFO cone program (no batch axes); see the module docstring."""
    dtype = G.dtype
    nc = G.shape[1] // 3
    n, p = 3 * nc + 1, 6
    cones = Cones(nc)
    m = cones.m
    w_scale = jnp.maximum(jnp.linalg.norm(w), jnp.finfo(dtype).tiny)
    b = -w / w_scale
    A = jnp.concatenate([G, jnp.zeros((p, 1), dtype)], axis=1)
    Gc = cone_matrix(nc, mu, dtype)
    h = jnp.zeros(m, dtype)
    c = jnp.zeros(n, dtype).at[n - 1].set(1.0)
    e = cones.identity(dtype)
    degree = nc + 1
    eps = jnp.finfo(dtype).eps
    reg = 1e3 * eps  # static regularization δ of the Newton system (_dense_kkt, _structured_kkt)

    def residuals(state):
        x, y, z, s, tau, kappa = state[:6]
        r_x = -(A.T @ y + Gc.T @ z + c * tau)
        r_y = A @ x - b * tau
        r_z = s + Gc @ x - h * tau
        r_t = kappa + c @ x + b @ y + h @ z
        return r_x, r_y, r_z, r_t

    def metrics(state):
        x, y, z, s, tau, kappa = state[:6]
        xt, yt, zt, st = x / tau, y / tau, z / tau, s / tau
        pres = jnp.maximum(jnp.linalg.norm(A @ xt - b) / (1.0 + jnp.linalg.norm(b)), jnp.linalg.norm(Gc @ xt + st - h))
        dres = jnp.linalg.norm(A.T @ yt + Gc.T @ zt + c) / (1.0 + jnp.linalg.norm(c))
        pcost = c @ xt
        dcost = -(b @ yt + h @ zt)
        gap = st @ zt
        rel_gap = jnp.abs(pcost - dcost) / jnp.maximum(1.0, jnp.abs(pcost))
        converged = (pres < tol) & (dres < tol) & ((gap < tol) | (rel_gap < tol))
        # primal infeasibility certificate: Aᵀy + Gcᵀz = 0, z ∈ K, bᵀy + hᵀz < 0
        certificate = b @ y + h @ z
        infeasible = (certificate < 0) & (
            jnp.linalg.norm(A.T @ y + Gc.T @ z) / jnp.maximum(-certificate, jnp.finfo(dtype).tiny) < tol
        )
        return converged, infeasible, pres, dres, gap

    def body(state):
        x, y, z, s, tau, kappa, it, status = state
        r_x, r_y, r_z, r_t = residuals(state)
        mu_gap = (s @ z + tau * kappa) / (degree + 1)

        W_a, Wi_a, lam_a = nt_scaling(*(cones.split(s)[0], cones.split(z)[0]))
        W_b, Wi_b, lam_b = nt_scaling(*(cones.split(s)[1], cones.split(z)[1]))
        lam = cones.join(lam_a, lam_b)
        structured = dtype == jnp.float64 and NEWTON_SOLVE == "structured"
        kkt = (_structured_kkt if structured else _dense_kkt)(G, mu, W_a, Wi_a, W_b, Wi_b, cones, reg)

        def rhs(sigma, d_s):
            return ((1 - sigma) * r_x, -(1 - sigma) * r_y,
                    -(1 - sigma) * r_z - _blocks(cones, W_a, W_b, cones.map2(_jordan_solve, lam, d_s)))

        def direction(sol2, sigma, d_k):
            x2, y2, z2 = sol2
            dtau = (-(1 - sigma) * r_t - d_k / tau - (c @ x2 + b @ y2 + h @ z2)) / denom
            dx, dy, dz = x2 + dtau * x1, y2 + dtau * y1, z2 + dtau * z1
            # Δs from the linearized primal residual (eq. (c)): keeps s + Gc x = h τ consistent
            # (the equivalent W(λ \ d_s) - W²Δz loses digits near the optimum).
            ds = -(1 - sigma) * r_z - Gc @ dx + h * dtau
            dkappa = (d_k - kappa * dtau) / tau
            return dx, dy, dz, ds, dtau, dkappa

        def step_length(ds, dz, dtau, dkappa):
            steps = [
                cones.map2(lambda u, v: _max_step(u, v)[:, None] * jnp.ones_like(u), s, ds),
                cones.map2(lambda u, v: _max_step(u, v)[:, None] * jnp.ones_like(u), z, dz),
            ]
            a = jnp.minimum(jnp.min(steps[0]), jnp.min(steps[1]))
            a = jnp.minimum(a, jnp.where(dtau < 0, -tau / jnp.where(dtau < 0, dtau, -1.0), jnp.inf))
            a = jnp.minimum(a, jnp.where(dkappa < 0, -kappa / jnp.where(dkappa < 0, dkappa, -1.0), jnp.inf))
            return a

        # predictor (affine scaling)
        d_s_aff = -_jordan_all(cones, lam, lam)
        # the τ-direction (-c, b, h) and the predictor's right-hand side in one solve of two columns
        both = jax.vmap(kkt)(*(jnp.stack(pair) for pair in zip((-c, b, h), rhs(0.0, d_s_aff))))
        x1, y1, z1 = (v[0] for v in both)
        denom = c @ x1 + b @ y1 + h @ z1 - kappa / tau
        aff = direction(tuple(v[1] for v in both), 0.0, -tau * kappa)
        alpha_aff = jnp.minimum(1.0, step_length(aff[3], aff[2], aff[4], aff[5]))
        sigma = (1.0 - alpha_aff) ** 3
        # corrector (Mehrotra second-order term in the scaled space)
        ds_scaled = _blocks(cones, Wi_a, Wi_b, aff[3])
        dz_scaled = _blocks(cones, W_a, W_b, aff[2])
        d_s = -_jordan_all(cones, lam, lam) + sigma * mu_gap * e - _jordan_all(cones, ds_scaled, dz_scaled)
        d_k = -tau * kappa + sigma * mu_gap - aff[4] * aff[5]
        dx, dy, dz, ds, dtau, dkappa = direction(kkt(*rhs(sigma, d_s)), sigma, d_k)
        alpha = jnp.minimum(1.0, 0.99 * step_length(ds, dz, dtau, dkappa))
        new = (x + alpha * dx, y + alpha * dy, z + alpha * dz, s + alpha * ds, tau + alpha * dtau, kappa + alpha * dkappa)
        converged, infeasible, *_ = metrics(new)
        finite = jnp.all(jnp.array([jnp.all(jnp.isfinite(v)) for v in new]))
        status = jnp.where(
            ~finite,
            IPMStatus.NUMERICAL_FAILURE,
            jnp.where(converged, IPMStatus.CONVERGED, jnp.where(infeasible, IPMStatus.INFEASIBLE, IPMStatus.MAX_ITERATIONS)),
        ).astype(jnp.int32)
        new = tuple(jnp.where(finite, v_new, v_old) for v_new, v_old in zip(new, (x, y, z, s, tau, kappa)))
        return (*new, it + 1, status)

    def cond(state):
        it, status = state[6], state[7]
        return (it < max_iterations) & (status == IPMStatus.MAX_ITERATIONS)

    data_ok = jnp.all(jnp.isfinite(G)) & jnp.all(jnp.isfinite(w)) & jnp.isfinite(mu)
    state0 = (
        jnp.zeros(n, dtype), jnp.zeros(p, dtype), e, e, jnp.ones((), dtype), jnp.ones((), dtype),
        jnp.zeros((), jnp.int32),
        jnp.where(data_ok, IPMStatus.MAX_ITERATIONS, IPMStatus.NUMERICAL_FAILURE).astype(jnp.int32),
    )
    x, y, z, s, tau, kappa, it, status = jax.lax.while_loop(cond, body, state0)
    _, _, pres, dres, gap = metrics((x, y, z, s, tau, kappa))
    # back to the caller's scale: x and s scale with |w|, the duals y and z do not
    return IPMSolution(x=x / tau * w_scale, y=y / tau, z=z / tau, s=s / tau * w_scale, iterations=it,
                       status=status, primal_residual=pres, dual_residual=dres, gap=gap)


def _jordan_all(cones: Cones, u, v):
    return cones.map2(jordan_product, u, v)


def _blocks(cones: Cones, M_a, M_b, v):
    """Block-diagonal product: the (t, fn) cone's (1, d, d) block and the friction cones' (nc, 3, 3)
    blocks applied to their parts of v (m,)."""
    va, vb = cones.split(v)
    return cones.join(jnp.einsum("kij,kj->ki", M_a, va), jnp.einsum("kij,kj->ki", M_b, vb))


def _inv3(M):
    """Inverses of (k, 3, 3) matrices by the adjugate (no LAPACK call), each scaled to unit largest
    entry first so that the cubic determinant neither overflows nor underflows (float32 included)."""
    scale = jnp.max(jnp.abs(M), axis=(1, 2))
    scale = jnp.where(scale > 0, scale, 1.0)
    M = M / scale[:, None, None]
    a, b, c = M[:, 0, 0], M[:, 0, 1], M[:, 0, 2]
    d, e, f = M[:, 1, 0], M[:, 1, 1], M[:, 1, 2]
    g, h, i = M[:, 2, 0], M[:, 2, 1], M[:, 2, 2]
    adj = jnp.stack([jnp.stack([e * i - f * h, c * h - b * i, b * f - c * e], -1),
                     jnp.stack([f * g - d * i, a * i - c * g, c * d - a * f], -1),
                     jnp.stack([d * h - e * g, b * g - a * h, a * e - b * d], -1)], -2)
    det = a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)
    return adj / (det * scale)[:, None, None]


def _structured_kkt(G, mu, W_a, Wi_a, W_b, Wi_b, cones: Cones, reg):
    """``kkt(r1, r2, r3) -> (dx, dy, dz)``: the Newton system
    K [dx; dy; dz] = [r1; r2; r3], K = [[0, Aᵀ, Gcᵀ], [A, 0, 0], [Gc, 0, -W²]], by block elimination
    with the static regularization δ (+δ on the dx rows, -δ on the dy rows) and iterative
    refinement in the NT-scaled variables (docs/solver.md, "the Newton system").

    Each contact's forces f_i and friction-cone dual dz_i enter K through a 6 × 6 block
    [[δI, -Dμ], [-Dμ, -W_i²]] (Dμ = diag(μ, 1, 1), the contact's rows of Gc), invertible in closed
    form through the 3 × 3 matrix Q_i = Dμ + δ Dμ⁻¹ W_i² -- with W², never W⁻², so a friction cone
    whose slack or dual goes to zero near the optimum makes no entry blow up. Eliminating the
    contacts leaves one (1 + 6 + nc + 1)-square system in (dt, dy, dz of the (t, fn) cone): 13 × 13
    for five contacts, factorized once per iteration in place of the dense 43 × 43 LU of
    :func:`_dense_kkt`; K is never formed. The refinement residual is the scaled system's
    (W⁻¹ r3 - W⁻¹ Gc dx + W dz: no W², whose huge and tiny terms cancel); refined in the unscaled
    variables, 3 of 256 random grasps stalled short of convergence.
    """
    dtype = G.dtype
    nc = cones.nc
    n = 3 * nc + 1
    N = 1 + 6 + nc + 1  # reduced unknowns: dt, dy (6), dz of the (t, fn) cone (nc + 1)
    A = jnp.concatenate([G, jnp.zeros((6, 1), dtype)], axis=1)
    Gc = cone_matrix(nc, mu, dtype)
    W2_a, W2_b = jnp.einsum("kij,kjl->kil", W_a, W_a), jnp.einsum("kij,kjl->kil", W_b, W_b)
    one = jnp.ones((), dtype)
    d_mu = jnp.stack([mu * one, one, one])
    Q_inv = _inv3(d_mu[None, :, None] * jnp.eye(3, dtype=dtype)[None] + reg * W2_b / d_mu[None, :, None])
    # the contacts' coupling to the reduced unknowns: their force rows hold G_iᵀ (dy) and -1 (fn_i: dz_a[1+i])
    C_f = jnp.zeros((nc, 3, N), dtype).at[:, :, 1:7].set(jnp.transpose(G.reshape(6, nc, 3), (1, 2, 0)))
    C_f = C_f.at[jnp.arange(nc), 0, 8 + jnp.arange(nc)].set(-1.0)

    def contact_solve(p, q):
        """[[δI, -Dμ], [-Dμ, -W_i²]] [a; b] = [p; q] per contact; p, q (nc, 3, k)."""
        b_ = -jnp.einsum("kij,kjl->kil", Q_inv, p + reg * q / d_mu[None, :, None])
        a_ = -(q + jnp.einsum("kij,kjl->kil", W2_b, b_)) / d_mu[None, :, None]
        return a_, b_

    a_C, b_C = contact_solve(C_f, jnp.zeros_like(C_f))  # K_ii⁻¹ C_i (only the force rows of C_i are nonzero)
    R = jnp.zeros((N, N), dtype)
    R = R.at[0, 0].set(reg).at[0, 7].set(-1.0).at[7, 0].set(-1.0)
    R = R.at[1:7, 1:7].set(-reg * jnp.eye(6, dtype=dtype)).at[7:, 7:].set(-W2_a[0])
    R = R - jnp.einsum("kin,kim->nm", C_f, a_C)
    lu = _linalg.lu_factor(R)

    def solve(r1, r2, r3):
        p = r1[: 3 * nc].reshape(nc, 3, 1)
        q = r3[nc + 1 :].reshape(nc, 3, 1)
        a_r, b_r = contact_solve(p, q)
        g = jnp.concatenate([r1[n - 1 :], r2, r3[: nc + 1]]) - jnp.einsum("kin,ki->n", C_f, a_r[:, :, 0])
        u = _linalg.lu_solve(lu, g)
        f = a_r[:, :, 0] - jnp.einsum("kin,n->ki", a_C, u)
        dz_b = b_r[:, :, 0] - jnp.einsum("kin,n->ki", b_C, u)
        return jnp.concatenate([f.reshape(-1), u[:1]]), u[1:7], jnp.concatenate([u[7:], dz_b.reshape(-1)])

    def kkt(r1, r2, r3):
        # refinement in the NT-scaled variables dz̃ = W dz, as the dense scaled system was solved:
        # its residual W⁻¹ r3 - W⁻¹ Gc dx + dz̃ has no W² (no cancellation of huge terms)
        dx, dy, dz = solve(r1, r2, r3)
        r3s = _blocks(cones, Wi_a, Wi_b, r3)
        dzs = _blocks(cones, W_a, W_b, dz)

        for _ in range(_REFINEMENT_STEPS):
            e1 = r1 - (A.T @ dy + Gc.T @ _blocks(cones, Wi_a, Wi_b, dzs))
            e2 = r2 - A @ dx
            e3 = r3s - (_blocks(cones, Wi_a, Wi_b, Gc @ dx) - dzs)
            cx, cy, cz = solve(e1, e2, _blocks(cones, W_a, W_b, e3))
            dx, dy, dzs = dx + cx, dy + cy, dzs + _blocks(cones, W_a, W_b, cz)
        return dx, dy, _blocks(cones, Wi_a, Wi_b, dzs)

    return kkt


def _dense_kkt(G, mu, W_a, Wi_a, W_b, Wi_b, cones: Cones, reg):
    """``kkt(r1, r2, r3) -> (dx, dy, dz)`` for K = [[0, Aᵀ, Gcᵀ], [A, 0, 0], [Gc, 0, -W²]] (the default,
    and always in float32) by one dense LU of the whole NT-scaled quasi-definite system
    [[δI, Aᵀ, Mᵀ], [A, -δI, 0], [M, 0, -I]], M = W⁻¹ Gc, with iterative refinement toward the
    unregularized matrix. Partial pivoting keeps it exact where :func:`_structured_kkt` is not
    (degenerate problems, docs/solver.md)."""
    dtype = G.dtype
    nc, m = cones.nc, cones.m
    n, p = 3 * nc + 1, 6
    A = jnp.concatenate([G, jnp.zeros((p, 1), dtype)], axis=1)
    Gc = cone_matrix(nc, mu, dtype)

    def scale_blocks(M_a, M_b):
        """Dense block-diagonal (m, m) from the two cone groups' (k, d, d) blocks."""
        out = jnp.zeros((m, m), dtype)
        out = out.at[: nc + 1, : nc + 1].set(M_a[0])
        for i in range(nc):  # nc is static and small
            j = nc + 1 + 3 * i
            out = out.at[j : j + 3, j : j + 3].set(M_b[i])
        return out

    W_inv = scale_blocks(Wi_a, Wi_b)
    Mw = W_inv @ Gc
    N = n + p + m
    K = jnp.zeros((N, N), dtype)
    K = K.at[:n, n : n + p].set(A.T).at[:n, n + p :].set(Mw.T)
    K = K.at[n : n + p, :n].set(A).at[n + p :, :n].set(Mw)
    K = K.at[n + p :, n + p :].set(-jnp.eye(m, dtype=dtype))
    K_true = K
    K = K.at[:n, :n].add(reg * jnp.eye(n, dtype=dtype)).at[n : n + p, n : n + p].add(-reg * jnp.eye(p, dtype=dtype))
    lu = _linalg.lu_factor(K)

    def kkt(r1, r2, r3):
        rhs = jnp.concatenate([r1, r2, W_inv @ r3])
        sol = _linalg.lu_solve(lu, rhs)
        for _ in range(_REFINEMENT_STEPS):
            sol = sol + _linalg.lu_solve(lu, rhs - K_true @ sol)
        dx, dy, dzt = sol[:n], sol[n : n + p], sol[n + p :]
        return dx, dy, W_inv @ dzt

    return kkt
