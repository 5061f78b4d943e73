"""Small dense linear algebra in plain JAX operations (no LAPACK/cuSOLVER custom calls).

Why: on the CPU, jaxlib 0.10's LAPACK kernels fan a batched factorization out over XLA's
intra-op thread pool and block until the pieces are done (``ParallelBatchMap``). When every
pool thread is itself inside such a kernel -- which happens as soon as several CPU devices run
their shard of a sweep at once (``graspjax sweep --devices``, or the fake devices of
``--xla_force_host_platform_device_count``) -- nobody is left to run the pieces and the process
hangs (seen with a 2-device mesh on the 2-core CI machine: both ``tf_XLAEigen`` threads in
``lapack_dgetrf_ffi`` → ``BlockingCounter::Wait``). The grasp problems only need solves with
matrices of a few dozen rows, so where that can happen (:func:`use_plain`: the CPU backend with
several devices) they are done with the ``plain_*`` functions here -- partial-pivoting LU,
Householder QR and triangular solves in ``fori_loop`` steps (one vectorized elimination step per
column), batched under ``vmap`` without custom calls. Everywhere else (one CPU device, GPUs) the
same names call LAPACK/cuSOLVER through ``jax.numpy.linalg``/``jax.scipy.linalg``, which are
faster there and keep the results of a one-device run as they were.

Derivatives: :func:`solve` goes through :func:`jax.lax.custom_linear_solve`, so its JVP and
VJP are the usual ``A⁻¹(db - dA x)`` and ``-A⁻ᵀ x̄ xᵀ`` (no differentiation through the
elimination); :func:`slogdet` has the JVP ``tr(A⁻¹ dA)``.
"""

from __future__ import annotations

import functools
import os

import jax
import jax.numpy as jnp


def full_precision(fn):
    """Trace ``fn`` with full-precision matrix products for 32-bit inputs.

    JAX's default precision for float32 ``dot_general`` on NVIDIA GPUs since Ampere is
    TensorFloat-32 (10-bit mantissa). That is ~1e-3 relative error in every product, and it
    wrecks the float32 solver on the GPU: on an H200 every one of 1024 4b restarts ended
    infeasible after ~260 steps; with full precision 92 % were feasible, as on the CPU.
    The context is entered while ``fn`` is traced, so it holds inside a user's ``jit``,
    ``vmap`` or ``grad`` (transposed products keep the primal's precision). It is a no-op on
    the CPU and for float64.
    """

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with jax.default_matmul_precision("highest"):
            return fn(*args, **kwargs)

    return wrapper


def plain_lu_factor(A: jax.Array) -> tuple[jax.Array, jax.Array]:
    """PA = LU with partial pivoting (row swaps), like LAPACK ``getrf``.

    Args:
      A: (n, n).
    Returns:
      (lu, perm): ``lu`` holds L below the diagonal (unit diagonal implied) and U on and above
      it; ``perm`` (n,) int32 with ``A[perm] = L U``. A zero pivot is left in U (singular A)
      and its column of L is zero, as LAPACK does.
    """
    A = jnp.asarray(A)
    n = A.shape[-1]
    idx = jnp.arange(n)

    def step(k, carry):
        a, perm = carry
        p = jnp.argmax(jnp.where(idx >= k, jnp.abs(a[:, k]), -1.0))
        row_k, row_p = a[k], a[p]
        a = a.at[k].set(row_p).at[p].set(row_k)
        perm_k, perm_p = perm[k], perm[p]
        perm = perm.at[k].set(perm_p).at[p].set(perm_k)
        pivot = a[k, k]
        below = idx > k
        safe = jnp.where(pivot != 0, pivot, 1.0)
        l = jnp.where(below & (pivot != 0), a[:, k] / safe, 0.0)
        a = a - l[:, None] * jnp.where(below, a[k], 0.0)[None, :]
        a = a.at[:, k].set(jnp.where(below, l, a[:, k]))
        return a, perm

    return jax.lax.fori_loop(0, n, step, (A, jnp.arange(n, dtype=jnp.int32)))


def _forward(L, b, unit: bool):
    """Solve L x = b for lower-triangular L (b: (n,) or (n, k))."""
    n = L.shape[-1]
    idx = jnp.arange(n)

    def step(i, x):
        row = jnp.where(idx < i, L[i], 0.0)
        r = b[i] - row @ x
        return x.at[i].set(r if unit else r / L[i, i])

    return jax.lax.fori_loop(0, n, step, jnp.zeros_like(b))


def _backward(U, b, unit: bool = False):
    """Solve U x = b for upper-triangular U."""
    n = U.shape[-1]
    idx = jnp.arange(n)

    def step(j, x):
        i = n - 1 - j
        row = jnp.where(idx > i, U[i], 0.0)
        r = b[i] - row @ x
        return x.at[i].set(r if unit else r / U[i, i])

    return jax.lax.fori_loop(0, n, step, jnp.zeros_like(b))


def plain_lu_solve(lu_and_perm, b: jax.Array, trans: int = 0) -> jax.Array:
    """Solve A x = b (``trans=0``) or Aᵀ x = b (``trans=1``) from :func:`lu_factor`."""
    lu, perm = lu_and_perm
    b = jnp.asarray(b, lu.dtype)
    if trans == 0:
        return _backward(lu, _forward(lu, b[perm], unit=True))
    y = _forward(lu.T, b, unit=False)  # Uᵀ y = b
    z = _backward(lu.T, y, unit=True)  # Lᵀ z = y
    return jnp.zeros_like(z).at[perm].set(z)  # x = Pᵀ z


def plain_solve_triangular(T: jax.Array, b: jax.Array, *, lower: bool) -> jax.Array:
    """Solve T x = b for triangular T (b: (n,) or (n, k)); differentiable by autodiff."""
    T = jnp.asarray(T)
    b = jnp.asarray(b, T.dtype)
    return _forward(T, b, unit=False) if lower else _backward(T, b)


def _square_system(name: str, A, b):
    """A (n, n) and b (n,) or (n, k) as arrays of A's dtype, or a ValueError naming ``name``."""
    A = jnp.asarray(A)
    b = jnp.asarray(b, A.dtype)
    if A.ndim != 2 or A.shape[0] != A.shape[1] or b.ndim not in (1, 2) or b.shape[0] != A.shape[0]:
        raise ValueError(f"{name}: expected A (n, n) and b (n,) or (n, k), got {A.shape} and {b.shape}")
    return A, b


def _solve_one(A, b):
    lu = plain_lu_factor(jax.lax.stop_gradient(A))
    return jax.lax.custom_linear_solve(
        lambda x: A @ x, b, solve=lambda _, r: plain_lu_solve(lu, r), transpose_solve=lambda _, r: plain_lu_solve(lu, r, trans=1))


def plain_solve(A: jax.Array, b: jax.Array) -> jax.Array:
    """x = A⁻¹ b for square A (b: (n,) or (n, k)), like :func:`jax.numpy.linalg.solve`
    without a batch axis (use ``vmap``). Singular A gives inf/NaN, as LAPACK does."""
    A, b = _square_system("solve", A, b)
    if b.ndim == 1:
        return _solve_one(A, b)
    return jax.vmap(lambda col: _solve_one(A, col), in_axes=1, out_axes=1)(b)


@jax.custom_jvp
def plain_slogdet(A: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(sign, log|det A|) of a square A from its LU factors; log|det| = -inf when A is singular."""
    lu, perm = plain_lu_factor(A)
    d = jnp.diagonal(lu)
    n = A.shape[-1]
    # parity of the permutation: count its cycles (n - cycles transpositions)
    swaps = _permutation_parity(perm, n)
    sign = jnp.prod(jnp.sign(d)) * jnp.where(swaps % 2 == 0, 1.0, -1.0).astype(A.dtype)
    return sign, jnp.sum(jnp.log(jnp.abs(d)))


def _permutation_parity(perm, n):
    visited = jnp.zeros((n,), bool)

    def outer(i, carry):
        visited, transpositions = carry

        def walk(_, c):
            v, j, length = c
            new = ~v[j]
            return v.at[j].set(True), jnp.where(new, perm[j], j), length + new.astype(jnp.int32)

        v, _, length = jax.lax.fori_loop(0, n, walk, (visited, jnp.asarray(i, perm.dtype), jnp.zeros((), jnp.int32)))
        return v, transpositions + jnp.maximum(length - 1, 0)

    return jax.lax.fori_loop(0, n, outer, (visited, jnp.zeros((), jnp.int32)))[1]


@plain_slogdet.defjvp
def _slogdet_jvp(primals, tangents):
    (A,), (dA,) = primals, tangents
    sign, logdet = plain_slogdet(A)
    # d log|det A| = tr(A⁻¹ dA); the sign is locally constant
    return (sign, logdet), (jnp.zeros_like(sign), jnp.trace(plain_solve(A, dA)))


def plain_qr(A: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Reduced QR of a tall A (m, n), m >= n, by Householder reflections (LAPACK ``geqrf`` +
    ``orgqr``'s convention: R_kk = -sign(a_kk) |a_k|). Returns Q (m, n) with QᵀQ = I and upper
    triangular R (n, n), A = Q R. Differentiable by autodiff (a zero column gives a zero R row)."""
    A = jnp.asarray(A)
    m, n = A.shape
    if m < n:
        raise ValueError(f"qr: expected a tall matrix (m >= n), got {A.shape}")
    rows = jnp.arange(m)
    tiny = jnp.finfo(A.dtype).tiny
    R = A
    vs = []
    for k in range(n):
        x = jnp.where(rows >= k, R[:, k], 0.0)
        norm_x = jnp.sqrt(jnp.sum(x * x) + tiny)
        alpha = -jnp.where(x[k] >= 0, 1.0, -1.0) * norm_x
        v = x - alpha * (rows == k)
        v = v / jnp.sqrt(jnp.sum(v * v) + tiny)
        R = R - 2.0 * v[:, None] * (v @ R)[None, :]
        vs.append(v)
    Q = jnp.eye(m, n, dtype=A.dtype)
    for v in reversed(vs):
        Q = Q - 2.0 * v[:, None] * (v @ Q)[None, :]
    return Q, jnp.triu(R[:n])

SMALL_SPD = 12  # spd_solve unrolls its Cholesky factorization up to this size


def _cholesky_unrolled(A):
    """The Cholesky factor of a small SPD matrix as a list of rows of scalars (Python loops: the
    ops are static, elementwise on any batch axes, and XLA fuses them)."""
    n = A.shape[-1]
    L = [[None] * n for _ in range(n)]
    for j in range(n):
        d = jnp.sqrt(A[j, j] - sum((L[j][k] * L[j][k] for k in range(j)), jnp.zeros((), A.dtype)))
        L[j][j] = d
        for i in range(j + 1, n):
            L[i][j] = (A[i, j] - sum((L[i][k] * L[j][k] for k in range(j)), jnp.zeros((), A.dtype))) / d
    return L


def _cholesky_solve_unrolled(L, b):
    """A⁻¹ b from the rows of L (A = L Lᵀ); b (n,) or (n, k), its rows handled as vectors."""
    n = len(L)
    y = [None] * n
    for i in range(n):
        y[i] = (b[i] - sum((L[i][k] * y[k] for k in range(i)), jnp.zeros_like(b[i]))) / L[i][i]
    x = [None] * n
    for i in reversed(range(n)):
        x[i] = (y[i] - sum((L[k][i] * x[k] for k in range(i + 1, n)), jnp.zeros_like(b[i]))) / L[i][i]
    return jnp.stack(x)


def spd_solve(A: jax.Array, b: jax.Array) -> jax.Array:
    """x = A⁻¹ b for a symmetric positive definite A (n, n), b (n,) or (n, k).

    Up to :data:`SMALL_SPD` rows (the grasp matrix's G Gᵀ, 6 x 6) an unrolled Cholesky
    factorization and substitution in elementwise operations: no LAPACK call, no pivoting loop.
    On the CPU ``jnp.linalg.solve``'s LU runs as a getrf call plus a ``while`` loop that turns
    pivots into a permutation, about a dozen small kernels per pivot; in the solver's tick on
    problem 4a that was ~30 % of the kernels launched (~900 → ~640 per tick at B = 16). Larger A
    go to :func:`solve`. Derivatives as for :func:`solve` (``custom_linear_solve``, symmetric).
    A that is not positive definite gives NaN.
    """
    A, b = _square_system("spd_solve", A, b)
    if A.shape[0] > SMALL_SPD:
        return solve(A, b)
    L = _cholesky_unrolled(jax.lax.stop_gradient(A))
    return jax.lax.custom_linear_solve(lambda x: A @ x, b, solve=lambda _, r: _cholesky_solve_unrolled(L, r),
                                       symmetric=True)


# --- the functions the grasp code calls: LAPACK/cuSOLVER by default, plain JAX where it hangs ----


def use_plain() -> bool:
    """True when the plain-JAX versions are used: the CPU backend with more than one device in
    this process (several CPU devices may run LAPACK kernels at once: the deadlock above), or
    ``GRASPJAX_PLAIN_LINALG=1``. Decided when a function is traced; constant for a process."""
    flag = os.environ.get("GRASPJAX_PLAIN_LINALG", "")
    if flag in ("0", "1"):
        return flag == "1"
    return jax.default_backend() == "cpu" and jax.device_count() > 1


def lu_factor(A):
    return plain_lu_factor(A) if use_plain() else jax.scipy.linalg.lu_factor(A)


def lu_solve(lu_and_piv, b, trans: int = 0):
    return plain_lu_solve(lu_and_piv, b, trans) if use_plain() else jax.scipy.linalg.lu_solve(lu_and_piv, b, trans=trans)


def solve(A, b):
    return plain_solve(A, b) if use_plain() else jnp.linalg.solve(A, b)


def solve_triangular(T, b, *, lower: bool):
    return plain_solve_triangular(T, b, lower=lower) if use_plain() else jax.scipy.linalg.solve_triangular(T, b, lower=lower)


def slogdet(A):
    return plain_slogdet(A) if use_plain() else tuple(jnp.linalg.slogdet(A))


def qr(A):
    if use_plain():
        return plain_qr(A)
    A = jnp.asarray(A)
    if A.shape[-2] < A.shape[-1]:
        raise ValueError(f"qr: expected a tall matrix (m >= n), got {A.shape}")
    return jnp.linalg.qr(A, mode="reduced")


def qr_r(A):
    """Only the R of :func:`qr` (LAPACK: ``mode="r"``, no Q formed)."""
    if use_plain():
        return plain_qr(A)[1]
    return jnp.linalg.qr(A, mode="r")


__all__ = ["qr_r", "lu_factor", "lu_solve", "qr", "slogdet", "solve", "solve_triangular", "spd_solve", "use_plain"] + [
    f"plain_{n}" for n in ("lu_factor", "lu_solve", "qr", "slogdet", "solve", "solve_triangular")]
