"""The ``graspjax`` command line (:func:`main`): one module per group of commands."""

import os
import sys

from graspjax.cli import app
from graspjax.io.checkpoint import work_in_flight


def main(argv: list[str] | None = None) -> int:
    """Run the command line on ``argv`` (default ``sys.argv[1:]``) and return its exit status.

    As the program itself (``argv`` None: the ``graspjax`` script, ``python -m graspjax``), a
    command stopped by a signal while a compilation or chunk was still running in its worker
    thread (abandoned, see :func:`graspjax.io.checkpoint.call_stoppable`) ends the process with
    ``os._exit`` once its files are written and its output flushed: letting the interpreter shut
    down under a running XLA computation aborts the process instead. Called with a list (tests,
    scripts), it always returns.
    """
    code = app.main(argv)
    if argv is None and work_in_flight():
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):
                pass
        os._exit(code)
    return code


__all__ = ["main"]
