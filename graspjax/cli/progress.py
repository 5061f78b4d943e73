"""The physics test's progress bar on stderr (``graspjax evaluate``, ``graspjax sweep --validate``)."""

from __future__ import annotations

import sys
import time


class PhysicsProgress:
    """A one-line bar of the world-steps simulated (``progress(done, total)`` of
    :func:`graspjax.verify.physics.validate_grasps`), with the grasps and pushes it stands for,
    the elapsed time and an estimate of the time left (labelled as one: the steps still to run at
    the rate since the first report, which comes after the model build, the squeeze targets and,
    on MJX, the first chunk's compilation).

    On a terminal the line is redrawn in place; elsewhere (a log file) at most every
    ``interval`` seconds and at the end, so a long validation leaves a short log.
    """

    def __init__(self, grasps: int, engine: str, stream=None, width: int = 24, interval: float = 10.0):
        self.grasps, self.engine, self.width, self.interval = int(grasps), engine, width, interval
        self.stream = sys.stderr if stream is None else stream
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.t0 = time.perf_counter()
        self._last = -float("inf")
        self._first = None  # (time, steps) of the first report: the rate excludes the set-up before it

    def __call__(self, done: int, total: int) -> None:
        now = time.perf_counter()
        if self._first is None:
            self._first = (now, done)
        finished = done >= total
        if not (self.tty or finished or now - self._last >= self.interval):
            return
        self._last = now
        frac = done / max(total, 1)
        filled = int(round(self.width * frac))
        elapsed = now - self.t0
        t1, d1 = self._first
        rate = (done - d1) / (now - t1) if now > t1 and done > d1 else 0.0
        left = f", about {(total - done) / rate:.0f} s left (estimate)" if rate > 0 and not finished else ""
        line = (f"[{'#' * filled}{'.' * (self.width - filled)}] physics test ({self.engine}): {100 * frac:.0f} % of "
                f"{self.grasps} grasps x 6 pushes, {elapsed:.0f} s{left}")
        end = "" if (self.tty and not finished) else "\n"
        print(("\r" if self.tty else "") + line, end=end, file=self.stream, flush=True)
