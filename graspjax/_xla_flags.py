"""XLA:CPU flags graspjax sets before JAX compiles anything, to work around two jaxlib bugs.

1. **LAPACK deadlock** (``--xla_cpu_enable_concurrency_optimized_scheduler=false``). Seen here
   (jax/jaxlib 0.10.2, 2-core machine): a jitted grasp evaluation that holds a determinant and a
   QR factorization hung on its second or third call. A native stack showed an XLA worker inside
   ``jaxlib/cpu/_lapack.so`` waiting on a ``BlockingCounter`` for batch partitions that needed a
   free worker of the same small thread pool, while the other workers were busy in the
   concurrently scheduled LAPACK call -- nested parallelism exhausting the pool. Disabling
   XLA:CPU's concurrency-optimized scheduler (so that independent LAPACK calls are not started
   side by side) made the same program finish every time.

2. **Wrong results from YNNPACK fusions** (``--xla_cpu_experimental_ynn_fusion_type=``, empty:
   none). jaxlib 0.10.2 hands dots and reductions to YNNPACK (``__ynn_fusion`` in the compiled
   HLO; every rotation ``R @ p`` under ``vmap`` becomes one). Its result is wrong for a vmapped
   matrix-vector product followed by a reduction once the batch exceeds 16 384 rows
   (jax-ml/jax#39103, reproduced here: ``jit(vmap(lambda r: sum((eye(3) @ r) ** 2)))`` on
   16 385 rows gives 267 911 424 instead of 268 435 456), and it crashes or hangs on high-rank
   broadcast-multiply-reduce kernels (jax-ml/jax#39257). Without it that program is exact, and
   in the graspjax programs compared here (signed distances; fingertip positions, contact frames
   and grasp matrices of 16 392 random postures) every lane came out bit-identical whether it
   ran in a batch of 16 392 or of 2 048; with it they differed by up to 7e-15.

Each flag is set through ``XLA_FLAGS`` unless the user has set it either way. XLA aborts on
flags it does not know, so the YNNPACK flag is added only on jaxlib >= 0.10 whose shared
libraries hold the flag's name (the jaxlib 0.10.0 and 0.10.2 libraries were checked to; a later
jaxlib that dropped it gets no flag rather than an abort at start-up).
"""

from __future__ import annotations

import functools
import importlib.metadata
import importlib.util
import mmap
import os
import pathlib
import warnings

SCHEDULER_FLAG = "xla_cpu_enable_concurrency_optimized_scheduler"
YNN_FLAG = "xla_cpu_experimental_ynn_fusion_type"


def _jaxlib_at_least(major: int, minor: int) -> bool:
    try:
        version = importlib.metadata.version("jaxlib")
    except importlib.metadata.PackageNotFoundError:  # pragma: no cover - jax without jaxlib
        return False
    parts = []
    for piece in version.split(".")[:2]:
        digits = "".join(ch for ch in piece if ch.isdigit())
        parts.append(int(digits or 0))
    return tuple(parts) >= (major, minor)


@functools.lru_cache(maxsize=None)
def _jaxlib_knows(flag: str) -> bool:
    """Whether one of jaxlib's shared libraries holds the flag's name (read through mmap: about
    20 ms for jaxlib 0.10.2, whose name sits 19 MB into libjax_common.so)."""
    spec = importlib.util.find_spec("jaxlib")
    if spec is None or spec.origin is None:  # pragma: no cover - jax without jaxlib
        return False
    needle = flag.encode()
    libraries = sorted(pathlib.Path(spec.origin).parent.glob("*.so"), key=lambda p: p.name != "libjax_common.so")
    for path in libraries:
        try:
            with open(path, "rb") as fh, mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ) as data:
                if data.find(needle) >= 0:
                    return True
        except (OSError, ValueError):  # unreadable or empty: look at the next one
            continue
    return False


def wanted_flags() -> list[str]:
    """The ``--flag=value`` items graspjax adds to ``XLA_FLAGS`` on this jaxlib."""
    flags = [f"--{SCHEDULER_FLAG}=false"]
    if _jaxlib_at_least(0, 10) and _jaxlib_knows(YNN_FLAG):
        flags.append(f"--{YNN_FLAG}=")
    return flags


def apply() -> None:
    """Add the work-around flags the user has not set to ``XLA_FLAGS`` (warn if JAX already started)."""
    current = os.environ.get("XLA_FLAGS", "")
    missing = [f for f in wanted_flags() if f[2:].split("=")[0] not in current]
    if not missing:
        return  # the user decided, or graspjax was imported before
    from jax._src import xla_bridge

    if getattr(xla_bridge, "_backends", None):
        warnings.warn(
            "graspjax was imported after JAX initialized its backends, so it could not set "
            f"XLA_FLAGS={' '.join(missing)}: jitted CPU code with several linear-algebra calls may "
            "hang (jaxlib LAPACK deadlock), and batches of more than 16384 lanes may compute wrong "
            "results (jaxlib YNNPACK fusion). Import graspjax first or set the flags yourself.",
            stacklevel=3,
        )
        return
    os.environ["XLA_FLAGS"] = " ".join([current, *missing]).strip()
