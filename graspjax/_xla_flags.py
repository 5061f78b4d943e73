"""Work around a deadlock of jaxlib's CPU LAPACK kernels under XLA's concurrent scheduler.

Seen here (jax/jaxlib 0.10.2, 2-core machine): a jitted grasp evaluation that holds a
determinant and a QR factorization hung on its second or third call. A native stack showed an
XLA worker inside ``jaxlib/cpu/_lapack.so`` waiting on a ``BlockingCounter`` for batch
partitions that needed a free worker of the same small thread pool, while the other workers
were busy in the concurrently scheduled LAPACK call -- nested parallelism exhausting the pool.
Disabling XLA:CPU's concurrency-optimized scheduler (so that independent LAPACK calls are not
started side by side) made the same program finish every time. graspjax sets the flag through
``XLA_FLAGS`` before JAX compiles anything, unless the user has set it either way.
"""

from __future__ import annotations

import os
import warnings

FLAG = "xla_cpu_enable_concurrency_optimized_scheduler"


def avoid_lapack_deadlock() -> None:
    flags = os.environ.get("XLA_FLAGS", "")
    if FLAG in flags:
        return  # the user decided
    from jax._src import xla_bridge

    if getattr(xla_bridge, "_backends", None):
        warnings.warn(
            "graspjax was imported after JAX initialized its backends, so it could not set "
            f"XLA_FLAGS=--{FLAG}=false; jitted CPU code with several linear-algebra calls may hang "
            "(jaxlib LAPACK deadlock). Import graspjax first or set the flag yourself.",
            stacklevel=3,
        )
        return
    os.environ["XLA_FLAGS"] = (flags + f" --{FLAG}=false").strip()
