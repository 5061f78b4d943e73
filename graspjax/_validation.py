"""Host-side input checks shared by the public entry points.

Shapes are static, so shape errors are raised even under ``jit``. Value checks (NaN/inf,
signs) can only look at concrete arrays: they run when a function is called eagerly and are
skipped for tracers, where values are unknown -- inside jitted batches the solvers report a
per-lane status instead (docs/architecture.md, "Errors").
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np


def is_concrete(x) -> bool:
    """True when ``x`` holds known values (not a tracer inside jit/vmap/grad)."""
    return not isinstance(x, jax.core.Tracer)


def as_array(name: str, x, core_shape: tuple[int | None, ...], *, dtype=None) -> jax.Array:
    """Convert ``x`` to a floating JAX array and check its trailing ("core") shape.

    ``None`` in ``core_shape`` matches any size. Leading axes are batch axes. Raises
    ``ValueError`` naming ``name`` on a wrong shape, a non-numeric value, or -- when ``x`` is
    concrete -- NaN/inf entries.
    """
    if not isinstance(x, jax.Array):
        try:
            arr = np.asarray(x)
        except Exception as exc:  # pragma: no cover - exotic objects
            raise ValueError(f"{name}: cannot be read as an array ({exc})") from exc
        if arr.dtype == object or not (np.issubdtype(arr.dtype, np.number) or arr.dtype == bool):
            raise ValueError(f"{name}: expected a numeric array, got dtype {arr.dtype}")
        x = arr
    x = jnp.asarray(x)
    if not jnp.issubdtype(x.dtype, jnp.floating):
        x = x.astype(dtype or jnp.zeros(()).dtype)
    elif dtype is not None:
        x = x.astype(dtype)
    nd = len(core_shape)
    if x.ndim < nd or any(c is not None and s != c for s, c in zip(x.shape[x.ndim - nd :], core_shape)):
        want = "(..., " + ", ".join("n" if c is None else str(c) for c in core_shape) + ")"
        raise ValueError(f"{name}: expected shape {want}, got {tuple(x.shape)}")
    # NumPy, not jnp: a concrete array captured by a function being traced would otherwise
    # become a tracer inside this check.
    if is_concrete(x) and not np.all(np.isfinite(np.asarray(x))):
        raise ValueError(f"{name}: contains NaN or inf")
    return x


def check_positive(name: str, x, *, allow_zero: bool = False) -> None:
    """Raise ``ValueError`` naming ``name`` if a concrete ``x`` has an entry <= 0 (< 0)."""
    if not is_concrete(x):
        return
    arr = np.asarray(x)
    bad = arr < 0 if allow_zero else arr <= 0
    if np.any(bad):
        rel = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name}: must be {rel}, got {arr[bad].ravel()[:3].tolist()}")


def check_rotations(name: str, R, *, atol: float = 1e-6) -> None:
    """Raise ``ValueError`` naming ``name`` if concrete (..., 3, 3) matrices are not proper rotations."""
    if not is_concrete(R) or R.size == 0:
        return
    R = np.asarray(R)
    err = np.abs(np.swapaxes(R, -1, -2) @ R - np.eye(3)).max()
    if err > atol or np.any(np.linalg.det(R) <= 0):
        raise ValueError(f"{name}: not proper rotations (max |RᵀR - I| = {err:.3g}, or det <= 0)")


def check_choice(name: str, value: str, choices: tuple[str, ...]) -> str:
    if value not in choices:
        raise ValueError(f"{name}: must be one of {choices}, got {value!r}")
    return value


def broadcast_batch(*arrays_and_core_ndims):
    """Broadcast the leading (batch) axes of several ``(array, core_ndim)`` pairs explicitly.

    Broadcasting batch axes of different rank is part of graspjax's API (one wrist or one centre
    of mass for a batch of grasps); doing it explicitly keeps the library valid under
    ``jax_numpy_rank_promotion="raise"``, which ``jnp.vectorize`` enforces.
    """
    batch = np.broadcast_shapes(*(x.shape[: x.ndim - nd] for x, nd in arrays_and_core_ndims))
    return tuple(jnp.broadcast_to(x, batch + x.shape[x.ndim - nd :]) for x, nd in arrays_and_core_ndims)


def vectorize(fn, signature: str, *args):
    """``jnp.vectorize(fn, signature)(*args)`` with the batch axes broadcast by :func:`broadcast_batch`."""
    ins = signature.split("->")[0]
    core_ndims = [0 if not s.strip("()") else len(s.strip("()").split(",")) for s in ins.replace("),(", ")|(").split("|")]
    return jnp.vectorize(fn, signature=signature)(*broadcast_batch(*zip(args, core_ndims)))
