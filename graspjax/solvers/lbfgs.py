"""The quasi-Newton directions of the augmented-Lagrangian solver: the unrolled L-BFGS direction
(Nocedal & Wright, Alg. 7.4; the default) and dense BFGS (N&W eq. 6.17, ``[solver] direction =
"bfgs"``).

The L-BFGS memory is a shift register and the two loops are unrolled; the arithmetic is that of
optax's scale_by_lbfgs chain (tests/test_augmented_lagrangian.py checks it against optax).
docs/solver.md says why it is written by hand, and what dense BFGS changed (issue 36)."""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp


__all__: list[str] = []  # private to the solver

class _LBFGSState(NamedTuple):
    """L-BFGS memory of one lane: the last point and gradient, and the last ``memory`` differences
    (oldest first; zero rows, with ρ = 0, are empty slots)."""

    count: jax.Array  # steps seen since the last reset
    u: jax.Array  # (n,)
    g: jax.Array  # (n,)
    du: jax.Array  # (memory, n) point differences s_k
    dg: jax.Array  # (memory, n) gradient differences y_k
    rho: jax.Array  # (memory,) 1 / (y_kᵀ s_k), 0 where y_kᵀ s_k = 0


def _lbfgs_init(u, memory: int) -> _LBFGSState:
    zeros = jnp.zeros((memory,) + u.shape, u.dtype)
    return _LBFGSState(jnp.zeros((), jnp.int32), jnp.zeros_like(u), jnp.zeros_like(u), zeros, zeros,
                       jnp.zeros((memory,), u.dtype))


def _lbfgs_direction(grad, state: _LBFGSState, u, max_step) -> tuple[jax.Array, _LBFGSState]:
    """The L-BFGS search direction -H ∇L at u (Nocedal & Wright, Alg. 7.4), capped at ``max_step``
    in the 2-norm, and the memory updated with the step that led to u.

    The arithmetic of ``optax.chain(optax.scale_by_lbfgs(memory), optax.scale(-1),
    optax.clip_by_global_norm(max_step))`` (same initial scaling γ = sᵀy / yᵀy, and min(1, 1/|∇L|)
    on the first step; curvature pairs kept whatever their sign), written with the memory as a
    shift register and the two loops unrolled instead of optax's two ``lax.scan`` over a ring
    buffer: about 5 % of a solver tick on problem 4a on the CPU (B = 16). The memory itself costs
    more: 10 pairs against 1, 6–9 µs of a ~38 µs lane-tick there.
    """
    first = state.count == 0
    ds, dy = u - state.u, grad - state.g
    sy = jnp.sum(ds * dy)
    rho_new = jnp.where((sy == 0.0) | first, 0.0, 1.0 / jnp.where(sy == 0.0, 1.0, sy))
    ds, dy, sy = jnp.where(first, 0.0, ds), jnp.where(first, 0.0, dy), jnp.where(first, 0.0, sy)
    du = jnp.concatenate([state.du[1:], ds[None]])
    dg = jnp.concatenate([state.dg[1:], dy[None]])
    rho = jnp.concatenate([state.rho[1:], rho_new[None]])
    yy = jnp.sum(dy * dy)
    gamma = jnp.where(yy > 0.0, sy / jnp.where(yy > 0.0, yy, 1.0), 1.0)
    gamma = jnp.where(first, jnp.minimum(1.0, 1.0 / jnp.sqrt(jnp.sum(grad * grad))), gamma)
    memory = du.shape[0]
    q, alphas = grad, [None] * memory
    for k in reversed(range(memory)):  # newest first
        alphas[k] = rho[k] * jnp.sum(du[k] * q)
        q = q - alphas[k] * dg[k]
    r = gamma * q
    for k in range(memory):  # oldest first
        beta = rho[k] * jnp.sum(dg[k] * r)
        r = r + (alphas[k] - beta) * du[k]
    d = -r
    d2 = jnp.sum(d * d)
    long = d2 >= max_step * max_step
    d = jnp.where(long, d * (max_step / jnp.sqrt(jnp.where(long, d2, 1.0))), d)
    return d, _LBFGSState(state.count + 1, u, grad, du, dg, rho)


class _BFGSState(NamedTuple):
    """Dense BFGS memory of one lane: the last point and gradient and the inverse-Hessian
    approximation H (n, n) of the scaled variables (unset before the first curvature pair)."""

    count: jax.Array  # steps seen since the last reset
    pairs: jax.Array  # curvature pairs taken into H since the last reset
    u: jax.Array
    g: jax.Array
    H: jax.Array


def _bfgs_init(u, memory: int = 0) -> _BFGSState:
    del memory  # the signature of _lbfgs_init: H holds every pair
    zero = jnp.zeros((), jnp.int32)
    return _BFGSState(zero, zero, jnp.zeros_like(u), jnp.zeros_like(u), jnp.zeros(u.shape * 2, u.dtype))


def _bfgs_direction(grad, state: _BFGSState, u, max_step) -> tuple[jax.Array, _BFGSState]:
    """The dense BFGS direction -H ∇L at u, capped at ``max_step`` in the 2-norm, with H updated by
    the step that led to u (Nocedal & Wright eq. 6.17, H ← (I - ρ s yᵀ) H (I - ρ y sᵀ) + ρ s sᵀ,
    ρ = 1 / yᵀs). Before the first pair H is γ I with γ = sᵀy / yᵀy of that pair (N&W eq. 6.20);
    the very first step is the L-BFGS one, -min(1, 1/|∇L|) ∇L. A pair with yᵀs <= 1e-10 |s| |y|
    (the augmented Lagrangian is not convex) is skipped, which keeps H positive definite. The
    arithmetic is elementwise products and sums (no reduced-precision dot on GPUs), n² per step."""
    first = state.count == 0
    s, y = u - state.u, grad - state.g
    sy, yy, ss = jnp.sum(s * y), jnp.sum(y * y), jnp.sum(s * s)
    take = ~first & (sy > 1e-10 * jnp.sqrt(ss * yy)) & (yy > 0.0)
    rho = 1.0 / jnp.where(take, sy, 1.0)
    n = u.shape[0]
    eye = jnp.eye(n, dtype=u.dtype)
    gamma = sy / jnp.where(take, yy, 1.0)
    H0 = jnp.where(state.pairs == 0, gamma * eye, state.H)
    # (I - ρ s yᵀ) H (I - ρ y sᵀ) + ρ s sᵀ = H - ρ (s (Hy)ᵀ + (Hy) sᵀ) + (ρ² yᵀHy + ρ) s sᵀ
    Hy = jnp.sum(H0 * y[None, :], axis=1)
    yHy = jnp.sum(y * Hy)
    H_new = H0 - rho * (s[:, None] * Hy[None, :] + Hy[:, None] * s[None, :]) + (rho * rho * yHy + rho) * (s[:, None] * s[None, :])
    H = jnp.where(take, H_new, state.H)
    pairs = state.pairs + take.astype(jnp.int32)
    d_H = -jnp.sum(H * grad[None, :], axis=1)
    d_first = -jnp.minimum(1.0, 1.0 / jnp.sqrt(jnp.sum(grad * grad))) * grad
    d = jnp.where(pairs == 0, d_first, d_H)
    d2 = jnp.sum(d * d)
    long = d2 >= max_step * max_step
    d = jnp.where(long, d * (max_step / jnp.sqrt(jnp.where(long, d2, 1.0))), d)
    return d, _BFGSState(state.count + 1, pairs, u, grad, H)
