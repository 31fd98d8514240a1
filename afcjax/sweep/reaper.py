"""A sweep's own Ray instance dies with the sweep process, however it ends (Linux).

``ray.init()`` without an address starts a Ray instance on this machine whose head processes (GCS, raylet,
monitors) are children of the sweep process and die with it, but the agents that the raylet starts (the
dashboard and runtime-env agents) outlived a ``kill -9`` of the sweep. ``watch``, called right after
``ray.init``, starts a reaper: a small process in a session of its own (so that Ctrl-C, which the terminal
sends to the sweep's process group, does not reach it) that

- knows the processes the sweep process started during ``ray.init`` and, polling ``/proc`` every
  ``POLL_S``, every descendant of theirs (agents, workers), each with its start time;
- waits on a pipe from the sweep process: when the pipe closes (``stop`` after ``ray.shutdown()``, or the
  sweep process died, even by ``kill -9``), it kills (SIGKILL) those of them still running, each checked
  by its start time (a reused pid is never hit), and exits.

Only those processes: not the sweep process, not its other children, nothing of a cluster joined with
``--address``. Elsewhere than Linux there is no reaper. Standard library only, no import of afcjax: the
reaper runs this file as a script.
"""
from __future__ import annotations

import contextlib
import os
import select
import signal
import subprocess
import sys

POLL_S = 0.5  # s between two looks for new descendants
STOP_S = 30.0  # s ``stop`` waits for the reaper to finish


def processes() -> dict[int, tuple[int, int]]:
    """Every live process (zombies aside): pid -> (parent pid, start time in clock ticks since boot)."""
    table = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
        except (OSError, IndexError):
            continue
        if fields[0] not in ("Z", "X"):
            table[int(entry)] = (int(fields[1]), int(fields[19]))
    return table


def descendants(roots: set[int], table: dict[int, tuple[int, int]]) -> set[int]:
    """``roots`` and every descendant of theirs in ``table``."""
    found, new = set(), set(roots)
    while new:
        found |= new
        new = {pid for pid, (parent, _) in table.items() if parent in new} - found
    return found


def children() -> set[int]:
    """This process's live children (before ``ray.init``, for ``watch``)."""
    return {pid for pid, (parent, _) in processes().items() if parent == os.getpid()}


def watch(before: set[int]) -> subprocess.Popen | None:
    """Start the reaper of the processes this process started since ``before`` (its children then, ``children``)
    and of their descendants; None where there is no ``/proc`` (not Linux)."""
    if not sys.platform.startswith("linux"):
        return None
    table = processes()
    started = {pid for pid, (parent, _) in table.items() if parent == os.getpid()} - before
    tracked = [f"{pid}:{table[pid][1]}" for pid in sorted(descendants(started, table)) if pid in table]
    return subprocess.Popen([sys.executable, "-I", os.path.abspath(__file__), *tracked], stdin=subprocess.PIPE,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)


def stop(reaper: subprocess.Popen | None) -> None:
    """Close the reaper's pipe (it kills what is left of the Ray instance) and wait for it."""
    if reaper is None:
        return
    reaper.stdin.close()
    with contextlib.suppress(subprocess.TimeoutExpired):
        reaper.wait(timeout=STOP_S)


def _reap(tracked: dict[int, int]) -> None:
    """The reaper: follow ``tracked`` (pid -> start time) and their new descendants until stdin closes, then kill
    those still running."""
    pipe = sys.stdin.fileno()
    while True:
        ready, _, _ = select.select([pipe], [], [], POLL_S)
        if ready and not os.read(pipe, 4096):
            break  # the sweep process closed the pipe or died
        table = processes()
        alive = {pid for pid, start in tracked.items() if table.get(pid, (0, None))[1] == start}
        for pid in descendants(alive, table) - alive:
            tracked.setdefault(pid, table[pid][1])
    table = processes()
    for pid, start in tracked.items():
        if pid != os.getpid() and table.get(pid, (0, None))[1] == start:
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)


if __name__ == "__main__":
    _reap({int(pid): int(start) for pid, start in (arg.split(":") for arg in sys.argv[1:])})
