"""Running a sweep: plan, fixed-size chunks on the local devices, one row of outcomes per walk.

``make_plan`` builds and validates every walk before any simulation (so spec
errors cost nothing), groups walks by static configuration (policy, static
fields, array shapes: one compiled program each) and cuts each group into
chunks of ``chunk_size`` walks; every chunk is padded (repeating its last
walk) to ``compiled_size``, so all chunks have one shape and compile once.
Walks are independent, so rows do not depend on the order in which chunks
run; they are the same bit for bit for the same chunk size and device count,
and agree to rounding across others (see ``compiled_size``). ``run_sweep`` executes the chunks not
yet recorded in the manifest (``afcjax.sweep.store``) on an engine: ``LocalEngine``
(this process; ``simulate_batch`` splits each chunk over the local devices when
there are several) or ``afcjax.sweep.ray_engine.RayEngine`` (Ray tasks). Either
way this process alone writes the chunk files and the manifest, in the order the
chunks finish.
"""
from __future__ import annotations

import contextlib
import dataclasses
import functools
import hashlib
import importlib.metadata
import json
import os
import platform
import subprocess
import sys
import time
from typing import Any, Callable, Iterator, Protocol, TextIO

import jax
import numpy as np
import pyarrow as pa

from afcjax.io.progress import Progress
from afcjax.physics.config import SimConfig, float64
from afcjax.sim.batch import simulate_batch
from afcjax.sim.records import WalkResult
from afcjax.sweep import registry
from afcjax.sweep import store
from afcjax.sweep.folder import folder
from afcjax.sweep.outcomes import GROUND_COLUMNS, OUTCOMES, arrow_array, ground_summary, outcomes, param_column
from afcjax.sweep.plan import Chunk, Plan, compiled_size, default_chunk_size, make_plan
from afcjax.sweep.identity import file_digests, spec_difference
from afcjax.sweep.spec import Spec, SpecError
from afcjax.validation import ParameterError


class TaskFailed(RuntimeError):
    """A chunk's task failed for good on its engine (with Ray: it raised, ran out of retries, or ran on a worker
    that does not match the driver); the message names the chunk. The chunks recorded before it stay
    recorded (``--resume``)."""


def run_chunk(plan: Plan, chunk: Chunk, cfg: SimConfig, metadata: dict,
              progress: Callable[[int, int], None] | None = None) -> pa.Table:
    """Simulate one chunk (padded to ``compiled_size``; ``simulate_batch`` splits it over the local devices)
    and return its rows as an Arrow table. ``progress(steps_chunks_done, n)``: as in ``simulate_batch``,
    while the chunk runs (the rows do not depend on it)."""
    spec = plan.spec
    points = [spec.point(i) for i in chunk.walks]
    policy, host = plan.policies[chunk.group], plan.batches[chunk.index]
    n = len(chunk.walks)
    pad = compiled_size(plan.chunk_size, len(jax.local_devices())) - n
    batch = jax.tree.map(lambda x: np.concatenate([x, np.repeat(x[-1:], pad, axis=0)]), host)
    result = simulate_batch(batch, policy, cfg, max_cycles=spec.max_cycles, max_time=spec.max_time, validate=False,
                            progress=progress)
    result = jax.tree.map(lambda x: np.asarray(x)[:n], jax.device_get(result))
    entry = points[0].get("controller", spec.controller)
    outs = outcomes(result, host, registry.controller(entry["name"]).commands_speed(policy))
    columns = {"walk_index": pa.array(chunk.walks, type=pa.int64())}
    for path, type_ in plan.column_types.items():
        columns[path] = pa.array(param_column(spec, points, host, path), type=type_)
    for name, values in ground_summary(host.terrain).items():
        columns[name] = pa.array(values, type=GROUND_COLUMNS[name][0])
    for name, (type_, _, _) in OUTCOMES.items():
        if name != "walk_index":
            columns[name] = arrow_array(outs[name], type_)
    table = pa.table(columns)
    return table.replace_schema_metadata({store.METADATA_KEY: json.dumps(metadata, sort_keys=True).encode()})


def _git_revision() -> str:
    root = os.path.dirname(os.path.abspath(__file__))  # git finds the checkout from inside the package
    try:
        out = subprocess.run(["git", "-C", root, "describe", "--always", "--dirty"], capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.TimeoutExpired):
        return "unknown"
    return out.stdout.strip() if out.returncode == 0 else "unknown"


def versions() -> dict[str, str]:
    """Versions of the packages that decide the rows (recorded in the metadata; a Ray worker's must match).
    ``afcjax_files``: ``files_digest`` of the installed afcjax, whose version number does not change between
    commits."""
    import jaxlib

    try:
        version = importlib.metadata.version("afcjax")
    except importlib.metadata.PackageNotFoundError:
        raise ParameterError("afcjax has no package metadata here (imported from a source tree that is not "
                             "installed?); a sweep records the installed version in its manifest: install it with "
                             "pip install -e . (or pip install --no-deps -e .)") from None
    return {
        "afcjax": version, "afcjax_files": _installed_digest(),
        "jax": jax.__version__, "jaxlib": jaxlib.__version__, "numpy": np.__version__, "pyarrow": pa.__version__,
        "python": platform.python_version(),
    }


@functools.lru_cache(maxsize=1)
def _installed_digest() -> str:
    """``files_digest`` of the afcjax this process imported (once per process: the code it runs)."""
    return files_digest(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))  # afcjax/sweep/run.py


def files_digest(root: str) -> str:
    """The first 16 hex digits of a SHA-256 over every file under ``root`` (a package's folder): each path relative
    to it and its bytes, in sorted order, ``__pycache__`` folders and ``.pyc`` files aside. Two nodes with the
    same digest run the same code."""
    digest = hashlib.sha256()
    for top, dirs, names in os.walk(root):
        dirs[:] = sorted(d for d in dirs if d != "__pycache__")
        for name in sorted(n for n in names if not n.endswith(".pyc")):
            path = os.path.join(top, name)
            digest.update(os.path.relpath(path, root).replace(os.sep, "/").encode() + b"\0")
            with open(path, "rb") as f:
                digest.update(hashlib.sha256(f.read()).digest())
    return digest.hexdigest()[:16]


def device() -> dict[str, Any]:
    """This process's JAX devices: platform, kind and count (the count decides ``compiled_size``);
    ``ParameterError`` when JAX has none (JAX_PLATFORMS names a backend this machine cannot start)."""
    try:
        devices = jax.local_devices()
    except RuntimeError as exc:
        raise ParameterError(f"JAX cannot start a device here ({exc}); check JAX_PLATFORMS") from None
    return {"platform": devices[0].platform, "kind": devices[0].device_kind, "count": len(devices)}


def provenance() -> dict[str, Any]:
    """What a sweep records of this process (package versions, devices, the git revision): found before planning,
    so that a check of them that fails (no package metadata, no device) fails before any work."""
    return {"versions": versions(), "device": device(), "git_revision": _git_revision()}


def sweep_metadata(plan: Plan, max_walks: int | None, found: dict[str, Any]) -> dict[str, Any]:
    """Provenance of a sweep (also the Parquet schema metadata of every chunk); ``found``: ``provenance()``."""
    spec = plan.spec
    return {
        "spec_hash": spec.hash, "spec_name": spec.name, "n_walks": plan.n_walks, "max_walks": max_walks,
        "chunk_size": plan.chunk_size, "n_chunks": len(plan.chunks), "n_programs": plan.n_groups,
        "precision": spec.precision, "max_cycles": spec.max_cycles, "max_time": spec.max_time, "dt": spec.dt,
        "contact_model": spec.contact_model, "contact_onset": spec.contact_onset, "versions": found["versions"],
        "device": found["device"], "git_revision": found["git_revision"],
        "actuator_work_available": "actuator_work" in WalkResult._fields,
    }


def precision(spec: Spec):
    """Context for running ``spec``'s walks: float64 on for ``precision = 'float64'``; a float32 sweep refuses
    a process with JAX_ENABLE_X64 on (its rows would be float64)."""
    if spec.precision == "float64":
        return float64()
    if jax.config.jax_enable_x64:
        raise SpecError("sweep.precision = 'float32' but JAX_ENABLE_X64 is on; unset it or use 'float64'")
    return contextlib.nullcontext()


def _settings(spec: Spec, out_dir: str, chunk_size, max_walks, resume: bool):
    """(spec, manifest or None, chunk_size, max_walks) after the resume checks (``spec`` with the manifest's hash
    when it continues a sweep of format 1, ``_same_spec``)."""
    existing = store.read_manifest(out_dir)
    results = folder(out_dir).where(store.RESULTS)
    if existing is None:
        stale = store.result_files(out_dir)
        if stale:  # the documented reader, pyarrow.parquet.read_table(DIR/results), would mix them in
            raise SpecError(f"{out_dir!r} holds {len(stale)} file(s) under results/ ({store.describe_files(stale)}) "
                            f"but no manifest.json (a foreign or damaged sweep); remove {results!r} or use a new --out")
        n = spec.n_walks if max_walks is None else min(spec.n_walks, max_walks)
        return spec, None, chunk_size or default_chunk_size(n), max_walks
    if not resume:
        raise SpecError(f"{out_dir!r} already holds a sweep (manifest.json); pass --resume to continue it")
    spec = _same_spec(spec, existing, out_dir)
    _same_files(spec, existing, out_dir)
    strays = store.stray_files(out_dir, existing)
    if strays:
        raise SpecError(f"cannot resume {out_dir!r}: {results!r} holds {len(strays)} file(s) that are no chunk of this "
                        f"sweep ({store.describe_files(strays)}), which pyarrow.parquet.read_table would read as rows; "
                        "move them away (`afcjax sweep --verify DIR --repair` deletes chunk-file copies)")
    meta = existing["metadata"]
    for name, given in (("chunk_size", chunk_size), ("max_walks", max_walks)):
        if given is not None and given != meta[name]:
            raise SpecError(f"cannot resume {out_dir!r} with --{name.replace('_', '-')} {given}: it was {meta[name]}")
    return spec, existing, meta["chunk_size"], meta["max_walks"]


def _same_spec(spec: Spec, manifest: dict, out_dir: str) -> Spec:
    """``spec`` if it is the manifest's, key order included; ``SpecError`` saying what differs otherwise. A
    manifest of format 1 (a hash of sorted keys) is continued when the spec it stores in its own order
    (those with ``spec_folder``) is ``spec``, under its recorded hash."""
    if manifest["spec_hash"] == spec.hash and manifest.get("format", 1) >= 2:
        return spec
    stored = manifest.get("spec")
    if not store.stored_spec_intact(manifest):
        raise SpecError(f"cannot resume {out_dir!r}: the spec stored in its manifest does not match the manifest's "
                        "spec_hash (the manifest was edited?); rerun the spec into a new --out")
    difference = spec_difference(stored, spec.raw)
    if difference is None and "spec_folder" in manifest:  # format 1 and the same spec, in the same order
        return dataclasses.replace(spec, hash=manifest["spec_hash"])
    difference = difference or "its manifest stores the spec with sorted keys, so the walk order cannot be checked"
    raise SpecError(f"cannot resume {out_dir!r}: the spec changed since the sweep began ({difference}); "
                    "use a new --out, or the spec as it was")


def _same_files(spec: Spec, manifest: dict, out_dir: str) -> None:
    """``SpecError`` unless every file the spec names has the bytes it had when the sweep began (the manifest's
    ``files``; manifests written before have none). A spec moved with its files passes: the check is by content."""
    now = file_digests(spec)
    for given, then in manifest.get("files", {}).items():
        current = now.get(given, {"path": then["path"], "sha256": None})
        if current["sha256"] != then["sha256"]:
            state = "is missing" if current["sha256"] is None else \
                f"changed (SHA-256 {current['sha256'][:12]}, {then['sha256'][:12]} in the manifest)"
            raise SpecError(f"cannot resume {out_dir!r}: the file {current['path']!r} that the spec names as "
                            f"{given!r} {state} since the sweep began; its chunks so far ran on the earlier content: "
                            "restore it, or rerun the spec into a new --out")


class Engine(Protocol):
    """Where a sweep's chunks run. ``with engine:`` brackets the run (the Ray engine connects there, after the
    resume checks and before planning); ``describe()`` is the session's record in the manifest;
    ``chunks(plan, todo, cfg, metadata, detail)`` runs the chunks ``todo`` and yields ``(chunk, table)`` as each
    finishes (``run_chunk``'s table), calling ``detail(text)`` with what is running."""

    def __enter__(self) -> "Engine": ...

    def __exit__(self, *exc) -> None: ...

    def describe(self) -> dict[str, Any]: ...

    def chunks(self, plan: Plan, todo: list[Chunk], cfg: SimConfig, metadata: dict,
               detail: Callable[[str], None]) -> Iterator[tuple[Chunk, pa.Table]]: ...


class LocalEngine:
    """This process: the chunks one after another in plan order, each split over the local devices.

    ``step_progress``: also report the blocks of steps done inside the running chunk (the walk is then
    compiled with host callbacks, which made a sweep 25-35 % slower on the 2-core CPU, benchmarks/RESULTS.md
    session 12; rows do not change); by default the line moves once per chunk.
    """

    def __init__(self, step_progress: bool = False):
        self.step_progress = step_progress

    def __enter__(self) -> "LocalEngine":
        return self

    def __exit__(self, *exc) -> None:
        return None

    def describe(self) -> dict[str, Any]:
        return {"name": "local", "step_progress": self.step_progress}

    def chunks(self, plan, todo, cfg, metadata, detail):
        for number, chunk in enumerate(todo, 1):
            def within(done: int, total: int, number=number) -> None:  # the loop's chunks of steps in this chunk
                detail(f"chunk {number}/{len(todo)}: {done}/{total} blocks of steps")

            yield chunk, run_chunk(plan, chunk, cfg, metadata, within if self.step_progress else None)


def run_sweep(
    spec: Spec,
    out_dir: str,
    *,
    chunk_size: int | None = None,
    max_walks: int | None = None,
    resume: bool = False,
    jobs: int = 1,
    progress: TextIO | None = None,
    engine: Engine | None = None,
) -> dict[str, Any]:
    """Run (or resume) ``spec`` into ``out_dir``; returns the final manifest.

    Every check (spec, parameters, resume compatibility, chunk size vs
    devices) runs before the first simulation and raises ``SpecError``.
    ``jobs``: processes that build the walks (``make_plan``); rows do not depend on it.
    ``progress``: where the progress lines go (default: ``sys.stderr`` at call time).
    ``engine``: where the chunks run (default ``LocalEngine()``); this process writes every result.
    """
    progress = sys.stderr if progress is None else progress
    engine = LocalEngine() if engine is None else engine
    where = folder(out_dir)
    if resume and not where.exists():
        raise SpecError(f"nothing to resume: {out_dir!r} does not exist (drop --resume to start the sweep)")
    made = where.makedirs()  # the outermost folder made here (None: it existed), removed if nothing is kept
    try:
        holder = store.acquire_lock(out_dir)  # one sweep per folder: a second start or --resume waits for none
    except BaseException:  # e.g. a full disk
        if made is not None:
            where.remove_all(made)
        raise
    if holder is not None:
        gone = "" if where.local else f"; if that sweep is gone, delete {where.where(store.LOCK)!r}"
        raise SpecError(f"{out_dir!r} is in use by a running sweep ({holder}, {store.LOCK}); wait for it or "
                        f"use another --out{gone}")
    try:
        return _run_locked(spec, out_dir, chunk_size, max_walks, resume, jobs, progress, engine)
    except BaseException:
        if made is not None and store.read_manifest(out_dir) is None:  # stopped before any record: leave nothing
            store.release_lock(out_dir)
            where.remove_all(made)
        raise
    finally:
        store.release_lock(out_dir)


def _run_locked(spec, out_dir, chunk_size, max_walks, resume, jobs, progress, engine: Engine) -> dict[str, Any]:
    with precision(spec):
        spec, manifest, chunk_size, max_walks = _settings(spec, out_dir, chunk_size, max_walks, resume)
        with engine:
            return _run_engine(spec, out_dir, manifest, chunk_size, max_walks, jobs, progress, engine)


def _run_engine(spec, out_dir, manifest, chunk_size, max_walks, jobs, progress, engine: Engine) -> dict[str, Any]:
    files = file_digests(spec)  # before planning reads them
    found = provenance()  # its checks before the work
    t0 = time.perf_counter()
    plan = make_plan(spec, chunk_size, max_walks, jobs)
    plan_s = time.perf_counter() - t0
    progress.write(f"planned {plan.n_walks} walks ({len(plan.chunks)} chunks, {plan.n_groups} program(s)) "
                   f"in {plan_s:.1f} s\n")
    metadata = sweep_metadata(plan, max_walks, found)
    if manifest is None:
        manifest = {
            "format": store.FORMAT, "spec_hash": spec.hash, "spec": spec.raw, "spec_folder": spec.folder,
            "files": files, "metadata": metadata,
            "axes": {a.path: {"kind": a.kind, "scale": a.scale} for a in spec.axes},
            "columns": {name: {"unit": unit, "meaning": meaning}
                        for name, (_, unit, meaning) in (GROUND_COLUMNS | OUTCOMES).items()},
            "completed": [], "sessions": [], "complete": False,
        }
    store.remove_temporaries(out_dir)
    damaged = set(store.damaged_chunks(out_dir, manifest))
    if damaged:
        progress.write(f"recomputing {len(damaged)} missing or damaged chunk(s): {sorted(damaged)}\n")
    completed = set(manifest["completed"]) - damaged
    checksums = manifest.setdefault("checksums", {} if not manifest["completed"] else
                                    {str(c): store.chunk_digest(out_dir, c) for c in completed})
    manifest["completed"] = sorted(completed)
    todo = [c for c in plan.chunks if c.index not in completed]
    session = {"device": metadata["device"], "engine": engine.describe(), "chunks_todo": len(todo), "plan_s": plan_s}
    manifest["sessions"].append(session)
    store.write_manifest(out_dir, manifest)
    cfg = SimConfig(dt=spec.dt, contact_model=spec.contact_model, contact_onset=spec.contact_onset)
    if not todo:
        progress.write(f"{out_dir!r} is already complete: {plan.n_walks} walks; nothing to run\n")
    bar = Progress(plan.n_walks, done=plan.n_walks - sum(len(c.walks) for c in todo), stream=progress,
                   detail="compiling the walk program, then the first chunk") if todo else None
    for chunk, table in engine.chunks(plan, todo, cfg, metadata, bar.detail if bar else None):
        checksums[str(chunk.index)] = store.write_chunk(out_dir, chunk.index, table)
        completed.add(chunk.index)
        manifest["completed"] = sorted(completed)
        session["engine"] = engine.describe()
        store.write_manifest(out_dir, manifest)
        bar.update(len(chunk.walks))
    if bar is not None:
        bar.close()
    index = np.asarray(store.read_results(out_dir)["walk_index"])
    if not np.array_equal(index, np.arange(plan.n_walks)):
        raise RuntimeError(f"sweep in {out_dir!r} has {index.size} rows, not walks 0..{plan.n_walks - 1} once each")
    session.update(wall_s=bar.elapsed if bar else 0.0, walks_per_s=bar.rate if bar else 0.0)
    manifest["complete"] = True
    store.write_manifest(out_dir, manifest)
    return manifest
