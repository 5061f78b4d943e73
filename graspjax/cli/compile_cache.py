"""The command line's persistent JAX compilation cache (``~/.cache/graspjax/jax`` by default,
bounded in size and locked with filelock), so that a second ``graspjax sweep`` of the same
problem loads its compiled programs instead of compiling them again.
"""

from __future__ import annotations

import importlib.util
import os
import pathlib
import sys

from graspjax.io import trace_cache as _trace_cache


def compile_cache_dir() -> pathlib.Path | None:
    """Where the command line keeps compiled programs: ``$GRASPJAX_CACHE_DIR``, else
    ``$XDG_CACHE_HOME/graspjax/jax`` (``~/.cache/graspjax/jax``); None when
    ``GRASPJAX_COMPILE_CACHE`` is ``off`` (or ``0``, ``false``, ``no``)."""
    if os.environ.get("GRASPJAX_COMPILE_CACHE", "").strip().lower() in ("off", "0", "false", "no"):
        return None
    if os.environ.get("GRASPJAX_CACHE_DIR"):
        return pathlib.Path(os.environ["GRASPJAX_CACHE_DIR"]).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return pathlib.Path(base) / "graspjax" / "jax"

COMPILE_CACHE_MAX_BYTES = 2 << 30  # the compile cache's bound (a default sweep's programs take ~5 MB)


def enable_compile_cache() -> str | None:
    """Turn on JAX's persistent compilation cache for this process at :func:`compile_cache_dir`.

    A sweep's solver takes 15-20 s to compile on a 2-core CPU; from the cache it loads in well
    under that (tracing it still takes a few seconds). JAX keys every entry by the program, the
    compile options, the backend and the jax/jaxlib versions, so a changed problem, chunk size,
    setting or version compiles anew. Programs that took >= 0.1 s to compile are kept (JAX's
    default is 1 s), unless ``JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS`` is set. The cache is
    bounded to :data:`COMPILE_CACHE_MAX_BYTES` (least recently used entries go first), which also
    makes JAX lock it around reads and writes, so that concurrent runs can share it; not when
    ``JAX_COMPILATION_CACHE_MAX_SIZE`` is set (-1: unbounded, unlocked) or
    ``jax_compilation_cache_max_size`` was set to a bound, nor for a directory this process cannot
    write (a lock and access times need writes) or without the filelock package. The MJX
    contact check's traced program is kept too, in ``traces/`` (:mod:`graspjax.io.trace_cache`,
    bounded to its ``MAX_BYTES``): tracing MJX's collision code is most of the check's cost from
    the cache. A cache
    directory the user has configured for JAX
    (``JAX_COMPILATION_CACHE_DIR`` or ``jax_compilation_cache_dir``) is left as it is. A
    directory that cannot be created leaves the cache off (with a note on stderr): caching
    never stops a run. Returns the directory in use, or None.
    """
    import jax

    current = jax.config.jax_compilation_cache_dir
    if current:
        return str(current)
    target = compile_cache_dir()
    if target is None:
        return None
    try:
        target.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        print(f"graspjax: note: compilation cache off ({target}: {exc.strerror or exc})", file=sys.stderr)
        return None
    jax.config.update("jax_compilation_cache_dir", str(target))

    _trace_cache.set_directory(target / "traces")  # the MJX check's traced program (jax.export)
    if "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS" not in os.environ:
        # JAX keeps only programs that took >= 1 s to compile; the start sampler's tests and the
        # reference log M take 0.5-1 s each on a 2-core CPU
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.1)
    if "JAX_COMPILATION_CACHE_MAX_SIZE" not in os.environ and jax.config.jax_compilation_cache_max_size == -1 \
            and os.access(target, os.W_OK) and importlib.util.find_spec("filelock") is not None:
        # JAX's default (-1: unbounded) reads and writes entries without a lock: a run can read
        # an entry another run is still writing (JAX then warns and compiles), and two runs can
        # write one entry at once (JAX never replaces an existing entry, so a damaged one would
        # stay). With a bound, JAX locks the directory (filelock) around every read and write and
        # evicts the least recently used entries.
        jax.config.update("jax_compilation_cache_max_size", COMPILE_CACHE_MAX_BYTES)
    if jax.config.jax_compilation_cache_max_size != -1:
        _stamp_unbounded_entries(target)
    return str(target)


def _stamp_unbounded_entries(directory: pathlib.Path) -> None:
    """Give entries written by an unbounded cache (graspjax before 2026-12-17, or JAX's default)
    the access-time file JAX's eviction reads (``<key>-atime`` next to ``<key>-cache``,
    jax/_src/lru_cache.py); without it every later write of that cache would fail with a
    warning. Best effort."""
    import time

    stamp = time.time_ns().to_bytes(8, "little")
    try:
        for entry in directory.glob("*-cache"):
            atime = entry.with_name(entry.name[: -len("-cache")] + "-atime")
            if not atime.exists():
                atime.write_bytes(stamp)
    except OSError:
        pass
