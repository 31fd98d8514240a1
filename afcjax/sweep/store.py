"""On-disk layout of a sweep: atomic chunk files and the manifest.

``DIR/manifest.json`` describes the sweep (spec, spec hash, chunk size,
metadata) and lists the completed chunks; ``DIR/results/chunk-NNNNNN.parquet``
holds one chunk's rows. ``DIR`` is a local path or a filesystem URI
(``afcjax.sweep.folder``). Every file is replaced whole: locally it is written
to a temporary name starting with ``.`` in the same folder, fsynced, then
``os.replace``d (atomic on POSIX) and the folder fsynced; on an object store it
is one PUT. So a kill at any moment leaves either the old or the new complete
file. One process writes a sweep (the lock ``DIR/.lock``; with ``--engine ray``
the driver, not the workers). A chunk counts as done only once the manifest lists it;
a chunk file without a manifest entry (killed between the two writes) is
recomputed and replaced on resume. Readers (pyarrow datasets) skip names
starting with ``.``, so leftover temporaries never show up as rows; any other
file under ``results/``, at any depth, is a stray (``stray_files``): a plain
Parquet reader would read it as rows, so ``verify`` reports it and a run refuses
the folder until it is moved (``--repair`` deletes stray chunk-file copies). The manifest
records each chunk file's SHA-256 (``checksums``): a damaged, truncated or
swapped chunk is never read (``read_results`` raises ``DamagedSweep``) and is
recomputed on resume (``damaged_chunks``).
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import re
import socket
import time
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from afcjax.sweep import lock
from afcjax.sweep.folder import folder
from afcjax.sweep.identity import file_sha256, spec_hash
from afcjax.validation import ParameterError

MANIFEST = "manifest.json"
RESULTS = "results"
FORMAT = 2  # 2: spec_hash over the spec in its own key order; 1 (earlier): over its sorted keys
METADATA_KEY = b"afcjax.sweep"


class DamagedSweep(ParameterError):
    """A sweep folder's manifest or a chunk file is damaged (the message names it and the remedy)."""


def _chunk_name(chunk: int) -> str:
    return f"{RESULTS}/chunk-{chunk:06d}.parquet"


def chunk_path(out_dir: str, chunk: int) -> str:
    """Where chunk ``chunk``'s file is (a path, or a URI for a URI ``out_dir``)."""
    return folder(out_dir).where(_chunk_name(chunk))


def write_manifest(out_dir: str, manifest: dict) -> None:
    # key order kept: the stored spec's axis order is its walk order
    folder(out_dir).write(MANIFEST, json.dumps(manifest, indent=1).encode())


def read_manifest(out_dir: str) -> dict | None:
    """The manifest of the sweep in ``out_dir``, or None if there is none; ``DamagedSweep`` if unreadable."""
    where = folder(out_dir)
    path = where.where(MANIFEST)
    if not where.exists(MANIFEST):
        return None
    try:
        manifest = json.loads(where.read(MANIFEST))
        _check_manifest(manifest)
    except (OSError, ValueError) as exc:
        raise DamagedSweep(f"{path!r} is damaged ({exc}); its chunks cannot be trusted without it: remove "
                           f"{out_dir!r} (or move it away) and run the sweep again") from None
    return manifest


def _check_manifest(manifest: Any) -> None:
    """ValueError unless ``manifest`` is a sweep manifest whose completed chunks are chunks of its plan, once each."""
    if not isinstance(manifest, dict) or not isinstance(manifest.get("completed"), list) or not isinstance(
            manifest.get("metadata"), dict):
        raise ValueError("not a sweep manifest")
    n, completed = manifest["metadata"].get("n_chunks"), manifest["completed"]
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"metadata.n_chunks is {n!r}, not a count of chunks")
    outside = [c for c in completed if isinstance(c, bool) or not isinstance(c, int) or not 0 <= c < n]
    if outside:
        raise ValueError(f"it lists completed chunk(s) {outside[:5]} outside its plan's chunks 0..{n - 1}")
    if len(set(completed)) != len(completed):
        raise ValueError(f"it lists completed chunk(s) {sorted({c for c in completed if completed.count(c) > 1})} "
                         "more than once")


def stored_spec_intact(manifest: dict) -> bool:
    """Whether the spec the manifest stores is the one its ``spec_hash`` was computed from (sorted keys for
    format 1)."""
    return spec_hash(manifest.get("spec"), ordered=manifest.get("format", 1) >= 2) == manifest.get("spec_hash")


def file_changes(manifest: dict) -> tuple[list[str], list[str]]:
    """(changed, missing): the files the spec names (the manifest's ``files``, each path's SHA-256 when the sweep
    began) whose bytes differ now, and those not found at their recorded path."""
    changed, missing = [], []
    for then in manifest.get("files", {}).values():
        now = file_sha256(then["path"])
        if now != then["sha256"]:
            (missing if now is None else changed).append(then["path"])
    return changed, missing


def chunk_digest(out_dir: str, chunk: int) -> str:
    """SHA-256 (hex) of chunk ``chunk``'s file."""
    return hashlib.sha256(folder(out_dir).read(_chunk_name(chunk))).hexdigest()


def damaged_chunks(out_dir: str, manifest: dict) -> list[int]:
    """Completed chunks whose file is missing or whose bytes differ from the manifest's checksum (manifests
    written before checksums: whose file is not a readable Parquet file)."""
    where, sums = folder(out_dir), manifest.get("checksums")
    bad = []
    for c in manifest["completed"]:
        if not where.exists(_chunk_name(c)):
            bad.append(c)
        elif sums is not None:
            if sums.get(str(c)) != chunk_digest(out_dir, c):
                bad.append(c)
        else:
            try:
                pq.read_metadata(pa.BufferReader(where.read(_chunk_name(c))))
            except Exception:  # noqa: BLE001 - any parse failure means the file is damaged
                bad.append(c)
    return bad


def write_chunk(out_dir: str, chunk: int, table: pa.Table) -> str:
    """Write one chunk atomically (whole); returns its SHA-256 for the manifest."""
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink)
    data = sink.getvalue().to_pybytes()
    folder(out_dir).write(_chunk_name(chunk), data)
    return hashlib.sha256(data).hexdigest()


def _read_chunk(out_dir: str, chunk: int, columns: list[str] | None = None) -> pa.Table:
    return pq.read_table(pa.BufferReader(folder(out_dir).read(_chunk_name(chunk))), columns=columns)


LOCK = ".lock"  # DIR/.lock names the process running the sweep: host, pid and start (afcjax.sweep.lock)


def acquire_lock(out_dir: str) -> str | None:
    """Take ``DIR/.lock`` for this process: None when taken, else who holds it (``lock_holder``). A local folder's
    lock has one holder at most (``afcjax.sweep.lock``: written whole, then linked; a stale one, whose process
    is gone, is taken over). On a URI it is an object written, left to settle and read back
    (``RemoteFolder.create``), taken over only when its process ran on this host and is gone (another host's
    cannot be checked: delete the lock once that sweep is gone)."""
    where = folder(out_dir)
    if where.local:
        return lock.take(where.where(LOCK))
    mine = json.dumps({"host": socket.gethostname(), "pid": os.getpid(),
                       "since": time.strftime("%Y-%m-%d %H:%M:%S %Z")}).encode()
    for _ in range(2):
        if where.create(LOCK, mine):
            return None
        holder = lock_holder(out_dir)
        if holder is not None:
            return holder
        where.delete(LOCK)  # stale: its writer died
    raise OSError(f"could not take the lock {where.where(LOCK)!r}")


def lock_holder(out_dir: str) -> str | None:
    """Who holds ``DIR/.lock``: "pid N" (a live process on this host; "pid N on host H since T" for a lock taken on
    another host, which cannot be checked), else None (no lock, a stale one, or this process)."""
    where = folder(out_dir)
    if where.local:
        return lock.holder(where.where(LOCK))
    try:
        holder = json.loads(where.read(LOCK).decode())
        host, pid = str(holder["host"]), int(holder["pid"])
    except (OSError, ValueError, KeyError, TypeError):
        return None
    if host != socket.gethostname():
        return f"pid {pid} on host {host} since {holder.get('since', '?')}"
    return f"pid {pid}" if pid > 0 and pid != os.getpid() and lock.is_alive(pid) else None


def release_lock(out_dir: str) -> None:
    """Remove this process's ``DIR/.lock``."""
    where = folder(out_dir)
    if where.local:
        lock.release(where.where(LOCK))
    else:
        where.delete(LOCK)


def temporaries(out_dir: str) -> list[str]:
    """Temporaries left by a killed writer (only ``.``-prefixed ``.tmp-`` names), as ``DIR``-relative names."""
    where = folder(out_dir)
    return [name for sub in ("", RESULTS) for name in where.list(sub, ".*.tmp-*")]


def remove_temporaries(out_dir: str) -> None:
    for name in temporaries(out_dir):
        folder(out_dir).delete(name)


def result_files(out_dir: str) -> list[str]:
    """Every file under ``DIR/results`` at any depth but the temporaries, as ``DIR``-relative names: what
    ``pyarrow.parquet.read_table(DIR/results)`` reads (it skips only names starting with ``.`` or ``_``)."""
    leftovers = set(temporaries(out_dir))
    return [name for name in folder(out_dir).walk(RESULTS) if name not in leftovers]


def is_chunk_name(name: str) -> bool:
    """Whether ``name`` (``DIR``-relative) is a chunk file's: ``results/chunk-NNNNNN.parquet``."""
    return re.fullmatch(rf"{RESULTS}/chunk-\d{{6}}\.parquet", name) is not None


def unlisted_chunks(out_dir: str, manifest: dict) -> list[str]:
    """Chunk files of the plan (chunks 0..n_chunks-1) that ``manifest`` does not list as completed: a kill between
    a chunk and its manifest entry; never read, recomputed and replaced on resume (``DIR``-relative names)."""
    listed = {_chunk_name(c) for c in manifest["completed"]}
    planned = {_chunk_name(c) for c in range(manifest["metadata"]["n_chunks"])}
    return [name for name in result_files(out_dir) if name in planned - listed]


def stray_files(out_dir: str, manifest: dict) -> list[str]:
    """Files under ``DIR/results`` that are no chunk of this sweep's plan (another sweep's, a copy, anything put
    there, in subfolders too): never read by ``read_results``, but read as rows by
    ``pyarrow.parquet.read_table(DIR/results)``, so a run refuses them (``DIR``-relative names)."""
    planned = {_chunk_name(c) for c in range(manifest["metadata"]["n_chunks"])}
    return [name for name in result_files(out_dir) if name not in planned]


def describe_files(names: list[str], shown: int = 3) -> str:
    """A few of ``names`` for a message (quoted, so that control characters in a name stay escaped)."""
    return ", ".join(map(repr, names[:shown])) + (f" and {len(names) - shown} more" if len(names) > shown else "")


@dataclasses.dataclass(frozen=True)
class Health:
    """What ``verify`` found in a sweep folder (nothing is changed).

    manifest: "ok", "missing" or the reason it cannot be read; n_chunks: the planned chunks (None without a
    manifest); completed: chunks the manifest lists; damaged: listed chunks whose file is missing or whose
    bytes differ from the manifest's SHA-256; unlisted: chunk files the manifest does not list (a kill between
    a chunk and its manifest entry, or a foreign file; never read, recomputed on resume); temporaries: leftover
    ``.``-prefixed temporaries; spec_intact: the stored spec is the one its ``spec_hash`` was computed from
    (``stored_spec_intact``; False: edited since); files_changed, files_missing: files the spec names whose bytes differ from the
    manifest's record, or that are not found here (``file_changes``; n_files: how many it records); lock: who
    holds ``DIR/.lock`` (``lock_holder``; None: free or stale);
    rows, duplicates: rows of the listed chunks and repeated ``walk_index`` values among them (None when a
    chunk is damaged); complete: the manifest's flag.
    """

    manifest: str
    n_chunks: int | None = None
    completed: tuple[int, ...] = ()
    damaged: tuple[int, ...] = ()
    unlisted: tuple[str, ...] = ()
    strays: tuple[str, ...] = ()
    temporaries: tuple[str, ...] = ()
    spec_intact: bool = True
    n_files: int = 0
    files_changed: tuple[str, ...] = ()
    files_missing: tuple[str, ...] = ()
    lock: str | None = None
    rows: int | None = None
    duplicates: int | None = None
    complete: bool = False

    @property
    def intact(self) -> bool:
        """Every listed chunk is present, matches its checksum and its rows are unique, and ``results/`` holds
        nothing else a reader would take for rows; the stored spec is intact and the files it names unchanged
        (where found)."""
        return (self.manifest == "ok" and not self.damaged and self.duplicates == 0 and not self.strays
                and self.spec_intact and not self.files_changed)

    def lines(self) -> list[str]:
        """A human-readable report, one finding per line."""
        if self.manifest != "ok":
            return [f"manifest: {self.manifest}"]
        out = [f"manifest: ok, {len(self.completed)} of {self.n_chunks} chunk(s) done"
               + (" (complete)" if self.complete else " (incomplete: --resume continues it)"),
               f"damaged or missing chunks: {list(self.damaged) or 'none'}",
               f"rows: {self.rows if self.rows is not None else '-'}, duplicate walk_index: "
               f"{self.duplicates if self.duplicates is not None else '-'}"]
        if self.unlisted:
            out.append(f"chunk files the manifest does not list (never read; --resume recomputes them): "
                       f"{len(self.unlisted)}")
        if self.strays:
            out.append(f"files under results/ that are no chunk of this sweep (pyarrow.parquet.read_table would read "
                       f"them; --repair deletes chunk-NNNNNN.parquet copies, move the others away): {len(self.strays)}: "
                       + describe_files(list(self.strays)))
        if not self.spec_intact:
            out.append("stored spec: not the one its spec_hash was computed from (edited since the sweep ran?): "
                       "--resume and --repair refuse it")
        if self.files_changed:
            out.append(f"files the spec names that changed since the sweep began (--resume and --repair refuse): "
                       + describe_files(list(self.files_changed)))
        if self.files_missing:
            out.append("files the spec names, not found here (not checked): " + describe_files(list(self.files_missing)))
        elif self.n_files and not self.files_changed:
            out.append(f"files the spec names: {self.n_files}, unchanged")
        if self.temporaries:
            out.append(f"leftover temporaries: {len(self.temporaries)}")
        if self.lock is not None:
            out.append(f"in use by a running sweep ({self.lock})")
        return out


def verify(out_dir: str) -> Health:
    """Check a sweep folder without changing it: the manifest, every listed chunk's checksum, the rows."""
    try:
        manifest = read_manifest(out_dir)
    except DamagedSweep as exc:
        return Health(manifest=str(exc))
    if manifest is None:
        return Health(manifest="missing")
    damaged = tuple(damaged_chunks(out_dir, manifest))
    rows = duplicates = None
    if not damaged:
        index = [i for c in manifest["completed"]
                 for i in _read_chunk(out_dir, c, ["walk_index"])["walk_index"].to_pylist()]
        rows, duplicates = len(index), len(index) - len(set(index))
    changed, missing = file_changes(manifest)
    return Health(manifest="ok", n_chunks=manifest["metadata"]["n_chunks"], completed=tuple(manifest["completed"]),
                  damaged=damaged, unlisted=tuple(unlisted_chunks(out_dir, manifest)),
                  strays=tuple(stray_files(out_dir, manifest)), temporaries=tuple(temporaries(out_dir)),
                  spec_intact=stored_spec_intact(manifest), n_files=len(manifest.get("files", {})), files_changed=tuple(changed),
                  files_missing=tuple(missing), lock=lock_holder(out_dir),
                  rows=rows, duplicates=duplicates, complete=bool(manifest.get("complete")))


def remove_chunk_copies(out_dir: str) -> list[str]:
    """Delete the chunk files (``results/chunk-NNNNNN.parquet``) the manifest does not list, which
    ``pyarrow.parquet.read_table(DIR/results)`` would read; returns their ``DIR``-relative names. Other files
    under ``results/`` were not written by a sweep and are left alone."""
    manifest = read_manifest(out_dir)
    removed = [name for name in unlisted_chunks(out_dir, manifest) + stray_files(out_dir, manifest)
               if is_chunk_name(name)]
    for name in removed:
        folder(out_dir).delete(name)
    return sorted(removed)


def read_results(out_dir: str) -> pa.Table:
    """Every completed chunk's rows as one table, sorted by ``walk_index``."""
    manifest = read_manifest(out_dir)
    if manifest is None:
        raise FileNotFoundError(f"no sweep manifest in {out_dir!r}")
    bad = damaged_chunks(out_dir, manifest)
    if bad:
        raise DamagedSweep(f"sweep in {out_dir!r}: chunk(s) {bad} are missing or damaged (checksum); "
                           "`afcjax sweep SPEC --out DIR --resume` recomputes them")
    tables = [_read_chunk(out_dir, c) for c in sorted(manifest["completed"])]
    if not tables:
        raise FileNotFoundError(f"sweep in {out_dir!r} has no completed chunk yet")
    names = tables[0].column_names  # chunks of other sessions may order their columns differently
    table = pa.concat_tables([t.select(names).replace_schema_metadata(tables[0].schema.metadata) for t in tables])
    return table.sort_by("walk_index")
