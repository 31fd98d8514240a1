"""On-disk layout of a sweep: atomic chunk files and the manifest.

``DIR/manifest.json`` describes the sweep (spec, spec hash, chunk size,
metadata) and lists the completed chunks; ``DIR/results/chunk-NNNNNN.parquet``
holds one chunk's rows. Every file is written to a temporary name starting
with ``.`` in the same folder, fsynced, then ``os.replace``d (atomic on POSIX)
and the folder fsynced, so a kill at any moment leaves either the old or the
new complete file. A chunk counts as done only once the manifest lists it;
a chunk file without a manifest entry (killed between the two writes) is
recomputed and replaced on resume. Readers (pyarrow datasets) skip names
starting with ``.``, so leftover temporaries never show up as rows.
"""
from __future__ import annotations

import glob
import json
import os
from typing import Callable

import pyarrow as pa
import pyarrow.parquet as pq

MANIFEST = "manifest.json"
RESULTS = "results"
FORMAT = 1
METADATA_KEY = b"afcjax.sweep"


def chunk_path(out_dir: str, chunk: int) -> str:
    return os.path.join(out_dir, RESULTS, f"chunk-{chunk:06d}.parquet")


def atomic_write(path: str, write: Callable[[str], None]) -> None:
    """Call ``write(tmp)`` for a temporary file next to ``path``, fsync it, then rename it to ``path``."""
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    tmp = os.path.join(folder, f".{os.path.basename(path)}.tmp-{os.getpid()}")
    try:
        write(tmp)
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    dir_fd = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(dir_fd)
    finally:
        os.close(dir_fd)


def write_manifest(out_dir: str, manifest: dict) -> None:
    def write(tmp: str) -> None:
        with open(tmp, "w") as f:
            json.dump(manifest, f, indent=1, sort_keys=True)

    atomic_write(os.path.join(out_dir, MANIFEST), write)


def read_manifest(out_dir: str) -> dict | None:
    """The manifest of the sweep in ``out_dir``, or None if there is none."""
    path = os.path.join(out_dir, MANIFEST)
    if not os.path.exists(path):
        return None
    with open(path) as f:
        return json.load(f)


def write_chunk(out_dir: str, chunk: int, table: pa.Table) -> None:
    atomic_write(chunk_path(out_dir, chunk), lambda tmp: pq.write_table(table, tmp))


LOCK = ".lock"  # DIR/.lock holds the pid of the process running the sweep


def acquire_lock(out_dir: str) -> int | None:
    """Take ``DIR/.lock`` for this process: None when taken, else the pid of the live process holding it. A lock
    whose process is gone (killed) is stale and taken over."""
    path = os.path.join(out_dir, LOCK)
    for _ in range(2):
        try:
            fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            try:
                with open(path) as fh:
                    holder = int(fh.read().strip() or 0)
            except (OSError, ValueError):
                holder = 0
            if holder > 0 and holder != os.getpid() and _alive(holder):
                return holder
            os.unlink(path)  # stale: its writer died
            continue
        with os.fdopen(fd, "w") as fh:
            fh.write(str(os.getpid()))
        return None
    raise OSError(f"could not take the lock {path!r}")


def release_lock(out_dir: str) -> None:
    try:
        os.unlink(os.path.join(out_dir, LOCK))
    except FileNotFoundError:
        pass


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, another user's
        return True
    return True


def chunk_files(out_dir: str) -> list[str]:
    """The chunk files present in ``DIR/results`` (listed in a manifest or not), sorted."""
    return sorted(glob.glob(os.path.join(out_dir, RESULTS, "chunk-*.parquet")))


def remove_temporaries(out_dir: str) -> None:
    """Delete temporaries left by a killed writer (only ``.``-prefixed ``.tmp-`` names)."""
    for folder in (out_dir, os.path.join(out_dir, RESULTS)):
        for path in glob.glob(os.path.join(folder, ".*.tmp-*")):
            os.unlink(path)


def read_results(out_dir: str) -> pa.Table:
    """Every completed chunk's rows as one table, sorted by ``walk_index``."""
    manifest = read_manifest(out_dir)
    if manifest is None:
        raise FileNotFoundError(f"no sweep manifest in {out_dir!r}")
    tables = [pq.read_table(chunk_path(out_dir, c)) for c in sorted(manifest["completed"])]
    if not tables:
        raise FileNotFoundError(f"sweep in {out_dir!r} has no completed chunk yet")
    table = pa.concat_tables(tables)
    return table.sort_by("walk_index")
