"""Resumable sweeps: per-chunk results on disk with checksums, and stopping on SIGINT/SIGTERM.

Host-side only (NumPy, JSON), never traced. :func:`graspjax.sweep` with ``checkpoint=DIR``
writes every finished chunk of restarts to ``DIR/chunk_<k>.npz`` (atomically: write, fsync,
rename) and then records it, with its SHA-256 and size, in ``DIR/manifest.json``, which also
holds the sweep's *fingerprint*: the configuration, the number of restarts, the chunk size, the
history switch, digests of the problem data and of all initial guesses, and the build that
solved the chunks (:func:`build_id`: graspjax's version and a digest of its source files, and
the JAX and jaxlib versions, so that a checkpoint is never finished by changed programs, which
would mix two programs' results in one sweep). A move to another machine or backend is allowed,
and so is another device count, except that an SPMD sweep over several devices records that
(its chunks differ from one device's). Only a resume on the same backend, versions and
sharding ends with arrays bit-identical to an uninterrupted run. A later call with
the same fingerprint loads the recorded chunks instead of recomputing them, so an interrupted
sweep continues where it stopped and ends with bit-identical arrays (the starts depend only on
the configuration, the number of restarts and the seed: they are drawn all at once, up front,
and their digest is checked). A chunk file whose checksum or size does not match the manifest
raises :class:`CheckpointError` naming the file: a corrupt or truncated file is never half-read.

:class:`StopOnSignals` turns SIGINT and SIGTERM into a flag that the sweep polls between
chunks (the chunk in flight is finished and saved); a second signal interrupts at once.
"""

from __future__ import annotations

import hashlib
import json
import pathlib
import signal
import threading

import numpy as np

__all__ = ["CheckpointError", "ChunkStore", "StopOnSignals", "build_id", "file_digest", "verify_file", "array_digest"]

MANIFEST = "manifest.json"
_FORMAT = 1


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


def build_id() -> dict:
    """The programs' build: ``{"graspjax": version, "source_sha256": digest of its .py files
    (taken at import), "jax": version, "jaxlib": version}``."""
    import jax
    import jaxlib

    from graspjax import __version__
    from graspjax._trace_cache import source_digest

    return {"graspjax": __version__, "source_sha256": source_digest(), "jax": jax.__version__,
            "jaxlib": jaxlib.__version__}


class ChunkStore:
    """The chunk files and manifest of one sweep in a directory (created on the first save).

    Args:
      directory: where the chunks live (``graspjax sweep`` uses ``OUT/checkpoint``).
      fingerprint: JSON-serializable description of the sweep; chunks recorded under another
        fingerprint are refused (:class:`CheckpointError`), never mixed in.
      n_chunks: total number of chunks of the sweep.
    """

    def __init__(self, directory, fingerprint: dict, n_chunks: int):
        self.directory = pathlib.Path(directory)
        self.fingerprint = json.loads(json.dumps(fingerprint))  # plain JSON values, compared as such
        self.n_chunks = int(n_chunks)
        self.chunks: dict[str, dict] = {}

    @property
    def manifest_path(self) -> pathlib.Path:
        return self.directory / MANIFEST

    def _chunk_path(self, k: int) -> pathlib.Path:
        return self.directory / f"chunk_{k:05d}.npz"

    @staticmethod
    def read_manifest(directory) -> dict | None:
        """The manifest of ``directory`` (None if there is none); CheckpointError if unreadable."""
        path = pathlib.Path(directory) / MANIFEST
        try:
            text = path.read_text()
        except FileNotFoundError:
            return None
        except (OSError, UnicodeDecodeError) as exc:
            raise CheckpointError(f"{path}: unreadable ({exc})") from None
        try:
            manifest = json.loads(text)
        except json.JSONDecodeError as exc:
            raise CheckpointError(f"{path}: corrupt or truncated (not valid JSON: {exc})") from None
        if not (isinstance(manifest, dict) and manifest.get("format") == _FORMAT and isinstance(manifest.get("chunks"), dict)
                and isinstance(manifest.get("fingerprint"), dict)):
            raise CheckpointError(f"{path}: not a graspjax sweep checkpoint manifest (format {_FORMAT})")
        return manifest

    def load(self) -> dict[int, dict[str, np.ndarray]]:
        """The recorded chunks, verified against their checksums: {chunk index: arrays}."""
        manifest = self.read_manifest(self.directory)
        if manifest is None:
            return {}
        if manifest["fingerprint"] != self.fingerprint or manifest.get("n_chunks") != self.n_chunks:
            differ = sorted(k for k in set(manifest["fingerprint"]) | set(self.fingerprint)
                            if manifest["fingerprint"].get(k) != self.fingerprint.get(k))
            if differ == ["build"]:
                theirs = manifest["fingerprint"].get("build")
                version = theirs.get("graspjax") if isinstance(theirs, dict) else None
                raise CheckpointError(
                    f"{self.manifest_path}: the checkpoint was written by another build (graspjax "
                    f"{version or 'unknown'}; its source files, JAX or jaxlib differ); finishing it with this one "
                    f"would mix two programs' results in one sweep: finish it with that build, or remove it and "
                    f"start again")
            raise CheckpointError(f"{self.manifest_path}: the checkpoint is of another sweep (differs in: "
                                  f"{', '.join(differ) or 'n_chunks'}); use another directory or remove it")
        out = {}
        for name, digest in manifest["chunks"].items():
            try:
                k = int(name)
            except ValueError:
                raise CheckpointError(f"{self.manifest_path}: bad chunk entry {name!r}") from None
            if not 0 <= k < self.n_chunks or not isinstance(digest, dict):
                raise CheckpointError(f"{self.manifest_path}: bad chunk entry {name!r}")
            path = self._chunk_path(k)
            verify_file(path, digest, "chunk file")
            try:
                with np.load(path, allow_pickle=False) as z:
                    out[k] = {key: z[key] for key in z.files}
            except Exception as exc:  # noqa: BLE001 - a file that passed its checksum but does not parse
                raise CheckpointError(f"{path}: unreadable chunk file ({exc})") from None
        self.chunks = dict(manifest["chunks"])
        return out

    def begin(self) -> None:
        """Write the manifest (no chunks yet) if there is none: from here on the directory is
        resumable, even if the process dies before the first chunk is done."""
        if not self.manifest_path.exists():
            from graspjax.outputs import write_json_atomic

            self.directory.mkdir(parents=True, exist_ok=True)
            write_json_atomic(self.manifest_path, self.manifest())

    def save(self, k: int, arrays: dict) -> None:
        """Write chunk k atomically, then record it (with its checksum) in the manifest."""
        from graspjax.outputs import savez_atomic, write_json_atomic

        self.directory.mkdir(parents=True, exist_ok=True)
        path = savez_atomic(self._chunk_path(k), **arrays)
        self.chunks[str(k)] = file_digest(path)
        write_json_atomic(self.manifest_path, self.manifest())

    def manifest(self) -> dict:
        return {"format": _FORMAT, "fingerprint": self.fingerprint, "n_chunks": self.n_chunks,
                "chunks": dict(sorted(self.chunks.items(), key=lambda kv: int(kv[0])))}

    def clear(self) -> None:
        """Remove the chunk files and the manifest (after the sweep's outputs are written)."""
        if not self.directory.exists():
            return
        self.manifest_path.unlink(missing_ok=True)
        for path in self.directory.glob("chunk_*.npz"):
            path.unlink()
        try:
            self.directory.rmdir()
        except OSError:
            pass  # other files there: leave the directory


class StopOnSignals:
    """Context manager: SIGINT/SIGTERM set a stop flag instead of ending the process.

    Call the object to poll the flag (``sweep(..., stop=flag)``); ``signum`` is the first signal
    received and ``exit_code`` the conventional 128 + signum (130, 143). A second signal raises
    ``KeyboardInterrupt`` at once. Outside the main thread (where Python cannot install signal
    handlers) it does nothing and never stops.
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self):
        self.signum: int | None = None
        self._previous: dict = {}

    def __call__(self) -> bool:
        return self.signum is not None

    @property
    def exit_code(self) -> int:
        return 128 + int(self.signum) if self.signum is not None else 0

    @property
    def name(self) -> str:
        return signal.Signals(self.signum).name if self.signum is not None else ""

    def _handle(self, signum, frame):
        if self.signum is not None:
            raise KeyboardInterrupt
        self.signum = signum

    def __enter__(self) -> "StopOnSignals":
        if threading.current_thread() is threading.main_thread():
            for s in self.SIGNALS:
                self._previous[s] = signal.signal(s, self._handle)
        return self

    def __exit__(self, *exc) -> None:
        for s, handler in self._previous.items():
            signal.signal(s, signal.SIG_DFL if handler is None else handler)
        self._previous = {}
