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
    construction counts items finished earlier, e.g. by a resumed run). ``detail``: text shown after the
    line until the first ``update`` (see ``detail``).
    """

    def __init__(self, total: int, done: int = 0, label: str = "walks", stream: TextIO | None = None, width: int = 30,
                 detail: str = ""):
        stream = sys.stderr if stream is None else stream  # resolved now: sys.stderr may have been replaced
        self.total, self.done, self.label, self.stream, self.width = total, done, label, stream, width
        self._start_done = done
        self._t0 = time.perf_counter()
        self._tty = stream.isatty()
        self._detail, self._detail_t = detail, float("-inf")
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
        self._detail = ""
        self._draw()

    def detail(self, text: str, every_s: float | None = None) -> None:
        """Redraw the line with ``text`` after it (what the current batch has done so far), at most once per
        ``every_s`` seconds (default 2 s on a terminal, 15 s in a log, so logs stay short); the next
        ``update`` clears it."""
        every_s = (2.0 if self._tty else 15.0) if every_s is None else every_s
        now = time.perf_counter()
        if now - self._detail_t < every_s:
            return
        self._detail, self._detail_t = text, now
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
        ) + (f"  ({self._detail})" if self._detail else "")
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
