"""The output directory of ``graspjax sweep``, ``evaluate`` and ``improve``.

:func:`prepare_output_dir` creates it before anything is computed, so that an impossible
``--out`` (a path under ``/proc``, below a file) is a one-line error naming the flag, with nothing
created. :class:`OutputLock` holds an advisory lock on it (:mod:`filelock`, on
``DIR/.graspjax.lock``) for the command's life, and records who holds it in
``DIR/.graspjax.lock.json`` (pid, host, command, start time): a second command writing into the
same directory is refused at once with exit status 2, naming the process that holds it, instead
of doubling the work or being told to remove a checkpoint that is still being written. The lock
is the operating system's (``flock``): it ends with its process, however that ends (SIGKILL
included), so a stale record never blocks a later run.
"""

from __future__ import annotations

import datetime
import json
import os
import pathlib
import socket
import sys

from graspjax.cli.grasp import UsageError
from graspjax.io.files import write_json_atomic

LOCK_NAME = ".graspjax.lock"
OWNER_NAME = ".graspjax.lock.json"


def _where(flag: str, directory) -> str:
    return f"{flag} {directory}" if flag else str(directory)


def prepare_output_dir(out, flag: str = "--out") -> pathlib.Path:
    """Create the directory ``out`` (and missing parents); :class:`UsageError` naming ``flag``
    when it cannot be: an empty path, a file in the way, a file system that refuses it. Parents
    created for a directory that then fails are removed again."""
    if str(out) == "":
        raise UsageError(f"{flag} '': expected a directory path")
    out = pathlib.Path(out)
    if out.exists():
        if not out.is_dir():
            raise UsageError(f"{_where(flag, out)}: exists and is not a directory")
        return out
    missing = []
    for parent in (out, *out.parents):
        if parent.exists():
            if not parent.is_dir():
                raise UsageError(f"{_where(flag, out)}: {parent} is a file, not a directory")
            break
        missing.append(parent)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        for d in missing:  # deepest first: leave nothing half-made behind
            try:
                d.rmdir()
            except OSError:
                pass
        raise UsageError(f"{_where(flag, out)}: cannot create the directory ({exc.strerror or exc})") from None
    return out


def _describe(owner: dict | None) -> str:
    if not isinstance(owner, dict) or not isinstance(owner.get("pid"), int):
        return "another graspjax process (no readable record of which)"
    host = owner.get("host")
    where = "" if not host or host == socket.gethostname() else f" on {host}"
    started = f", started {owner['started']}" if owner.get("started") else ""
    return f"graspjax {owner.get('command', 'sweep')} (process {owner['pid']}{where}{started})"


class OutputLock:
    """Context manager: the advisory lock of a command's output directory (see the module).

    Args:
      directory: an existing directory (:func:`prepare_output_dir`).
      command: what holds it ("sweep", "evaluate", "improve"), for the other command's message.
      flag: how the command line named the directory ("--out", "--resume", "" for a positional).
    """

    def __init__(self, directory, command: str = "sweep", flag: str = "--out"):
        self.directory = pathlib.Path(directory)
        self.command, self.flag = command, flag
        self._lock = None

    @property
    def owner_path(self) -> pathlib.Path:
        return self.directory / OWNER_NAME

    def holder(self) -> dict | None:
        """The recorded holder (pid, host, command, started), or None."""
        try:
            owner = json.loads(self.owner_path.read_text())
        except (OSError, ValueError):
            return None
        return owner if isinstance(owner, dict) else None

    def __enter__(self) -> "OutputLock":
        import filelock

        lock = filelock.FileLock(str(self.directory / LOCK_NAME), timeout=0)
        try:
            lock.acquire()
        except filelock.Timeout:
            owner = self.holder()
            pid = owner.get("pid") if isinstance(owner, dict) else None
            advice = "wait for it to end"
            if isinstance(owner, dict) and owner.get("command", "sweep") == "sweep":
                advice += (f", or stop it ({f'kill {pid}' if isinstance(pid, int) else 'Ctrl-C'}: it saves its chunks) and "
                           f"continue it with graspjax sweep --resume {self.directory}")
            raise UsageError(f"{_where(self.flag, self.directory)}: in use by {_describe(owner)}; {advice}; "
                             "or write elsewhere (--out)" if self.command == "sweep" else
                             f"{_where(self.flag, self.directory)}: in use by {_describe(owner)}; {advice}") from None
        except OSError as exc:
            raise UsageError(f"{_where(self.flag, self.directory)}: cannot write into it ({exc.strerror or exc})") from None
        self._lock = lock
        try:
            write_json_atomic(self.owner_path, {
                "pid": os.getpid(), "host": socket.gethostname(), "command": self.command,
                "argv": sys.argv, "started": datetime.datetime.now().astimezone().isoformat(timespec="seconds")})
        except OSError as exc:
            self._release()
            raise UsageError(f"{_where(self.flag, self.directory)}: cannot write into it ({exc.strerror or exc})") from None
        return self

    def _release(self) -> None:
        if self._lock is not None:
            self._lock.release()
            self._lock = None

    def __exit__(self, *exc) -> None:
        try:
            owner = self.holder()
            if isinstance(owner, dict) and owner.get("pid") == os.getpid():
                self.owner_path.unlink(missing_ok=True)
        except OSError:
            pass
        finally:
            self._release()
