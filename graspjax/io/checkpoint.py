"""Checkpoints of a sweep: :class:`ChunkStore` keeps every finished chunk as an atomic ``.npz``
with its SHA-256 in a manifest, keyed by a fingerprint of the sweep (configuration, starts and
:func:`build_id`), so an interrupted sweep resumes bit-identically; :class:`StopOnSignals` turns
SIGINT/SIGTERM into a stop after the chunk in flight.
"""

from __future__ import annotations

import json
import pathlib
import signal
import threading

import numpy as np

from graspjax._version import __version__
from graspjax.io.files import (
    CheckpointError,
    file_digest,
    savez_atomic,
    verify_file,
    write_json_atomic,
)
from graspjax.io.trace_cache import source_digest

MANIFEST = "manifest.json"

_FORMAT = 1


def build_id() -> dict:
    """The programs' build: ``{"graspjax": version, "source_sha256": digest of its .py files
    (taken at import), "jax": version, "jaxlib": version}``."""
    import jax
    import jaxlib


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
            self.directory.mkdir(parents=True, exist_ok=True)
            write_json_atomic(self.manifest_path, self.manifest())

    def save(self, k: int, arrays: dict) -> None:
        """Write chunk k atomically, then record it (with its checksum) in the manifest."""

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
