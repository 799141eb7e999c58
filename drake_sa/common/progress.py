"""A one-line progress report for long runs: a bar, elapsed time and an ETA.

On a terminal the line is rewritten in place; in a log (not a TTY) a line is printed at each
tenth of the way, so a file or CI log gets ten lines, not thousands.
"""

from __future__ import annotations

import sys
import time
import typing


def clock(seconds: float) -> str:
    """mm:ss, or h:mm:ss from an hour on."""
    minutes, s = divmod(int(round(seconds)), 60)
    hours, m = divmod(minutes, 60)
    return f"{hours}:{m:02d}:{s:02d}" if hours else f"{m:02d}:{s:02d}"


class ProgressLine:
    """Progress of ``total`` units of work, reported as ``label [####....] what, elapsed, ETA``.

    ``describe(done, elapsed)`` says what was done (default ``done/total``); ``min_interval``
    [s] throttles the rewrites on a terminal; ``delay`` [s] holds the first report back, so that
    short runs print nothing.
    """

    def __init__(self, label: str, total: float, stream: typing.TextIO | None = None,
                 describe: typing.Callable[[float, float], str] | None = None, width: int = 30,
                 min_interval: float = 0.5, delay: float = 0.0):
        self.label, self.total, self.width = label, float(total), width
        self.stream = sys.stderr if stream is None else stream
        self.describe = describe or (lambda done, _: f"{done:g}/{self.total:g}")
        self.min_interval, self.delay = min_interval, delay
        self.start = time.perf_counter()
        self._tty = self.stream.isatty()
        self._last_print = -float("inf")
        self._last_tenth = -1
        self._shown = False

    def update(self, done: float) -> None:
        now = time.perf_counter()
        elapsed = now - self.start
        finished = done >= self.total
        if elapsed < self.delay and not (finished and self._shown):
            return
        fraction = min(max(done / self.total, 0.0), 1.0) if self.total > 0 else 1.0
        if self._tty:
            if not finished and now - self._last_print < self.min_interval:
                return
        else:
            tenth = int(10 * fraction)
            if tenth == self._last_tenth:
                return
            self._last_tenth = tenth
        self._last_print, self._shown = now, True
        eta = elapsed / fraction * (1.0 - fraction) if fraction > 0 else float("nan")
        filled = round(self.width * fraction)
        line = (f"{self.label} [{'#' * filled}{'.' * (self.width - filled)}] "
                f"{self.describe(done, elapsed)}, {clock(elapsed)} elapsed"
                + (f", ETA {clock(eta)}" if eta == eta else ""))
        if self._tty:
            print(f"\r{line}", end="\n" if finished else "", file=self.stream, flush=True)
        else:
            print(line, file=self.stream, flush=True)

    def close(self) -> None:
        """Ends a line left open on a terminal (a run stopped before the end)."""
        if self._tty and self._shown and self._last_tenth < 10:
            print(file=self.stream, flush=True)


__all__ = ["ProgressLine", "clock"]
