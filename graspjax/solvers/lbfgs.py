"""The unrolled L-BFGS direction of the augmented-Lagrangian solver (Nocedal & Wright, Alg. 7.4).

The memory is a shift register and the two loops are unrolled; the arithmetic is that of
optax's scale_by_lbfgs chain (tests/test_augmented_lagrangian.py checks it against optax).
docs/solver.md says why it is written by hand."""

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
