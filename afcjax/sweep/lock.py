"""The lock of a sweep folder on a local (POSIX) filesystem: ``DIR/.lock`` names the one process writing it.

The lock file holds its holder's record, JSON ``{"host", "pid", "start", "since"}`` (``start``: the
process's start time in clock ticks since boot, Linux; None elsewhere). It can have one holder only:

- taking: the record is written whole to a temporary beside the lock and fsynced, then ``os.link``\\ ed to
  the lock's name, which fails when the name exists; so the lock appears complete or not at all, and
  of several simultaneous takers exactly one link succeeds (filesystems without hard links: an
  ``O_EXCL`` create, then the record; a reader never counts an unreadable lock as stale, so the gap
  cannot let a second taker in, though a taker killed in it leaves a lock to delete by hand);
- stale: only a lock whose holder is gone (no live process of that pid on this host, or a live one
  that started at another time: the pid was reused) is taken over; a lock of another host cannot be
  checked and never is; an unreadable one is reported, never taken over;
- taking over: whoever breaks a stale lock opens it, holds ``flock`` on that very file, judges the
  record it reads there (the name may already be another taker's fresh lock) and unlinks the name only
  if it still is that file; a taker that comes second finds another file (or none) and tries again,
  so two takers can never both remove a lock and both link their own.

The holder's lock is never rewritten, only unlinked (``release``, by its holder). Standard library
only, no import of afcjax (and so of JAX): the lock test runs this file in 16 processes at once.
"""
from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import os
import socket
import sys
import time

ATTEMPTS = 20  # tries to take the lock: each one that fails finds a holder, or a stale lock it removes
NO_LINKS = {errno.EPERM, errno.ENOTSUP, errno.EOPNOTSUPP}  # os.link's errors where a filesystem has no hard links


def take(path: str) -> str | None:
    """Take the lock at ``path`` for this process: None when taken (or already this process's), else who holds
    it (``holder``). OSError when it cannot be written (a full disk, no permission)."""
    record = json.dumps({"host": socket.gethostname(), "pid": os.getpid(), "start": _start_time(os.getpid()),
                         "since": time.strftime("%Y-%m-%d %H:%M:%S %Z")}).encode()
    for _ in range(ATTEMPTS):
        if _link(path, record):
            return None
        try:
            text = _read(path)
        except FileNotFoundError:
            continue  # released meanwhile
        who = _describe(text, path)
        if who is not None:
            return who
        if not _is_mine(text):
            _break(path)
    raise OSError(f"could not take the lock {path!r} in {ATTEMPTS} attempts")


def holder(path: str) -> str | None:
    """Who holds the lock at ``path``: "pid N" (a live process of this host), "pid N on host H since T" (another
    host's, which cannot be checked), a sentence for an unreadable lock; None when there is none, when it
    is stale or when it is this process's."""
    try:
        return _describe(_read(path), path)
    except FileNotFoundError:
        return None


def release(path: str) -> None:
    """Remove the lock at ``path`` if this process holds it (a lock taken over from this process stays)."""
    with contextlib.suppress(FileNotFoundError):
        if _is_mine(_read(path)):
            os.unlink(path)


def _describe(text: str, path: str) -> str | None:
    """``holder`` for a lock's text."""
    record = _record(text)
    if record is None:
        return f"an unreadable lock {text[:40]!r}: delete {path!r} if no sweep runs there"
    if record["host"] != socket.gethostname():
        return f"pid {record['pid']} on host {record['host']} since {record.get('since', '?')}"
    return None if _is_mine(text) or _is_stale(record) else f"pid {record['pid']}"


def _link(path: str, record: bytes) -> bool:
    """Publish ``record`` at ``path`` if nothing is there: written and fsynced under a temporary name, then
    hard-linked (atomic, fails if ``path`` exists); False when ``path`` exists or the temporary was removed
    meanwhile (by a sweep cleaning its folder's temporaries: the caller tries again)."""
    folder, name = os.path.split(path)
    tmp = os.path.join(folder, f".{name.lstrip('.')}.tmp-{os.getpid()}")
    try:
        with open(tmp, "wb") as f:
            f.write(record)
            f.flush()
            os.fsync(f.fileno())
        os.link(tmp, path)
        return True
    except (FileExistsError, FileNotFoundError):
        return False
    except OSError as exc:
        if exc.errno not in NO_LINKS:
            raise
        return _create(path, record)
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)


def _create(path: str, record: bytes) -> bool:
    """``_link`` where the filesystem has no hard links: an ``O_EXCL`` create, then the record."""
    try:
        fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
    except FileExistsError:
        return False
    with os.fdopen(fd, "wb") as f:
        f.write(record)
        f.flush()
        os.fsync(f.fileno())
    return True


def _break(path: str) -> None:
    """Remove the lock at ``path`` if it is stale: judged on the file opened (which may already be another taker's
    fresh lock, linked since the caller read a stale one), and unlinked only while its name still is that file."""
    try:
        fd = os.open(path, os.O_RDWR)  # for writing: NFS's flock (a POSIX lock) needs it for an exclusive lock
    except FileNotFoundError:
        return
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)  # breakers of this file, one at a time
        with os.fdopen(os.dup(fd), "rb") as f:
            record = _record(f.read().decode(errors="replace"))
        if record is None or record["host"] != socket.gethostname() or not _is_stale(record):
            return
        mine = os.fstat(fd)
        with contextlib.suppress(FileNotFoundError):
            now = os.stat(path)
            if (now.st_dev, now.st_ino) == (mine.st_dev, mine.st_ino):  # still that file (a lock is never rewritten)
                os.unlink(path)
    finally:
        os.close(fd)


def _read(path: str) -> str:
    with open(path, "rb") as f:
        return f.read().decode(errors="replace")


def _record(text: str) -> dict | None:
    """The holder's record in a lock's text (a bare pid: a lock of an earlier afcjax), or None if unreadable."""
    try:
        record = json.loads(text)
    except ValueError:
        return None
    if isinstance(record, int) and not isinstance(record, bool):
        record = {"host": socket.gethostname(), "pid": record}
    if not (isinstance(record, dict) and isinstance(record.get("host"), str) and isinstance(record.get("pid"), int)):
        return None
    return record


def _is_mine(text: str) -> bool:
    record = _record(text)
    return record is not None and (record["host"], record["pid"]) == (socket.gethostname(), os.getpid())


def _is_stale(record: dict) -> bool:
    """Whether a holder's record (of this host) names a process that is gone: no live process of that pid, or a
    live one that started at another time than the holder (the pid was reused)."""
    pid = record["pid"]
    if not sys.platform.startswith("linux"):
        return not is_alive(pid)
    start = _start_time(pid)
    return start is None or (record.get("start") is not None and start != record["start"])


def _start_time(pid: int) -> int | None:
    """Start time of the live process ``pid`` (clock ticks since boot, Linux /proc; None: gone, a zombie, or not
    Linux)."""
    if not sys.platform.startswith("linux") or pid <= 0:
        return None
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return None
    return None if fields[0] in ("Z", "X") else int(fields[19])


def is_alive(pid: int) -> bool:
    """Whether a process ``pid`` exists (any user's)."""
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True
