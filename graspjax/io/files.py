"""Atomic result files and digests: a leaf that imports nothing from the package.

Each writer (:func:`write_json_atomic`, :func:`savez_atomic`, :func:`write_text_atomic`,
:func:`savefig_atomic`) serializes into a temporary file in the target's directory, flushes and
fsyncs it, then renames it over the target with ``os.replace`` (atomic on POSIX when both are on
one file system) and fsyncs the directory. A reader sees the old file or the new one, never a
half-written one; an exception while serializing leaves the old file untouched and no temporary
behind. The JSON writer converts NumPy/JAX arrays and scalars and writes non-finite floats (NaN,
±inf) as ``null``, so the output is strict JSON. :func:`file_digest`, :func:`verify_file` and
:func:`array_digest` give the SHA-256 records that checkpoints and result manifests keep.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import io
import json
import math
import os
import pathlib
import stat
import tempfile
from collections.abc import Callable, Mapping

import numpy as np


@functools.cache
def _default_file_mode() -> int:
    """0o666 minus the process umask: the mode ``open(path, "w")`` would give a new file.

    (``tempfile.mkstemp`` creates 0o600 files; the result must not stay private.) The umask can
    only be read by setting it, so this is done once.
    """
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def _fsync_directory(directory: pathlib.Path) -> None:
    if not hasattr(os, "O_DIRECTORY"):  # pragma: no cover - not POSIX
        return
    fd = os.open(directory, os.O_RDONLY | os.O_DIRECTORY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _write_atomic(path, write: Callable[[io.BufferedWriter], None]) -> pathlib.Path:
    """Call ``write(f)`` on a temporary file beside ``path``, fsync it and rename it onto ``path``.

    The temporary is ``.<name>.<random>.tmp`` in the same directory (``os.replace`` is atomic
    only within one file system). An existing target keeps its permission bits; a new one gets
    the usual 0o666 & ~umask. On any exception the temporary is removed and the target is left
    as it was; an ``OSError`` of the temporary (a directory that cannot hold files, a full disk)
    is raised naming ``path``, the file the caller asked for.
    """
    path = pathlib.Path(path)
    directory = path.parent if str(path.parent) else pathlib.Path(".")
    try:
        mode = stat.S_IMODE(os.stat(path).st_mode)
    except FileNotFoundError:
        mode = _default_file_mode()
    try:
        fd, tmp_name = tempfile.mkstemp(dir=directory, prefix=f".{path.name}.", suffix=".tmp")
    except OSError as exc:  # the error names the target, not the temporary it never became
        raise OSError(exc.errno, exc.strerror, str(path)) from None
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fchmod(f.fileno(), mode)
            os.fsync(f.fileno())
        os.replace(tmp_name, path)
    except BaseException as exc:
        try:
            os.unlink(tmp_name)
        except FileNotFoundError:
            pass
        if isinstance(exc, OSError) and exc.filename == tmp_name:  # a full disk, a target that is a directory
            raise OSError(exc.errno, exc.strerror, str(path)) from None
        raise
    _fsync_directory(directory)
    return path


def write_text_atomic(path, text: str, *, encoding: str = "utf-8") -> pathlib.Path:
    """Write ``text`` to ``path`` atomically (see the module docstring). Returns the path."""
    if not isinstance(text, str):
        raise TypeError(f"text: expected str, got {type(text).__name__}")
    data = text.encode(encoding)
    return _write_atomic(path, lambda f: f.write(data))


def to_jsonable(obj, _where: str = "obj"):
    """``obj`` as plain Python JSON values: dict, list, str, int, float, bool, None.

    Converts NumPy and JAX arrays (nested lists) and scalars, tuples and lists, NamedTuples and
    dataclass instances (dicts of their fields), ``pathlib`` paths (str) and dict keys that are
    numbers (str, as ``json`` does). Non-finite floats (NaN, ±inf) become ``None`` (JSON null).

    Raises:
      TypeError naming where in ``obj`` the value sits (e.g. ``obj['runs'][3]``) for anything
      else: complex numbers, sets, arbitrary objects.
    """
    if obj is None or isinstance(obj, (bool, str)):
        return obj
    if isinstance(obj, int):
        return int(obj)  # also IntEnum members (status codes) -> their value
    if isinstance(obj, float):
        return float(obj) if math.isfinite(obj) else None
    if isinstance(obj, np.generic):
        if np.iscomplexobj(obj):
            raise TypeError(f"{_where}: cannot write a complex number ({obj!r}) as JSON")
        return to_jsonable(obj.item(), _where)
    if isinstance(obj, pathlib.PurePath):
        return str(obj)
    if isinstance(obj, Mapping):
        out = {}
        for key, value in obj.items():
            if isinstance(key, np.generic):
                key = key.item()
            if isinstance(key, (bool, int, float)) or key is None:
                key = json.dumps(key)  # what json.dumps does with such keys (True -> "true")
            elif not isinstance(key, str):
                raise TypeError(f"{_where}: dict key {key!r} ({type(key).__name__}) is not a string or number")
            out[key] = to_jsonable(value, f"{_where}[{key!r}]")
        return out
    if isinstance(obj, tuple) and hasattr(obj, "_asdict"):  # NamedTuple (e.g. GFOResult)
        return to_jsonable(obj._asdict(), _where)
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return to_jsonable({f.name: getattr(obj, f.name) for f in dataclasses.fields(obj)}, _where)
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v, f"{_where}[{i}]") for i, v in enumerate(obj)]
    if isinstance(obj, np.ndarray) or hasattr(obj, "__array__"):
        arr = np.asarray(obj)
        if np.iscomplexobj(arr):
            raise TypeError(f"{_where}: cannot write a complex array as JSON")
        if arr.dtype.kind not in "biufUSO":
            raise TypeError(f"{_where}: cannot write an array of dtype {arr.dtype} as JSON")
        return to_jsonable(arr.tolist(), _where)
    raise TypeError(f"{_where}: cannot write a {type(obj).__name__} as JSON")


def write_json_atomic(path, obj, *, indent: int | None = 2, sort_keys: bool = False) -> pathlib.Path:
    """Write ``obj`` as strict JSON to ``path`` atomically; NaN/inf are written as null.

    ``obj`` is converted with :func:`to_jsonable` and encoded completely before the target is
    touched, so a value that cannot be encoded raises ``TypeError`` and leaves any existing file
    as it was. Returns the path.
    """
    text = json.dumps(to_jsonable(obj), indent=indent, sort_keys=sort_keys, allow_nan=False, ensure_ascii=False)
    return write_text_atomic(path, text + "\n")

_ZIP_EPOCH = (1980, 1, 1, 0, 0, 0)  # the earliest ZIP timestamp: entries carry no write time


def _write_npz(f, arrays: Mapping[str, np.ndarray]) -> None:
    """The ``numpy.savez`` format (an uncompressed ZIP of ``.npy`` entries), byte-reproducible:
    ``np.savez`` stamps every entry with the current time, so the same arrays written twice
    would give different bytes (and checksums); here every entry has a fixed timestamp."""
    import zipfile

    with zipfile.ZipFile(f, mode="w", compression=zipfile.ZIP_STORED, allowZip64=True) as zf:
        for key, arr in arrays.items():
            info = zipfile.ZipInfo(f"{key}.npy", date_time=_ZIP_EPOCH)
            info.external_attr = 0o644 << 16
            with zf.open(info, "w", force_zip64=True) as entry:
                np.lib.format.write_array(entry, arr, allow_pickle=False)


def savez_atomic(path, **arrays) -> pathlib.Path:
    """``numpy.savez`` to exactly ``path`` (no ".npz" appended), atomically and reproducibly.

    Every value is converted with ``np.asarray`` first (JAX arrays included). Object arrays
    are refused (``ValueError`` naming the key): they would be pickled and need
    ``allow_pickle=True`` to load. The same arrays always give the same bytes (no timestamps
    in the ZIP entries), so a file's SHA-256 identifies its content. Read back with
    ``np.load(path)``. Returns the path.
    """
    converted = {}
    for key, value in arrays.items():
        arr = np.asarray(value)
        if arr.dtype == object:
            raise ValueError(f"{key}: object arrays are not written (they would need pickle); convert to a numeric array")
        converted[key] = arr
    return _write_atomic(path, lambda f: _write_npz(f, converted))


def savefig_atomic(fig, path, **savefig_kwargs) -> pathlib.Path:
    """``fig.savefig`` to ``path`` atomically; the format is the path's suffix (default PNG).

    Extra keywords go to ``Figure.savefig`` (e.g. ``dpi``). Returns the path.
    """
    path = pathlib.Path(path)
    savefig_kwargs.setdefault("format", path.suffix[1:].lower() or "png")
    return _write_atomic(path, lambda f: fig.savefig(f, **savefig_kwargs))


class CheckpointError(ValueError):
    """A checkpoint or result file that is corrupt, truncated or of another sweep."""


def file_digest(path) -> dict:
    """``{"sha256": hex, "bytes": size}`` of a file."""
    h = hashlib.sha256()
    size = 0
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
            size += len(block)
    return {"sha256": h.hexdigest(), "bytes": size}


def verify_file(path, expected: dict, what: str = "file") -> None:
    """Raise :class:`CheckpointError` if ``path`` is missing or differs from ``expected`` (a
    :func:`file_digest`): the message names the file and says whether it is truncated."""
    path = pathlib.Path(path)
    try:
        got = file_digest(path)
    except FileNotFoundError:
        raise CheckpointError(f"{path}: {what} is missing") from None
    if got["bytes"] != expected.get("bytes"):
        raise CheckpointError(f"{path}: {what} is truncated or corrupt ({got['bytes']} bytes, the manifest records "
                              f"{expected.get('bytes')})")
    if got["sha256"] != expected.get("sha256"):
        raise CheckpointError(f"{path}: {what} is corrupt (SHA-256 differs from the one recorded when it was written)")


def array_digest(*arrays) -> str:
    """SHA-256 over dtypes, shapes and bytes of NumPy-convertible arrays."""
    h = hashlib.sha256()
    for a in arrays:
        a = np.ascontiguousarray(np.asarray(a))
        h.update(f"{a.dtype.str}{a.shape}".encode())
        h.update(a.tobytes())
    return h.hexdigest()
