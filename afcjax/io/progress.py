"""A plain-text progress line for long batch runs (no dependencies).

On a terminal the line is redrawn in place (``\\r``); otherwise one line is
printed per update, so logs stay readable.
"""
from __future__ import annotations

import sys
import time
from typing import TextIO


def _clock(seconds: float) -> str:
    seconds = int(round(seconds))
    return f"{seconds // 3600:d}:{seconds // 60 % 60:02d}:{seconds % 60:02d}"


class Progress:
    """Counts finished items out of ``total``; ``update(n)`` after each batch, ``close()`` at the end.

    Rates and the ETA use only the items done in this session (``done`` at
    construction counts items finished earlier, e.g. by a resumed run).
    """

    def __init__(self, total: int, done: int = 0, label: str = "walks", stream: TextIO | None = None, width: int = 30):
        stream = sys.stderr if stream is None else stream  # resolved now: sys.stderr may have been replaced
        self.total, self.done, self.label, self.stream, self.width = total, done, label, stream, width
        self._start_done = done
        self._t0 = time.perf_counter()
        self._tty = stream.isatty()
        self._draw()

    @property
    def elapsed(self) -> float:
        return time.perf_counter() - self._t0

    @property
    def rate(self) -> float:
        """Items per second finished in this session."""
        return (self.done - self._start_done) / max(self.elapsed, 1e-9)

    def update(self, n: int) -> None:
        self.done += n
        self._draw()

    def close(self) -> None:
        if self._tty:
            self.stream.write("\n")
            self.stream.flush()

    def _draw(self) -> None:
        frac = self.done / self.total if self.total else 1.0
        bar = "#" * int(round(frac * self.width))
        rate = self.rate
        eta = _clock((self.total - self.done) / rate) if rate > 0 else "?"
        line = (
            f"[{bar:<{self.width}}] {self.done}/{self.total} {self.label} {frac:6.1%}  "
            f"{rate:.2f} {self.label}/s  elapsed {_clock(self.elapsed)}  ETA {eta}"
        )
        self.stream.write(("\r" + line) if self._tty else line + "\n")
        self.stream.flush()


class ChunkProgress:
    """A ``progress`` callback for ``simulate`` / ``simulate_batch``: a ``Progress`` bar over the walk
    loop's chunks of steps (walks that have ended skip theirs quickly), redrawn at most ``updates`` times."""

    def __init__(self, label: str = "chunks of steps", stream: TextIO | None = None, updates: int = 10):
        stream = sys.stderr if stream is None else stream  # resolved now: sys.stderr may have been replaced
        self.label, self.stream, self.updates, self.bar = label, stream, updates, None
        stream.write(f"{label}: compiling (the first call of a new shape or setting), then simulating\n")
        stream.flush()

    def __call__(self, done: int, total: int) -> None:
        if self.bar is not None and done <= self.bar.done:  # a batch split over devices reports once per device
            return
        if self.bar is None:
            self.bar = Progress(total, label=self.label, stream=self.stream)
        if done * self.updates // total > self.bar.done * self.updates // total or done >= total:
            self.bar.update(done - self.bar.done)
        if done >= total:
            self.bar.close()
