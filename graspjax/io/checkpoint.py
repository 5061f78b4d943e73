"""Checkpoints of a sweep: :class:`ChunkStore` keeps every finished chunk as an atomic ``.npz``
with its SHA-256 in a manifest, keyed by a fingerprint of the sweep (configuration, starts and
:func:`build_id`), so an interrupted sweep resumes bit-identically; :class:`StopOnSignals` turns
SIGINT/SIGTERM into a stop flag, and :func:`call_stoppable` runs a step (a compilation, a chunk)
so that the flag abandons it at once: it is recomputed on resume.
"""

from __future__ import annotations

import json
import pathlib
import signal
import threading
import warnings
import weakref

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


class CheckpointNote(UserWarning):
    """Something a resumed sweep does differently from what was recorded (a chunk file deleted by
    hand is recomputed); the command line prints it as a ``note:`` line."""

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
        out, chunks, missing = {}, {}, []
        fix = (f"delete it to have that chunk recomputed (graspjax sweep --resume), or remove {self.directory} "
               "to start over")
        for name, digest in manifest["chunks"].items():
            try:
                k = int(name)
            except ValueError:
                raise CheckpointError(f"{self.manifest_path}: bad chunk entry {name!r}") from None
            if not 0 <= k < self.n_chunks or not isinstance(digest, dict):
                raise CheckpointError(f"{self.manifest_path}: bad chunk entry {name!r}")
            path = self._chunk_path(k)
            if not path.exists():  # deleted (the fix for a corrupt one): computed again
                missing.append(k)
                continue
            try:
                verify_file(path, digest, "chunk file")
            except CheckpointError as exc:
                raise CheckpointError(f"{exc}; {fix}") from None
            try:
                with np.load(path, allow_pickle=False) as z:
                    out[k] = {key: z[key] for key in z.files}
            except Exception as exc:  # noqa: BLE001 - a file that passed its checksum but does not parse
                raise CheckpointError(f"{path}: unreadable chunk file ({exc}); {fix}") from None
            chunks[name] = digest
        if missing:
            names = ", ".join(self._chunk_path(k).name for k in missing)
            warnings.warn(CheckpointNote(f"{self.directory}: {len(missing)} recorded chunk file(s) missing ({names}): "
                                         "computing them again"), stacklevel=2)
        self.chunks = chunks  # the next save records the recomputed ones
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
    received and ``exit_code`` the conventional 128 + signum (130, 143). Its ``immediate``
    attribute tells :func:`graspjax.sweep` to poll it while a chunk is in flight too and abandon
    that chunk (recomputed on resume) instead of finishing it: the first signal stops a sweep
    within a second or so, whatever it is compiling or computing. A second signal raises
    ``KeyboardInterrupt`` at once. Outside the main thread (where Python cannot install signal
    handlers) it does nothing and never stops.
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM)
    immediate = True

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


_POLL_S = 0.05  # how often call_stoppable polls the stop flag [s]
_ABANDONED: "weakref.WeakSet[threading.Thread]" = weakref.WeakSet()  # threads of abandoned steps


class Abandoned(Exception):
    """Raised by :func:`call_stoppable` when the stop flag turned true before the call finished."""


def call_stoppable(fn, stop=None):
    """``fn()``, abandoned as soon as ``stop()`` turns true.

    Without ``stop`` this is ``fn()``. With it, ``fn`` runs in a daemon thread (under the caller's
    ``jax_enable_x64``, which is thread-local) while this thread polls ``stop`` every 50 ms: a
    compilation or computation that holds XLA for minutes no longer holds the signal handlers
    back (Python runs them in the main thread only, between bytecodes). When ``stop()`` is true
    first, :class:`Abandoned` is raised and ``fn`` goes on in its thread, its result unused;
    :func:`work_in_flight` tells whether such a thread is still running (the command line then
    ends the process with ``os._exit`` once its files are written: XLA aborts the process if the
    interpreter shuts down under a running computation). An exception of ``fn`` is re-raised
    here; a ``KeyboardInterrupt`` of a second signal leaves this call at once.
    """
    if stop is None:
        return fn()
    import jax

    x64 = bool(jax.config.jax_enable_x64)
    box: dict = {}
    done = threading.Event()

    def work():
        try:
            with jax.enable_x64(x64):
                box["value"] = fn()
        except BaseException as exc:  # noqa: BLE001 - handed to the caller
            box["error"] = exc
        finally:
            done.set()

    if stop():
        raise Abandoned
    thread = threading.Thread(target=work, name="graspjax-step", daemon=True)
    thread.start()
    try:
        while not done.wait(_POLL_S):
            if stop():
                raise Abandoned
    except BaseException:  # Abandoned, or the KeyboardInterrupt of a second signal: fn runs on
        _ABANDONED.add(thread)
        raise
    if "error" in box:
        raise box["error"]
    return box["value"]


def work_in_flight() -> bool:
    """True while a step abandoned by :func:`call_stoppable` is still running in its thread."""
    return any(t.is_alive() for t in list(_ABANDONED))
