"""On-disk layout of a sweep: atomic chunk files and the manifest.

``DIR/manifest.json`` describes the sweep (spec, spec hash, chunk size,
metadata) and lists the completed chunks; ``DIR/results/chunk-NNNNNN.parquet``
holds one chunk's rows. Every file is written to a temporary name starting
with ``.`` in the same folder, fsynced, then ``os.replace``d (atomic on POSIX)
and the folder fsynced, so a kill at any moment leaves either the old or the
new complete file. A chunk counts as done only once the manifest lists it;
a chunk file without a manifest entry (killed between the two writes) is
recomputed and replaced on resume. Readers (pyarrow datasets) skip names
starting with ``.``, so leftover temporaries never show up as rows. The manifest
records each chunk file's SHA-256 (``checksums``): a damaged, truncated or
swapped chunk is never read (``read_results`` raises ``DamagedSweep``) and is
recomputed on resume (``damaged_chunks``).
"""
from __future__ import annotations

import dataclasses
import glob
import hashlib
import json
import os

import pyarrow as pa
import pyarrow.parquet as pq

from afcjax.io.files import atomic_write
from afcjax.validation import ParameterError

MANIFEST = "manifest.json"
RESULTS = "results"
FORMAT = 1
METADATA_KEY = b"afcjax.sweep"


class DamagedSweep(ParameterError):
    """A sweep folder's manifest or a chunk file is damaged (the message names it and the remedy)."""


def chunk_path(out_dir: str, chunk: int) -> str:
    return os.path.join(out_dir, RESULTS, f"chunk-{chunk:06d}.parquet")


def write_manifest(out_dir: str, manifest: dict) -> None:
    def write(tmp: str) -> None:
        with open(tmp, "w") as f:
            json.dump(manifest, f, indent=1)  # key order kept: the stored spec's axis order is its walk order

    atomic_write(os.path.join(out_dir, MANIFEST), write)


def read_manifest(out_dir: str) -> dict | None:
    """The manifest of the sweep in ``out_dir``, or None if there is none; ``DamagedSweep`` if unreadable."""
    path = os.path.join(out_dir, MANIFEST)
    if not os.path.exists(path):
        return None
    try:
        with open(path) as f:
            manifest = json.load(f)
        if not isinstance(manifest, dict) or not isinstance(manifest.get("completed"), list):
            raise ValueError("not a sweep manifest")
    except (OSError, ValueError) as exc:
        raise DamagedSweep(f"{path!r} is damaged ({exc}); its chunks cannot be trusted without it: remove "
                           f"{out_dir!r} (or move it away) and run the sweep again") from None
    return manifest


def file_digest(path: str) -> str:
    """SHA-256 of a file's bytes (hex)."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def damaged_chunks(out_dir: str, manifest: dict) -> list[int]:
    """Completed chunks whose file is missing or whose bytes differ from the manifest's checksum (manifests
    written before checksums: whose file is not a readable Parquet file)."""
    sums = manifest.get("checksums")
    bad = []
    for c in manifest["completed"]:
        path = chunk_path(out_dir, c)
        if not os.path.exists(path):
            bad.append(c)
        elif sums is not None:
            if sums.get(str(c)) != file_digest(path):
                bad.append(c)
        else:
            try:
                pq.read_metadata(path)
            except Exception:  # noqa: BLE001 - any parse failure means the file is damaged
                bad.append(c)
    return bad


def write_chunk(out_dir: str, chunk: int, table: pa.Table) -> str:
    """Write one chunk atomically; returns its SHA-256 for the manifest."""
    path = chunk_path(out_dir, chunk)
    atomic_write(path, lambda tmp: pq.write_table(table, tmp))
    return file_digest(path)


LOCK = ".lock"  # DIR/.lock holds the pid of the process running the sweep


def acquire_lock(out_dir: str) -> int | None:
    """Take ``DIR/.lock`` for this process: None when taken, else the pid of the live process holding it. A lock
    whose process is gone (killed) is stale and taken over."""
    path = os.path.join(out_dir, LOCK)
    for _ in range(2):
        try:
            fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            holder = lock_holder(out_dir)
            if holder is not None and holder != os.getpid():
                return holder
            os.unlink(path)  # stale: its writer died
            continue
        with os.fdopen(fd, "w") as fh:
            fh.write(str(os.getpid()))
        return None
    raise OSError(f"could not take the lock {path!r}")


def lock_holder(out_dir: str) -> int | None:
    """The pid of a live process holding ``DIR/.lock``, else None (no lock, or a stale one)."""
    try:
        with open(os.path.join(out_dir, LOCK)) as fh:
            holder = int(fh.read().strip() or 0)
    except (OSError, ValueError):
        return None
    return holder if holder > 0 and _alive(holder) else None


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


def temporaries(out_dir: str) -> list[str]:
    """Temporaries left by a killed writer (only ``.``-prefixed ``.tmp-`` names)."""
    return [p for folder in (out_dir, os.path.join(out_dir, RESULTS)) for p in glob.glob(os.path.join(folder, ".*.tmp-*"))]


def remove_temporaries(out_dir: str) -> None:
    for path in temporaries(out_dir):
        os.unlink(path)


def unlisted_chunks(out_dir: str, manifest: dict) -> list[str]:
    """Chunk files in ``DIR/results`` that ``manifest`` does not list as completed."""
    listed = {os.path.abspath(chunk_path(out_dir, c)) for c in manifest["completed"]}
    return [p for p in chunk_files(out_dir) if os.path.abspath(p) not in listed]


@dataclasses.dataclass(frozen=True)
class Health:
    """What ``verify`` found in a sweep folder (nothing is changed).

    manifest: "ok", "missing" or the reason it cannot be read; n_chunks: the planned chunks (None without a
    manifest); completed: chunks the manifest lists; damaged: listed chunks whose file is missing or whose
    bytes differ from the manifest's SHA-256; unlisted: chunk files the manifest does not list (a kill between
    a chunk and its manifest entry, or a foreign file; never read, recomputed on resume); temporaries: leftover
    ``.``-prefixed temporaries; lock_pid: pid of a live sweep holding ``DIR/.lock`` (None: free or stale);
    rows, duplicates: rows of the listed chunks and repeated ``walk_index`` values among them (None when a
    chunk is damaged); complete: the manifest's flag.
    """

    manifest: str
    n_chunks: int | None = None
    completed: tuple[int, ...] = ()
    damaged: tuple[int, ...] = ()
    unlisted: tuple[str, ...] = ()
    temporaries: tuple[str, ...] = ()
    lock_pid: int | None = None
    rows: int | None = None
    duplicates: int | None = None
    complete: bool = False

    @property
    def intact(self) -> bool:
        """Every listed chunk is present, matches its checksum and its rows are unique."""
        return self.manifest == "ok" and not self.damaged and self.duplicates == 0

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
            out.append(f"chunk files the manifest does not list (never read): {len(self.unlisted)}")
        if self.temporaries:
            out.append(f"leftover temporaries: {len(self.temporaries)}")
        if self.lock_pid is not None:
            out.append(f"in use by a running sweep (pid {self.lock_pid})")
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
                 for i in pq.read_table(chunk_path(out_dir, c), columns=["walk_index"])["walk_index"].to_pylist()]
        rows, duplicates = len(index), len(index) - len(set(index))
    return Health(manifest="ok", n_chunks=manifest["metadata"]["n_chunks"], completed=tuple(manifest["completed"]),
                  damaged=damaged, unlisted=tuple(unlisted_chunks(out_dir, manifest)),
                  temporaries=tuple(temporaries(out_dir)), lock_pid=lock_holder(out_dir),
                  rows=rows, duplicates=duplicates, complete=bool(manifest.get("complete")))


def remove_unlisted(out_dir: str) -> list[str]:
    """Delete the chunk files the manifest does not list (``pyarrow.parquet.read_table(DIR/results)`` would read
    them); returns their paths."""
    removed = unlisted_chunks(out_dir, read_manifest(out_dir))
    for path in removed:
        os.unlink(path)
    return removed


def read_results(out_dir: str) -> pa.Table:
    """Every completed chunk's rows as one table, sorted by ``walk_index``."""
    manifest = read_manifest(out_dir)
    if manifest is None:
        raise FileNotFoundError(f"no sweep manifest in {out_dir!r}")
    bad = damaged_chunks(out_dir, manifest)
    if bad:
        raise DamagedSweep(f"sweep in {out_dir!r}: chunk(s) {bad} are missing or damaged (checksum); "
                           "`afcjax sweep SPEC --out DIR --resume` recomputes them")
    tables = [pq.read_table(chunk_path(out_dir, c)) for c in sorted(manifest["completed"])]
    if not tables:
        raise FileNotFoundError(f"sweep in {out_dir!r} has no completed chunk yet")
    names = tables[0].column_names  # chunks of other sessions may order their columns differently
    table = pa.concat_tables([t.select(names).replace_schema_metadata(tables[0].schema.metadata) for t in tables])
    return table.sort_by("walk_index")
