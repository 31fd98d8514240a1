"""Running a sweep: plan, fixed-size chunks on the local devices, one row of outcomes per walk.

``make_plan`` builds and validates every walk before any simulation (so spec
errors cost nothing), groups walks by static configuration (policy, static
fields, array shapes: one compiled program each) and cuts each group into
chunks of ``chunk_size`` walks; every chunk is padded (repeating its last
walk) to ``compiled_size``, so all chunks have one shape and compile once.
Walks are independent, so rows do not depend on the chunk size or the order
in which chunks run (bit for bit, see ``compiled_size``; across device
counts to rounding). ``run_sweep`` executes the chunks not
yet recorded in the manifest (``afcjax.sweep.store``), sharding each chunk
over the local devices along a 1-D mesh when there are several.
"""
from __future__ import annotations

import concurrent.futures
import contextlib
import dataclasses
import importlib.metadata
import json
import multiprocessing
import os
import shutil
import platform
import subprocess
import sys
import time
from typing import Any, TextIO

import jax
import jax.numpy as jnp
import numpy as np
import pyarrow as pa

from afcjax.io.progress import Progress
from afcjax.physics.config import SimConfig, float64
from afcjax.sim import status as st
from afcjax.sim.batch import simulate_batch
from afcjax.sim.walk import WalkResult
from afcjax.sweep import registry as registry
from afcjax.sweep import store as store
from afcjax.sweep.spec import Spec, SpecError, WalkBuilder, get_path
from afcjax.validation import ParameterError

DEFAULT_MAX_CHUNK = 256
PLAN_SPAN = 2048  # walks built per planning task (make_plan)
LANES = 8  # walks per SIMD vector we pad to (float32 on AVX2), see compiled_size
# Fixed parameters written as columns of every row (besides the swept ones and [params]).
MAIN_PATHS = ("gait.step_length", "gait.final_com_x", "gait.initial_speed", "robot.with_cage")

# Outcome columns: name -> (Arrow type, unit, meaning).
OUTCOMES = {
    "walk_index": (pa.int64(), "", "position of the walk in the spec's expansion (0-based)"),
    "status": (pa.string(), "", "final status name (afcjax.status)"),
    "status_code": (pa.int32(), "", "final status code (afcjax.status)"),
    "success": (pa.bool_(), "", "status == completed (walked max_cycles cycles)"),
    "cycles": (pa.int32(), "", "completed walking cycles"),
    "fall_cycle": (pa.int32(), "", "1-based cycle in which the walk fell or failed; null if it did not"),
    "fall_cause": (pa.string(), "", "status name of the fall or failure; null if none"),
    "u_f_min": (pa.float64(), "m/s", "smallest CoM end velocity u_f over completed cycles (NaN if none)"),
    "u_f_final": (pa.float64(), "m/s", "u_f of the last completed cycle (NaN if none)"),
    "speed_reference": (pa.string(), "", "'u_fd' (controller's desired speed) or 'own_mean' (mean u_f)"),
    "u_ref": (pa.float64(), "m/s", "reference velocity of the error: mean u_fd or mean u_f over completed cycles"),
    "u_f_error_rms": (pa.float64(), "m/s", "RMS over completed cycles of u_f - reference (u_fd per cycle or mean u_f)"),
    "u_f_error_rel": (pa.float64(), "", "u_f_error_rms / u_ref"),
    "distance": (pa.float64(), "m", "sum of step lengths L_S over completed cycles"),
    "walk_time": (pa.float64(), "s", "time of the last completed touchdown"),
    "mean_speed": (pa.float64(), "m/s", "distance / walk_time"),
    "sim_time": (pa.float64(), "s", "simulated time at the end or the fall"),
    "max_penetration": (pa.float64(), "m", "deepest foot penetration over supported ground"),
    "actuator_work": (pa.float64(), "J", "actuator work from WalkResult.actuator_work; NaN where the result has none"),
    "cost_of_transport": (pa.float64(), "", "actuator_work / (robot mass * g * distance); NaN without actuator_work"),
}


# Summaries of each walk's whole ground (derived, not settable): name -> (Arrow type, unit, meaning).
# They make Monte Carlo maps over random terrains possible (e.g. --x ground.max_pothole_width).
GROUND_COLUMNS = {
    "ground.pothole_count": (pa.int32(), "", "number of potholes of the ground"),
    "ground.max_pothole_width": (pa.float64(), "m", "widest pothole of the ground (0 without potholes)"),
    "ground.min_stiffness": (pa.float64(), "N/m", "smallest ground-unit stiffness k"),
    "ground.min_damping": (pa.float64(), "N*s/m", "smallest ground-unit damping c"),
}
REAL = 1e8  # unit starts and pothole starts below this are real entries; padding sits at 1e9 (afcjax.physics.terrain)


@dataclasses.dataclass(frozen=True)
class Chunk:
    """Walk indices computed together (all of one static group); ``index`` names its file."""

    index: int
    group: int
    walks: tuple[int, ...]


@dataclasses.dataclass(frozen=True)
class Plan:
    """Validated sweep layout: ``n_walks`` walks in ``chunks`` of ``chunk_size`` (one program per group).

    ``policies[g]`` is group g's static policy and ``batches[chunk.index]`` the chunk's ``WalkParams``
    stacked on a leading walk axis (NumPy, unpadded): built once while planning, run as they are.
    """

    spec: Spec
    n_walks: int
    chunk_size: int
    chunks: tuple[Chunk, ...]
    n_groups: int
    column_types: dict
    policies: tuple
    batches: dict


def _stack_np(trees: list) -> Any:
    return jax.tree.map(lambda *xs: np.stack([np.asarray(x) for x in xs]), *trees)


def _describe(point: dict) -> str:
    return ", ".join(f"{k} = {_cell(v)}" for k, v in point.items())


def _build_span(spec: Spec, lo: int, hi: int) -> dict[Any, tuple[list[int], Any]]:
    """Build and validate walks lo..hi-1; {group key: (walk indices, their stacked WalkParams)}.

    The key is (policy, tree structure, leaf shapes): walks of one key share a compiled program.
    """
    builder = WalkBuilder(spec)
    found: dict[Any, tuple[list[int], list[Any]]] = {}
    for i in range(lo, hi):
        policy, params = builder(spec.point(i))
        leaves, treedef = jax.tree.flatten(params)
        indices, trees = found.setdefault((policy, treedef, tuple(np.shape(x) for x in leaves)), ([], []))
        indices.append(i)
        trees.append(params)
    out = {}
    for key, (indices, trees) in found.items():
        batch = _stack_np(trees)
        try:
            batch.validate()
        except ParameterError:
            for i, p in zip(indices, trees):  # locate the offending walk; a batch-only failure is a false alarm
                try:
                    p.validate()
                except ParameterError as exc:
                    raise SpecError(f"walk {i} ({_describe(spec.point(i))}): {exc}") from None
        out[key] = (indices, batch)
    return out


def _worker_init(precision: str, parent: int) -> None:
    """Planning worker: build at the sweep's precision (JAX_PLATFORMS=cpu keeps it off the accelerator), and
    die with the sweep process ``parent`` (Linux: the kernel sends SIGKILL when it dies, even by kill -9)."""
    _die_with_parent(parent)
    jax.config.update("jax_enable_x64", precision == "float64")


def _die_with_parent(parent: int) -> None:
    if sys.platform.startswith("linux"):
        import ctypes
        import signal

        PR_SET_PDEATHSIG = 1
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
    if os.getppid() != parent:  # it died before the line above took effect
        os._exit(1)


@contextlib.contextmanager
def _cpu_children():
    """Processes spawned inside see JAX_PLATFORMS=cpu, so that none initialises (and allocates) a GPU."""
    old = os.environ.get("JAX_PLATFORMS")
    os.environ["JAX_PLATFORMS"] = "cpu"
    try:
        yield
    finally:
        if old is None:
            del os.environ["JAX_PLATFORMS"]
        else:
            os.environ["JAX_PLATFORMS"] = old


def _spans(spec: Spec, n: int, jobs: int):
    """The built spans of PLAN_SPAN walks in order, in this process (jobs = 1) or ``jobs`` spawned ones."""
    bounds = [(lo, min(lo + PLAN_SPAN, n)) for lo in range(0, n, PLAN_SPAN)]
    if jobs == 1 or len(bounds) == 1:
        return (_build_span(spec, lo, hi) for lo, hi in bounds)
    pool = concurrent.futures.ProcessPoolExecutor(
        min(jobs, len(bounds)), mp_context=multiprocessing.get_context("spawn"),
        initializer=_worker_init, initargs=(spec.precision, os.getpid()),
    )
    with _cpu_children(), pool:  # workers spawn on submission, inside the context
        return list(pool.map(_build_span, *zip(*[(spec, lo, hi) for lo, hi in bounds])))


MAX_WALKS = 1_000_000  # walks a spec may plan without --max-walks (checked before planning)


def make_plan(spec: Spec, chunk_size: int, max_walks: int | None = None, jobs: int = 1) -> Plan:
    """Build and validate every walk (``SpecError`` naming the walk and field), group and chunk them.

    ``jobs`` > 1 builds spans of ``PLAN_SPAN`` walks in that many processes (the same plan; for
    builders that cost milliseconds a walk, such as the random terrains).
    """
    if chunk_size < 1:
        raise SpecError(f"--chunk-size must be >= 1; got {chunk_size}")
    if jobs < 1:
        raise SpecError(f"--jobs must be >= 1; got {jobs}")
    if max_walks is None and spec.n_walks > MAX_WALKS:
        raise SpecError(f"the spec has {spec.n_walks} walks, more than {MAX_WALKS} without --max-walks; pass "
                        "--max-walks N to run the first N")
    n = spec.n_walks if max_walks is None else min(spec.n_walks, max_walks)
    if n < 1:
        raise SpecError(f"--max-walks must be >= 1; got {max_walks}")
    members: dict[Any, list[int]] = {}
    parts: dict[Any, list[Any]] = {}
    for span in _spans(spec, n, jobs):
        for key, (indices, batch) in span.items():
            members.setdefault(key, []).extend(indices)
            parts.setdefault(key, []).append(batch)
    chunks, batches = [], {}
    for g, (key, walks) in enumerate(members.items()):
        stacked = jax.tree.map(lambda *xs: np.concatenate(xs), *parts[key])
        for start in range(0, len(walks), chunk_size):
            batches[len(chunks)] = jax.tree.map(lambda x: x[start : start + chunk_size], stacked)
            chunks.append(Chunk(len(chunks), g, tuple(walks[start : start + chunk_size])))
    policies = tuple(key[0] for key in members)
    return Plan(spec, n, chunk_size, tuple(chunks), len(members), _column_types(spec), policies, batches)


def _arrow_type(values) -> pa.DataType:
    values = list(values)
    if all(isinstance(v, bool) for v in values):
        return pa.bool_()
    if all(isinstance(v, int) and not isinstance(v, bool) for v in values):
        return pa.int64()
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
        return pa.float64()
    return pa.string()


def _column_types(spec: Spec) -> dict[str, pa.DataType]:
    """Arrow type of every parameter column (from the spec, so every chunk has one schema)."""
    types = {a.path: pa.int64() if a.kind == "range" else _arrow_type(a.values) for a in spec.axes}
    for path, value in spec.params.items():
        types[path] = _arrow_type([value])
    types.setdefault("controller", pa.string())
    types.setdefault("terrain.builder", pa.string())
    controllers = [spec.controller] + [e for a in spec.axes if a.path == "controller" for e in a.values]
    if any(e["name"] == "strategy" for e in controllers):
        types.setdefault("strategy", pa.string())  # the variant of the strategy controller's leaves
    for path in MAIN_PATHS:
        types.setdefault(path, pa.bool_() if path == "robot.with_cage" else pa.float64())
    return types


def _cell(value: Any) -> Any:
    """A parameter value as a table cell: controllers by label, lists and tables as JSON."""
    if isinstance(value, dict) and "label" in value:
        return value["label"]
    if isinstance(value, (list, tuple, dict)):
        return json.dumps(value)
    return value


def _param_column(spec: Spec, points: list[dict], batch: Any, path: str) -> list:
    """One parameter column of a chunk: swept values, fixed values, or read from the stacked ``batch``."""
    n = len(points)
    if path in points[0]:
        return [_cell(p[path]) for p in points]
    if path in spec.params:
        return [spec.params[path]] * n
    if path == "controller":
        return [spec.controller["label"]] * n
    if path == "terrain.builder":
        return [spec.terrain["builder"]] * n
    if path == "strategy":
        return registry.strategy_names(batch.policy, n)
    value = get_path(batch, path)
    return [value] * n if isinstance(value, bool) else np.asarray(value, dtype=np.float64).tolist()


def outcomes(result: WalkResult, params: Any, has_target_speed: bool) -> dict[str, np.ndarray]:
    """Per-walk outcome arrays (see ``OUTCOMES``) from a batched, host-side ``WalkResult``.

    ``params`` is the batched ``WalkParams`` (for the robot's mass and g in
    the cost of transport). Statistics run over the completed cycles.
    """
    status = np.asarray(result.status).astype(np.int32)
    cycles = np.asarray(result.cycles).astype(np.int32)
    rec = result.records
    u_f = np.asarray(rec.u_f, dtype=np.float64)
    mask = np.arange(u_f.shape[1])[None, :] < cycles[:, None]  # the first `cycles` rows are written
    count = mask.sum(axis=1)
    any_cycle = count > 0
    last = np.maximum(cycles - 1, 0)[:, None]

    def mean(x):
        return np.where(any_cycle, np.where(mask, x, 0.0).sum(axis=1) / np.maximum(count, 1), np.nan)

    u_f_min = np.where(any_cycle, np.where(mask, u_f, np.inf).min(axis=1), np.nan)
    u_f_final = np.where(any_cycle, np.take_along_axis(u_f, last, axis=1)[:, 0], np.nan)
    reference = np.asarray(rec.u_fd, dtype=np.float64) if has_target_speed else mean(u_f)[:, None]
    u_ref = mean(np.broadcast_to(reference, u_f.shape))
    err = np.sqrt(mean((u_f - reference) ** 2))
    distance = np.where(mask, np.asarray(rec.step_length, dtype=np.float64), 0.0).sum(axis=1)
    walk_time = np.where(any_cycle, np.take_along_axis(np.asarray(rec.t, dtype=np.float64), last, axis=1)[:, 0], np.nan)
    fell = status >= st.STALL
    robot = params.robot
    weight = np.asarray(robot.total_mass, dtype=np.float64) * np.asarray(robot.gravity, dtype=np.float64)
    work = getattr(result, "actuator_work", None)
    work = np.full(status.shape, np.nan) if work is None else np.asarray(work, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        return {
            "status": np.array([st.name(s) for s in status], dtype=object),
            "status_code": status,
            "success": status == st.COMPLETED,
            "cycles": cycles,
            "fall_cycle": np.ma.masked_array(cycles + 1, mask=~fell),
            "fall_cause": np.ma.masked_array(np.array([st.name(s) for s in status], dtype=object), mask=~fell),
            "u_f_min": u_f_min,
            "u_f_final": u_f_final,
            "speed_reference": np.full(status.shape, "u_fd" if has_target_speed else "own_mean", dtype=object),
            "u_ref": u_ref,
            "u_f_error_rms": err,
            "u_f_error_rel": err / u_ref,
            "distance": distance,
            "walk_time": walk_time,
            "mean_speed": np.where(any_cycle, distance / walk_time, np.nan),
            "sim_time": np.asarray(result.time, dtype=np.float64),
            "max_penetration": np.asarray(result.max_penetration, dtype=np.float64),
            "actuator_work": work,
            "cost_of_transport": work / (weight * distance),
        }


def ground_summary(terrain: Any) -> dict[str, np.ndarray]:
    """``GROUND_COLUMNS`` of a stacked (walks first) ``Terrain``, padding entries left out."""
    units = np.asarray(terrain.unit_start) < REAL
    start, end = np.asarray(terrain.pothole_start), np.asarray(terrain.pothole_end)
    holes = start < REAL
    return {
        "ground.pothole_count": holes.sum(axis=1).astype(np.int32),
        "ground.max_pothole_width": np.max(end - start, axis=1, where=holes, initial=0.0),
        "ground.min_stiffness": np.where(units, np.asarray(terrain.unit_stiffness), np.inf).min(axis=1),
        "ground.min_damping": np.where(units, np.asarray(terrain.unit_damping), np.inf).min(axis=1),
    }


def _arrow(values: Any, type_: pa.DataType) -> pa.Array:
    if isinstance(values, np.ma.MaskedArray):
        return pa.array(values.data, type=type_, mask=np.ma.getmaskarray(values))
    return pa.array(values, type=type_)


def run_chunk(plan: Plan, chunk: Chunk, cfg: SimConfig, sharding, metadata: dict) -> pa.Table:
    """Simulate one chunk (padded to ``compiled_size``) and return its rows as an Arrow table."""
    spec = plan.spec
    points = [spec.point(i) for i in chunk.walks]
    policy, host = plan.policies[chunk.group], plan.batches[chunk.index]
    n = len(chunk.walks)
    n_dev = 1 if sharding is None else len(jax.local_devices())
    pad = compiled_size(plan.chunk_size, n_dev) - n
    batch = jax.tree.map(lambda x: jnp.asarray(np.concatenate([x, np.repeat(x[-1:], pad, axis=0)])), host)
    if sharding is not None:
        batch = jax.device_put(batch, sharding)
    result = simulate_batch(batch, policy, cfg, max_cycles=spec.max_cycles, max_time=spec.max_time, validate=False)
    result = jax.tree.map(lambda x: np.asarray(x)[:n], jax.device_get(result))
    entry = points[0].get("controller", spec.controller)
    outs = outcomes(result, host, registry.controller(entry["name"]).commands_speed(policy))
    columns = {"walk_index": pa.array(chunk.walks, type=pa.int64())}
    for path, type_ in plan.column_types.items():
        columns[path] = pa.array(_param_column(spec, points, host, path), type=type_)
    for name, values in ground_summary(host.terrain).items():
        columns[name] = pa.array(values, type=GROUND_COLUMNS[name][0])
    for name, (type_, _, _) in OUTCOMES.items():
        if name != "walk_index":
            columns[name] = _arrow(outs[name], type_)
    table = pa.table(columns)
    return table.replace_schema_metadata({store.METADATA_KEY: json.dumps(metadata, sort_keys=True).encode()})


def _git_revision() -> str:
    root = os.path.dirname(os.path.abspath(__file__))  # git finds the checkout from inside the package
    try:
        out = subprocess.run(["git", "-C", root, "describe", "--always", "--dirty"], capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.TimeoutExpired):
        return "unknown"
    return out.stdout.strip() if out.returncode == 0 else "unknown"


def _versions() -> dict[str, str]:
    import jaxlib

    return {
        "afcjax": importlib.metadata.version("afcjax"), "jax": jax.__version__, "jaxlib": jaxlib.__version__,
        "numpy": np.__version__, "pyarrow": pa.__version__, "python": platform.python_version(),
    }


def _device() -> dict[str, Any]:
    devices = jax.local_devices()
    return {"platform": devices[0].platform, "kind": devices[0].device_kind, "count": len(devices)}


def sweep_metadata(plan: Plan, max_walks: int | None) -> dict[str, Any]:
    """Provenance of a sweep (also the Parquet schema metadata of every chunk)."""
    spec = plan.spec
    return {
        "spec_hash": spec.hash, "spec_name": spec.name, "n_walks": plan.n_walks, "max_walks": max_walks,
        "chunk_size": plan.chunk_size, "n_chunks": len(plan.chunks), "n_programs": plan.n_groups,
        "precision": spec.precision, "max_cycles": spec.max_cycles, "max_time": spec.max_time, "dt": spec.dt,
        "contact_model": spec.contact_model, "contact_onset": spec.contact_onset, "versions": _versions(), "device": _device(),
        "git_revision": _git_revision(), "actuator_work_available": "actuator_work" in WalkResult._fields,
    }


def _precision(spec: Spec):
    if spec.precision == "float64":
        return float64()
    if jax.config.jax_enable_x64:
        raise SpecError("sweep.precision = 'float32' but JAX_ENABLE_X64 is on; unset it or use 'float64'")
    return contextlib.nullcontext()


def _sharding():
    """Sharding of a chunk's leading (walk) axis over a 1-D mesh of the local devices; None for one device."""
    devices = jax.local_devices()
    if len(devices) == 1:
        return None
    mesh = jax.sharding.Mesh(np.array(devices), ("walks",))
    return jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("walks"))


def compiled_size(chunk_size: int, n_devices: int) -> int:
    """Walks per compiled call: each device's share of a chunk padded to a multiple of ``LANES``.

    XLA's CPU code rounds differently in walks that fall outside full SIMD
    vectors (float32: a batch of 12 differs from 8 or 16 in the 6th digit),
    so every device always sees whole vectors; on a given device count rows
    are then the same bit for bit for any chunk size. Across device counts
    the sharded program rounds differently (float32: ~1e-4 relative in u_f
    over 3 cycles); statuses agree, floats only to rounding.
    """
    per_device = -(-chunk_size // n_devices)
    return n_devices * (-(-per_device // LANES) * LANES)


def default_chunk_size(n_walks: int) -> int:
    """The walks in equal chunks of at most ``DEFAULT_MAX_CHUNK`` (900 walks: 4 of 225, not 256 + 256 + 256 + 132,
    so padding to whole chunks costs less)."""
    n_chunks = -(-n_walks // DEFAULT_MAX_CHUNK)
    return -(-n_walks // n_chunks)


def _settings(spec: Spec, out_dir: str, chunk_size, max_walks, resume: bool):
    """(manifest or None, chunk_size, max_walks) after the resume checks."""
    existing = store.read_manifest(out_dir)
    if existing is None:
        stale = store.chunk_files(out_dir)
        if stale:  # the documented reader, pyarrow.parquet.read_table(DIR/results), would mix them in
            raise SpecError(f"{out_dir!r} holds {len(stale)} result chunk(s) but no manifest.json (a foreign or "
                            f"damaged sweep); remove {os.path.join(out_dir, store.RESULTS)!r} or use a new --out")
        n = spec.n_walks if max_walks is None else min(spec.n_walks, max_walks)
        return None, chunk_size or default_chunk_size(n), max_walks
    if not resume:
        raise SpecError(f"{out_dir!r} already holds a sweep (manifest.json); pass --resume to continue it")
    if existing["spec_hash"] != spec.hash:
        raise SpecError(
            f"cannot resume {out_dir!r}: the spec changed (hash {spec.hash[:12]} vs {existing['spec_hash'][:12]} "
            "in the manifest); use a new --out"
        )
    meta = existing["metadata"]
    for name, given in (("chunk_size", chunk_size), ("max_walks", max_walks)):
        if given is not None and given != meta[name]:
            raise SpecError(f"cannot resume {out_dir!r} with --{name.replace('_', '-')} {given}: it was {meta[name]}")
    return existing, meta["chunk_size"], meta["max_walks"]


def run_sweep(
    spec: Spec,
    out_dir: str,
    *,
    chunk_size: int | None = None,
    max_walks: int | None = None,
    resume: bool = False,
    jobs: int = 1,
    progress: TextIO | None = None,
) -> dict[str, Any]:
    """Run (or resume) ``spec`` into ``out_dir``; returns the final manifest.

    Every check (spec, parameters, resume compatibility, chunk size vs
    devices) runs before the first simulation and raises ``SpecError``.
    ``jobs``: processes that build the walks (``make_plan``); rows do not depend on it.
    ``progress``: where the progress lines go (default: ``sys.stderr`` at call time).
    """
    progress = sys.stderr if progress is None else progress
    created = not os.path.isdir(out_dir)
    if created and resume:
        raise SpecError(f"nothing to resume: {out_dir!r} does not exist (drop --resume to start the sweep)")
    os.makedirs(out_dir, exist_ok=True)
    holder = store.acquire_lock(out_dir)  # one sweep per folder: a second start or --resume waits for none
    if holder is not None:
        raise SpecError(f"{out_dir!r} is in use by a running sweep (pid {holder}, {store.LOCK}); wait for it or "
                        "use another --out")
    try:
        return _run_locked(spec, out_dir, chunk_size, max_walks, resume, jobs, progress)
    except BaseException:
        if created and store.read_manifest(out_dir) is None:  # refused before any result: leave nothing behind
            store.release_lock(out_dir)
            shutil.rmtree(out_dir, ignore_errors=True)
        raise
    finally:
        store.release_lock(out_dir)


def _run_locked(spec, out_dir, chunk_size, max_walks, resume, jobs, progress) -> dict[str, Any]:
    with _precision(spec):
        manifest, chunk_size, max_walks = _settings(spec, out_dir, chunk_size, max_walks, resume)
        sharding = _sharding()
        t0 = time.perf_counter()
        plan = make_plan(spec, chunk_size, max_walks, jobs)
        plan_s = time.perf_counter() - t0
        progress.write(f"planned {plan.n_walks} walks ({len(plan.chunks)} chunks, {plan.n_groups} program(s)) "
                       f"in {plan_s:.1f} s\n")
        metadata = sweep_metadata(plan, max_walks)
        if manifest is None:
            manifest = {
                "format": store.FORMAT, "spec_hash": spec.hash, "spec": spec.raw, "spec_folder": spec.folder,
                "metadata": metadata,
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
                                        {str(c): store.file_digest(store.chunk_path(out_dir, c)) for c in completed})
        manifest["completed"] = sorted(completed)
        todo = [c for c in plan.chunks if c.index not in completed]
        manifest["sessions"].append({"device": metadata["device"], "chunks_todo": len(todo), "plan_s": plan_s})
        store.write_manifest(out_dir, manifest)
        cfg = SimConfig(dt=spec.dt, contact_model=spec.contact_model, contact_onset=spec.contact_onset)
        if not todo:
            progress.write(f"{out_dir!r} is already complete: {plan.n_walks} walks; nothing to run\n")
        bar = Progress(plan.n_walks, done=plan.n_walks - sum(len(c.walks) for c in todo), stream=progress) if todo else None
        for chunk in todo:
            checksums[str(chunk.index)] = store.write_chunk(out_dir, chunk.index,
                                                           run_chunk(plan, chunk, cfg, sharding, metadata))
            completed.add(chunk.index)
            manifest["completed"] = sorted(completed)
            store.write_manifest(out_dir, manifest)
            bar.update(len(chunk.walks))
        if bar is not None:
            bar.close()
        index = np.asarray(store.read_results(out_dir)["walk_index"])
        if not np.array_equal(index, np.arange(plan.n_walks)):
            raise RuntimeError(f"sweep in {out_dir!r} has {index.size} rows, not walks 0..{plan.n_walks - 1} once each")
        manifest["sessions"][-1].update(wall_s=bar.elapsed if bar else 0.0, walks_per_s=bar.rate if bar else 0.0)
        manifest["complete"] = True
        store.write_manifest(out_dir, manifest)
    return manifest
