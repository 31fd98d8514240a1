"""Host-side progress listeners of the walking loop: ``RunConfig.report_progress`` makes a compiled walk
call ``report(chunks_done, n_chunks)`` after each chunk of steps (a ``jax.debug.callback``), which
passes it to the listeners registered with ``reporting``."""
from __future__ import annotations

import contextlib
from typing import Callable

_LISTENERS: list[Callable[[int, int], None]] = []


@contextlib.contextmanager
def reporting(listener: Callable[[int, int], None]):
    """Within the block, walks run with ``RunConfig.report_progress`` call ``listener(chunks_done, n_chunks)``
    on the host after each chunk of steps (once per chunk for a whole batch, or per device when the
    batch is split over several)."""
    _LISTENERS.append(listener)
    try:
        yield
    finally:
        _LISTENERS.remove(listener)


def report(done, total) -> None:
    for listener in list(_LISTENERS):
        listener(int(done), int(total))
