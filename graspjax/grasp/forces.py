"""Grasp-force optimization (GFO) with exact Coulomb cones, differentiable (thesis eqs. 2.25-2.29, 4.1).

For fixed contacts, find the contact forces of least normal-force norm that hold the object:

    min_f  F(f) = sqrt(Σ_i fn_i²)                        (eq. 2.29)
    s.t.   G f = -w_ext                                   (eq. 2.27)
           sqrt(ft_i² + fo_i²) <= μ fn_i, i = 1..nc       (eq. 2.25)

It is solved exactly as the second-order-cone program

    min t  s.t.  [G 0] x = -w,   s = -Gc x ∈ K = Q^{nc+1} × (Q³)^nc,

x = (f, t), (t, fn) ∈ Q^{nc+1} and (μ fn_i, ft_i, fo_i) ∈ Q³, by the homogeneous self-dual
interior-point method of :mod:`graspjax.solvers.socp`, mapped over any leading axes.

**Polishing.** Two Newton steps on the exact optimality conditions

    c + Aᵀy + Gcᵀz = 0,   A x = b,   Gc x + s = 0,   s ∘ z = 0

from the interior-point solution land a strictly complementary, regular optimum on the cone
boundaries to machine precision (the IPM's own point is interior, with forces accurate to ~1e-6).

**Derivatives** (``jax.grad`` / ``jax.vjp`` / ``jax.jvp`` with respect to G, w_ext and μ) come from
the implicit function theorem on the same conditions, not from unrolling the iterations: the
linearization [[0, Aᵀ, Gcᵀ], [A, 0, 0], [-Arw(z) Gc, 0, Arw(s)]] (d x, d y, d z) = r(dG, dw, dμ)
at the polished optimum, row-scaled per cone, Ruiz-equilibrated and LU-factored once in the
forward pass; every JVP/VJP reuses the factorization (a few triangular solves). Linearizing at
the interior iterate with the Nesterov-Todd form instead was 15% off finite differences.

Degenerate optima -- a cone whose force and dual are both (nearly) at the apex or one at the apex
and the other on the boundary (a contact weakly active), or a (nearly) singular KKT matrix
(e.g. a rank-deficient grasp matrix) -- are reported as ``GFOStatus.DEGENERATE``: the forces are
the converged optimum, and the derivative is a damped least-squares one, (KeᵀKe + eps I)⁻¹Keᵀ:
finite, a generalized derivative where the true one does not exist. An unloaded contact
(fn = 0) whose dual is strictly inside its cone is regular: its force stays zero nearby.
"""

from __future__ import annotations

import enum
from typing import NamedTuple

import jax
import jax.numpy as jnp

from graspjax._validation import as_array, broadcast_batch, check_positive
from graspjax.solvers import linalg as _linalg
from graspjax.solvers import socp as _socp
from graspjax.solvers.linalg import full_precision
from graspjax.status import Status

__all__ = ["GFOResult", "GFOStatus", "solve_gfo"]
_POLISH_STEPS = 2
_RCOND_DEGENERATE = 1e3  # KKT "singular" below this many machine epsilons (equilibrated 1-norm)


class GFOStatus(Status):
    """Status of :func:`solve_gfo` (one per problem); ``GFOStatus.ok`` = the forces are an optimum
    (CONVERGED or DEGENERATE)."""

    CONVERGED = 0, "converged to the tolerance, strictly complementary"
    INFEASIBLE = 1, "certificate: no forces in the cones balance w_ext"
    MAX_ITERATIONS = 2, "the iteration bound was reached"
    NUMERICAL_FAILURE = 3, "NaN/inf in the data or the iterates"
    DEGENERATE = 4, "converged, but not strictly complementary or KKT matrix (nearly) singular"

    OK = enum.nonmember((0, 4))


class GFOResult(NamedTuple):
    """Result of :func:`solve_gfo`; every field has the problem's leading (batch) axes.

    Attributes:
      f: (..., 3 nc) optimal contact forces (fn, ft, fo) per contact, contact frames [N].
      F: (...,) optimal F = sqrt(Σ fn²) [N].
      eq_multipliers: (..., 6) multipliers y of G f = -w_ext, y = ∂F*/∂w_ext.
      cone_duals: (..., nc, 3) dual vectors z_i ∈ Q³ of the friction cones (μ fn_i, ft_i, fo_i).
      iterations: (...,) interior-point iterations used.
      primal_residual, dual_residual, gap: (...,) final relative residuals and duality gap.
      complementarity_margin: (...,) min over cones of λ_min(ŝ_i + ẑ_i), s and z normalized by
        their largest entry: 0 means not strictly complementary.
      kkt_rcond: (...,) estimate of the reciprocal 1-norm condition number of the KKT matrix.
      status: (...,) int32, a :class:`GFOStatus` code.
    Unsolved problems (status not CONVERGED/DEGENERATE) have NaN forces, F and multipliers.
    """

    f: jax.Array
    F: jax.Array
    eq_multipliers: jax.Array
    cone_duals: jax.Array
    iterations: jax.Array
    primal_residual: jax.Array
    dual_residual: jax.Array
    gap: jax.Array
    complementarity_margin: jax.Array
    kkt_rcond: jax.Array
    status: jax.Array


def _arrow(cones, u):
    """Dense block-diagonal arrow matrix Arw(u) = [[u0, u1ᵀ], [u1, u0 I]] per cone, (m, m)."""
    m, nc = cones.m, cones.nc
    out = jnp.zeros((m, m), u.dtype)
    for start, d in [(0, nc + 1)] + [(nc + 1 + 3 * i, 3) for i in range(nc)]:  # static, small
        blk = u[start : start + d]
        arw = blk[0] * jnp.eye(d, dtype=u.dtype)
        arw = arw.at[0, 1:].set(blk[1:]).at[1:, 0].set(blk[1:])
        out = out.at[start : start + d, start : start + d].set(arw)
    return out


def _cone_row_scale(cones, s, z):
    """Per-cone row scaling 1/(‖s_i‖ + ‖z_i‖) of the complementarity rows, (m,)."""
    tiny = jnp.finfo(s.dtype).tiny
    sa, sb = cones.split(s)
    za, zb = cones.split(z)
    da = 1.0 / jnp.maximum(jnp.linalg.norm(sa, axis=1) + jnp.linalg.norm(za, axis=1), tiny)
    db = 1.0 / jnp.maximum(jnp.linalg.norm(sb, axis=1) + jnp.linalg.norm(zb, axis=1), tiny)
    return cones.join(jnp.broadcast_to(da[:, None], sa.shape), jnp.broadcast_to(db[:, None], sb.shape))


def _kkt_matrix(G, mu, s, z, cones, D=None):
    """Linearized KKT matrix at (s, z) and the scaled Arw(z) that maps r3 into its right-hand side.

    Rows: dual feasibility Aᵀdy + Gcᵀdz, primal feasibility A dx, and the complementarity
    D (Arw(z) ds + Arw(s) dz) = 0 with ds = r3 - Gc dx, D a per-cone row scaling.
    """
    dtype = G.dtype
    nc = cones.nc
    n, p, m = 3 * nc + 1, 6, cones.m
    A = jnp.concatenate([G, jnp.zeros((p, 1), dtype)], axis=1)
    Gc = _socp.cone_matrix(nc, mu, dtype)
    D = (_cone_row_scale(cones, s, z) if D is None else D)[:, None]
    Lz = D * _arrow(cones, z)
    Ls = D * _arrow(cones, s)
    K = jnp.zeros((n + p + m, n + p + m), dtype)
    K = K.at[:n, n : n + p].set(A.T).at[:n, n + p :].set(Gc.T)
    K = K.at[n : n + p, :n].set(A).at[n + p :, :n].set(-Lz @ Gc)
    K = K.at[n + p :, n + p :].set(Ls)
    return K, Lz


def _equilibrate(K, sweeps: int = 4):
    """Ruiz scaling: r, c with diag(r) K diag(c) of unit max-norm rows and columns.

    Rows/columns that are numerically zero (below √eps of the largest entry, e.g. a moment row
    that no contact can produce) are left unscaled rather than blown up.
    """
    floor = jnp.sqrt(jnp.finfo(K.dtype).eps) * jnp.max(jnp.abs(K))
    r = jnp.ones(K.shape[0], K.dtype)
    c = jnp.ones(K.shape[1], K.dtype)

    def factor(norms):
        return jnp.where(norms > floor, 1.0 / jnp.sqrt(jnp.where(norms > floor, norms, 1.0)), 1.0)

    for _ in range(sweeps):
        r = r * factor(jnp.max(jnp.abs(r[:, None] * K * c[None, :]), axis=1))
        c = c * factor(jnp.max(jnp.abs(r[:, None] * K * c[None, :]), axis=0))
    return r, c


def _rcond_estimate(K, lu):
    """1-norm reciprocal condition estimate of K from its LU (one Hager/Higham step)."""
    N = K.shape[0]
    e = jnp.where(jnp.arange(N) % 2 == 0, 1.0, -1.0).astype(K.dtype) / N
    x = _linalg.lu_solve(lu, e)
    xi = jnp.sign(x)
    v = _linalg.lu_solve(lu, xi, trans=1)
    j = jnp.argmax(jnp.abs(v))
    x2 = _linalg.lu_solve(lu, jnp.zeros(N, K.dtype).at[j].set(1.0))
    inv_norm = jnp.maximum(jnp.sum(jnp.abs(x)) / jnp.sum(jnp.abs(e)), jnp.sum(jnp.abs(x2)))
    K_norm = jnp.max(jnp.sum(jnp.abs(K), axis=0))
    return 1.0 / (K_norm * inv_norm)


def _complementarity_margin(s, z, cones):
    """min_i λ_min(s_i/‖s‖∞ + z_i/‖z‖∞) over the friction cones (and the (t, fn) cone)."""
    tiny = jnp.finfo(s.dtype).tiny
    s_hat = s / jnp.maximum(jnp.max(jnp.abs(s)), tiny)
    z_hat = z / jnp.maximum(jnp.max(jnp.abs(z)), tiny)
    a, b = cones.split(s_hat + z_hat)
    lam_a = a[:, 0] - jnp.linalg.norm(a[:, 1:], axis=1)
    lam_b = b[:, 0] - jnp.linalg.norm(b[:, 1:], axis=1)
    return jnp.minimum(jnp.min(lam_a), jnp.min(lam_b))


def _polish(G, w, mu, x, y, z, cones, steps: int):
    """Newton steps on the exact optimality conditions from the interior-point solution.

    R(x, y, z) = (c + Aᵀy + Gcᵀz, A x - b, D (s ∘ z)) with s = -Gc x; the Jacobian is the KKT
    matrix of :func:`_kkt_matrix`. From the IPM's nearly optimal point a strictly complementary,
    regular solution converges quadratically onto the cone boundaries, so the derivative below is
    taken at the optimum itself rather than at an interior point. A step is kept only where it
    lowers ‖R‖ and stays finite (degenerate lanes keep the IPM's point).
    """
    dtype = G.dtype
    nc = cones.nc
    n = 3 * nc + 1
    A = jnp.concatenate([G, jnp.zeros((6, 1), dtype)], axis=1)
    Gc = _socp.cone_matrix(nc, mu, dtype)
    c = jnp.zeros(n, dtype).at[n - 1].set(1.0)
    D = _cone_row_scale(cones, -Gc @ x, z)

    def residual(x, y, z):
        s = -Gc @ x
        return jnp.concatenate([c + A.T @ y + Gc.T @ z, A @ x + w, D * cones.map2(_socp.jordan_product, s, z)])

    r = residual(x, y, z)
    for _ in range(steps):  # static, small
        K, _ = _kkt_matrix(G, mu, -Gc @ x, z, cones, D=D)
        d = _linalg.solve(K, -r)
        x1, y1, z1 = x + d[:n], y + d[n : n + 6], z + d[n + 6 :]
        r1 = residual(x1, y1, z1)
        better = jnp.all(jnp.isfinite(r1)) & (jnp.linalg.norm(r1) < jnp.linalg.norm(r))
        x, y, z, r = (jnp.where(better, new, old) for new, old in ((x1, x), (y1, y), (z1, z), (r1, r)))
    return x, y, z, -Gc @ x


@jax.custom_jvp
def _attach_derivatives(G, w, mu, x, y, z, s, factor, Lz, damped):
    """Identity on the solution (x, y, z, s); its JVP is the implicit derivative (module docstring).

    ``factor`` = (LU of Ke, LU of Keᵀ Ke + eps I, Ke, r, c) for the equilibrated KKT matrix
    Ke = diag(r) K diag(c); ``damped`` (1.0 on degenerate lanes) selects the damped solve.
    """
    del G, w, mu, factor, Lz, damped
    return x, y, z, s


@_attach_derivatives.defjvp
def _attach_derivatives_jvp(primals, tangents):
    G, w, mu, x, y, z, s, (lu_small, lu_dls, Ke, r_eq, c_eq), Lz, damped = primals
    dG, dw, dmu = tangents[:3]
    dtype = G.dtype
    nc = G.shape[1] // 3
    n, p = 3 * nc + 1, 6
    cones = _socp.Cones(nc)
    f = x[: 3 * nc]
    # r1 = -(dAᵀy + dGcᵀz), r2 = db - dA x, r3 = -dGc x  (dGc = ∂Gc/∂μ dμ: -dμ at rows (μ fn_i))
    z_b = cones.split(z)[1]
    fn = f[0::3]
    zeros_nc = jnp.zeros((nc,), dtype)
    per_contact = jnp.stack([dmu * z_b[:, 0], zeros_nc, zeros_nc], axis=1).reshape(-1)  # -(dGcᵀz)_f
    r1 = jnp.concatenate([per_contact - dG.T @ y, jnp.zeros((1,), dtype)])
    r2 = -dw - dG @ f
    r3 = jnp.concatenate([jnp.zeros((nc + 1,), dtype), jnp.stack([dmu * fn, zeros_nc, zeros_nc], axis=1).reshape(-1)])
    rhs = r_eq * jnp.concatenate([r1, r2, -Lz @ r3])  # K sol = rhs  <=>  Ke (sol / c) = r rhs
    u = _linalg.lu_solve(lu_small, rhs)
    for _ in range(2):  # refinement toward the unregularized matrix
        u = u + _linalg.lu_solve(lu_small, rhs - Ke @ u)
    u = jnp.where(damped > 0, _linalg.lu_solve(lu_dls, Ke.T @ rhs), u)
    sol = c_eq * u
    dx, dy, dz = sol[:n], sol[n : n + p], sol[n + p :]
    ds = r3 - _socp.cone_matrix(nc, mu, dtype) @ dx
    return (x, y, z, s), (dx, dy, dz, ds)


def _solve_one(G, w, mu, max_iterations: int, tol):
    dtype = G.dtype
    nc = G.shape[1] // 3
    n = 3 * nc + 1
    cones = _socp.Cones(nc)
    eps = jnp.finfo(dtype).eps
    G0, w0, mu0 = (jax.lax.stop_gradient(v) for v in (G, w, mu))
    raw = _socp.solve_socp(G0, w0, mu0, max_iterations, tol)
    converged = raw.status == _socp.IPMStatus.CONVERGED
    # a harmless stand-in problem for lanes that did not converge, so that no NaN/inf reaches
    # their (masked) derivative computations
    e = cones.identity(dtype)
    G_k = jnp.where(converged, G0, jnp.eye(6, 3 * nc, dtype=dtype))
    mu_k = jnp.where(converged, mu0, 1.0)
    w_k = jnp.where(converged, w0, 0.0)
    x_k = jnp.where(converged, raw.x, jnp.zeros_like(raw.x))
    y_k = jnp.where(converged, raw.y, 0.0)
    z_k = jnp.where(converged, raw.z, e)
    x_k, y_k, z_k, s_k = _polish(G_k, w_k, mu_k, x_k, y_k, z_k, cones, _POLISH_STEPS)
    s_k = jnp.where(converged, s_k, e)
    K, Lz = _kkt_matrix(G_k, mu_k, s_k, z_k, cones)
    # equilibrate once: Ke = diag(r) K diag(c) has unit rows and columns, so its condition number
    # measures the KKT point's regularity rather than the units (N vs N·m, the cone scales)
    r_eq, c_eq = _equilibrate(K)
    Ke = r_eq[:, None] * K * c_eq[None, :]
    reg_diag = jnp.concatenate([jnp.ones(n, dtype), -jnp.ones(6, dtype), jnp.ones(cones.m, dtype)])
    lu_small = _linalg.lu_factor(Ke + (1e2 * eps) * jnp.diag(reg_diag))
    rcond = _rcond_estimate(Ke, lu_small)
    margin = _complementarity_margin(s_k, z_k, cones)
    degenerate = (margin < jnp.sqrt(tol)) | (rcond < _RCOND_DEGENERATE * eps) | ~jnp.isfinite(rcond)
    # degenerate lanes: damped least squares (Keᵀ Ke + δ² I)⁻¹ Keᵀ, δ = √eps -- a finite,
    # min-norm-like generalized derivative where the exact one does not exist
    lu_dls = _linalg.lu_factor(Ke.T @ Ke + eps * jnp.eye(Ke.shape[0], dtype=dtype))
    damped = degenerate.astype(dtype)
    lu_small, lu_dls, Ke, Lz, r_eq, c_eq = (jax.lax.stop_gradient(v) for v in (lu_small, lu_dls, Ke, Lz, r_eq, c_eq))
    x, y, z, s = _attach_derivatives(G, w, mu, x_k, y_k, z_k, s_k, (lu_small, lu_dls, Ke, r_eq, c_eq), Lz, damped)
    status = jnp.where(converged & degenerate, GFOStatus.DEGENERATE, raw.status).astype(jnp.int32)
    solved = converged

    def masked(v):
        return jnp.where(solved, v, jnp.nan)

    f = masked(x[: 3 * nc])
    return GFOResult(
        f=f,
        F=masked(x[n - 1]),
        eq_multipliers=masked(y),
        cone_duals=cones.split(masked(z))[1],
        iterations=raw.iterations,
        primal_residual=raw.primal_residual,
        dual_residual=raw.dual_residual,
        gap=raw.gap,
        complementarity_margin=jnp.where(solved, margin, jnp.nan),
        kkt_rcond=jnp.where(solved, rcond, jnp.nan),
        status=status,
    )


@full_precision
def solve_gfo(G, w_ext, mu, *, max_iterations: int = 50, tol: float | None = None) -> GFOResult:
    """Optimal grasp forces for fixed contacts, exact Coulomb cones (eqs. 2.25-2.29); differentiable.

    Args:
      G: (..., 6, 3 nc) hard-finger grasp matrix (:func:`graspjax.grasp_matrix`), nc >= 2.
      w_ext: (..., 6) external wrench (:func:`graspjax.weight_wrench`); equilibrium G f = -w_ext.
      mu: (...,) friction coefficient, > 0.
      max_iterations: interior-point iteration budget (static).
      tol: relative tolerance on residuals and gap (default 1e-10 in float64, 2e-6 in float32).
    Returns:
      :class:`GFOResult`. Where ``status`` is not CONVERGED or DEGENERATE the forces and
      multipliers are NaN -- an infeasible problem is never returned as a plausible force -- and
      their derivatives are zero. ``jax.grad``/``jvp``/``vjp`` of ``f``, ``F``, ``eq_multipliers``
      and ``cone_duals`` with respect to G, w_ext and mu are implicit (module docstring).
    """
    G = as_array("G", G, (6, None))
    if G.shape[-1] % 3 or G.shape[-1] < 6:
        raise ValueError(f"G: expected (..., 6, 3 nc) with nc >= 2 hard-finger contacts, got {tuple(G.shape)}")
    w_ext = as_array("w_ext", w_ext, (6,), dtype=G.dtype)
    mu = as_array("mu", mu, (), dtype=G.dtype)
    check_positive("mu", mu)
    if tol is None:
        tol = 1e-10 if G.dtype == jnp.float64 else 2e-6
    core = jnp.vectorize(
        lambda G_, w_, mu_: _solve_one(G_, w_, mu_, max_iterations, tol),
        signature="(6,n),(6),()->(n),(),(6),(c,3),(),(),(),(),(),(),()",
    )
    return GFOResult(*core(*broadcast_batch((G, 2), (w_ext, 1), (mu, 0))))
