"""Traced programs kept on disk (``jax.export``), so that a new process skips the tracing.

JAX's persistent compilation cache (turned on by the command line) keeps compiled programs, but
every process still traces its functions before it can look them up. For the MJX contact check
that tracing is most of its cost on a warm start: MJX's collision driver takes 6-9 s to trace on
a 2-core CPU, its compilation loads from the cache in well under a second. This module stores
the traced program (StableHLO, serialized by ``jax.export``) under a key of everything it
depends on; a later process deserializes it and only lowers and compiles the call.

The key holds the caller's own fields (the model's XML, tolerances, shapes and dtypes), the
structure of the arguments (their pytree definition), the JAX, jaxlib, MuJoCo and MJX versions,
the backend, and a hash of graspjax's own source files: any change to the code that builds the
program makes a new entry. A file that cannot be read or deserialized is traced anew and
replaced; one that cannot be written leaves the run as it was. Files are written atomically
(a temporary file, then a rename).

The directory is bounded (:data:`MAX_BYTES`, or ``max_bytes`` of :func:`set_directory`): a read
marks its entry as used (its modification time), and after a write the least recently used
entries are removed until the rest fit, never the one just written. Each change of graspjax's
source or of a version makes new entries, so an unbounded directory would only grow. A file
removed by another process between its listing and its read is traced anew, like a damaged one.

Off unless a directory is set (:func:`set_directory`; the CLI uses a subdirectory of its compile
cache): library use writes nothing.
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
import os
import pathlib
import tempfile
import time

import jax

MAX_BYTES = 256 << 20  # the directory's default bound (the MJX check's entry takes about 0.2 MB)
_STALE_TMP_S = 24 * 3600  # a temporary file this old is left over from a killed process

_directory: pathlib.Path | None = None
_max_bytes: int = MAX_BYTES


def set_directory(path, max_bytes: int | None = None) -> None:
    """Keep traced programs under ``path`` (created on first write), at most ``max_bytes`` of them
    (default :data:`MAX_BYTES`); None turns it off."""
    global _directory, _max_bytes
    if max_bytes is not None and (not isinstance(max_bytes, int) or isinstance(max_bytes, bool) or max_bytes < 0):
        raise ValueError(f"max_bytes: expected an integer >= 0, got {max_bytes!r}")
    _directory = None if path is None else pathlib.Path(path)
    _max_bytes = MAX_BYTES if max_bytes is None else max_bytes


def directory() -> pathlib.Path | None:
    return _directory


def _digest_sources() -> str:
    root = pathlib.Path(__file__).parents[1]  # the package's root: every module of graspjax
    h = hashlib.sha256()
    for p in sorted(root.rglob("*.py")):
        rel = p.relative_to(root)
        # an editor's lock or backup file (".#kinematics.py", often a dangling link) is not source
        if any(part.startswith(".") for part in rel.parts) or not p.is_file():
            continue
        try:
            data = p.read_bytes()
        except OSError:  # vanished or unreadable since the listing: not part of this build
            continue
        h.update(str(rel).encode())
        h.update(data)
    return h.hexdigest()


# at import, so that it describes the code this process runs even if the files change later
_SOURCE_DIGEST = _digest_sources()


def source_digest() -> str:
    """SHA-256 over graspjax's own source files (their paths and bytes), taken when graspjax
    was imported."""
    return _SOURCE_DIGEST


def _versions() -> dict:
    import jaxlib
    import mujoco

    out = {"jax": jax.__version__, "jaxlib": jaxlib.__version__, "mujoco": mujoco.__version__,
           "backend": jax.default_backend(), "x64": bool(jax.config.jax_enable_x64)}
    try:
        from importlib.metadata import version

        out["mujoco_mjx"] = version("mujoco-mjx")
    except Exception:  # pragma: no cover - not installed from a distribution
        out["mujoco_mjx"] = None
    return out


def key(name: str, fields: dict, args) -> str:
    """The entry's file name: ``name`` and a SHA-256 of fields, argument structure, shapes and dtypes,
    versions and graspjax's source."""
    leaves, treedef = jax.tree.flatten(args)
    payload = {"fields": fields, "treedef": str(treedef), "avals": [(tuple(x.shape), str(x.dtype)) for x in leaves],
               "versions": _versions(), "source": source_digest()}
    digest = hashlib.sha256(json.dumps(payload, sort_keys=True, default=str).encode()).hexdigest()
    return f"{name}-{digest[:32]}.jaxexport"


def exported(name: str, fn, args, fields: dict, *, trace_context=None):
    """The ``jax.export.Exported`` of ``jax.jit(fn)(*args)``: read from the directory if there, else
    traced, exported and written there. None when no directory is set or serialization is not
    available (JAX needs the ``flatbuffers`` package). ``fn`` must take and return flat
    sequences or tuples of arrays (no custom pytree nodes); ``trace_context`` is an optional
    context manager entered while tracing."""
    if _directory is None:
        return None
    if importlib.util.find_spec("flatbuffers") is None:  # what jax.export's serialization needs
        return None
    path = _directory / key(name, fields, args)
    if path.is_file():
        try:
            exp = jax.export.deserialize(bytearray(path.read_bytes()))
        except Exception:  # a damaged, foreign or just removed file: trace anew and replace it
            pass
        else:
            try:
                os.utime(path)  # recently used: the last to be evicted
            except OSError:
                pass
            return exp
    specs = jax.tree.map(lambda x: jax.ShapeDtypeStruct(x.shape, x.dtype), args)
    if trace_context is not None:
        with trace_context():
            exp = jax.export.export(jax.jit(fn))(*specs)
    else:
        exp = jax.export.export(jax.jit(fn))(*specs)
    tmp = None
    try:
        _directory.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=_directory, prefix=".tmp-", suffix=".jaxexport")
        with os.fdopen(fd, "wb") as f:
            f.write(exp.serialize())
        os.replace(tmp, path)
    except OSError:  # not writable: this process still has its program
        if tmp is not None and os.path.exists(tmp):
            os.unlink(tmp)
    else:
        prune(keep=path)
    return exp


def prune(keep: pathlib.Path | None = None) -> list[pathlib.Path]:
    """Remove the least recently used entries (oldest modification time first) until the
    directory's entries take at most the bound, never ``keep``; also temporary files older than a
    day. Returns the removed paths. Files that vanish or cannot be removed meanwhile are skipped."""
    if _directory is None:
        return []
    removed, entries = [], []
    now = time.time()
    try:
        listing = list(_directory.iterdir())
    except OSError:
        return []
    for p in listing:
        try:
            st = p.stat()
        except OSError:
            continue
        if p.name.startswith(".tmp-"):
            if now - st.st_mtime > _STALE_TMP_S:
                try:
                    p.unlink()
                    removed.append(p)
                except OSError:
                    pass
        elif p.suffix == ".jaxexport":
            entries.append((st.st_mtime, p.name, st.st_size, p))
    total = sum(e[2] for e in entries)
    for _, _, size, p in sorted(entries):
        if total <= _max_bytes:
            break
        if p == keep:
            continue
        try:
            p.unlink()
            removed.append(p)
        except FileNotFoundError:  # removed by another process meanwhile: gone either way
            pass
        except OSError:
            continue
        total -= size
    return removed
