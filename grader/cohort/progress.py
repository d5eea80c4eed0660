"""A one-line progress bar for a batch on a terminal: submissions done, failures, time left.

Drawn on stderr, and only when stderr is a terminal (a log file or CI gets nothing), so that
stdout keeps the reports or the JSON. "Failures" are submissions the grader could not grade as
handed in (unreadable, unknown notebook, the grader's own problem), not students who lost points.
"""

from __future__ import annotations

import sys
import time


def _clock(seconds: float) -> str:
    seconds = int(round(seconds))
    h, rest = divmod(seconds, 3600)
    m, s = divmod(rest, 60)
    return f"{h}h{m:02d}m" if h else f"{m}m{s:02d}s" if m else f"{s}s"


class Progress:
    WIDTH = 24

    def __init__(self, total: int, stream=None, enabled: bool | None = None):
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = self.stream.isatty() if enabled is None else enabled
        self.total, self.done, self.failures = total, 0, 0
        self.start = time.monotonic()
        self._shown = False

    def line(self) -> str:
        frac = self.done / self.total if self.total else 1.0
        bar = "#" * int(frac * self.WIDTH)
        text = f"[{bar:<{self.WIDTH}}] {self.done}/{self.total} submissions, {self.failures} failed"
        if 0 < self.done < self.total:
            elapsed = time.monotonic() - self.start
            text += f", about {_clock(elapsed / self.done * (self.total - self.done))} left"
        return text

    def advance(self, failed: bool) -> None:
        self.done += 1
        self.failures += bool(failed)
        self.draw()

    def draw(self) -> None:
        if self.enabled:
            self.stream.write("\r\033[K" + self.line())
            self.stream.flush()
            self._shown = True

    def clear(self) -> None:
        """Before other output, so that it does not land on the bar's line."""
        if self.enabled and self._shown:
            self.stream.write("\r\033[K")
            self.stream.flush()

    def close(self) -> None:
        if self.enabled and self._shown:
            self.stream.write("\n")
            self.stream.flush()
