"""Planning a sweep: every walk built and validated before any simulation, grouped by static
configuration (one compiled program per group) and cut into chunks padded to one compiled size.

Spans of ``PLAN_SPAN`` walks are built as arrays (``afcjax.sweep.columns``: no call per walk; a million random
grounds in seconds, benchmarks/planning.py), in this process or in worker processes (``jobs``); the workers
die with their parent."""
from __future__ import annotations

import concurrent.futures
import contextlib
import dataclasses
import multiprocessing
import os
import signal
import sys
from typing import Any, Callable

import jax
import numpy as np

from afcjax.sweep.columns import SpanBuilder
from afcjax.sweep.outcomes import column_types
from afcjax.sweep.spec import Spec, SpecError


DEFAULT_MAX_CHUNK = 256


PLAN_SPAN = 65536  # walks built per planning task (make_plan): arrays of this length bound its memory


LANES = 8  # walks per SIMD vector we pad to (float32 on AVX2), see compiled_size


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
    stacked on a leading walk axis (NumPy, unpadded; a leaf the same for every walk of its group is a read-only
    ``np.broadcast_to`` view): built once while planning, run as they are.
    """

    spec: Spec
    n_walks: int
    chunk_size: int
    chunks: tuple[Chunk, ...]
    n_groups: int
    column_types: dict
    policies: tuple
    batches: dict


def _build_span(spec: Spec, lo: int, hi: int) -> dict[Any, tuple[list[int], Any]]:
    """``SpanBuilder(spec).build(lo, hi)``: a planning worker's task."""
    return SpanBuilder(spec).build(lo, hi)


def _worker_init(precision: str, parent: int) -> None:
    """Planning worker: build at the sweep's precision (JAX_PLATFORMS=cpu keeps it off the accelerator), die
    with the sweep process ``parent`` (Linux: the kernel sends SIGKILL when it dies, even by kill -9), and end
    quietly on Ctrl-C (the terminal signals the whole process group; the sweep process reports it)."""
    _die_with_parent(parent)
    signal.signal(signal.SIGINT, lambda *_: os._exit(1))
    jax.config.update("jax_enable_x64", precision == "float64")


def _die_with_parent(parent: int) -> None:
    if sys.platform.startswith("linux"):
        import ctypes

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
    """The built spans of PLAN_SPAN walks in order, in this process (jobs = 1) or ``jobs`` spawned ones. A worker
    that dies (killed, out of memory) raises ``BrokenProcessPool``; on any error or Ctrl-C the spans not
    started are dropped, not built."""
    bounds = [(lo, min(lo + PLAN_SPAN, n)) for lo in range(0, n, PLAN_SPAN)]
    if jobs == 1 or len(bounds) == 1:
        builder = SpanBuilder(spec)
        return (builder.build(lo, hi) for lo, hi in bounds)
    pool = concurrent.futures.ProcessPoolExecutor(
        min(jobs, len(bounds)), mp_context=multiprocessing.get_context("spawn"),
        initializer=_worker_init, initargs=(spec.precision, os.getpid()),
    )
    done = False
    try:
        with _cpu_children():  # workers spawn on submission, inside the context
            futures = [pool.submit(_build_span, spec, lo, hi) for lo, hi in bounds]
        spans = [f.result() for f in futures]
        done = True
        return spans
    finally:
        pool.shutdown(wait=done, cancel_futures=True)


MAX_WALKS = 1_000_000  # walks a spec may plan without --max-walks (checked before planning)


def make_plan(spec: Spec, chunk_size: int, max_walks: int | None = None, jobs: int = 1,
              progress: Callable[[int], None] | None = None) -> Plan:
    """Build and validate every walk (``SpecError`` naming the walk and field), group and chunk them;
    ``progress(n)`` after each span of n walks built (None: silent).

    ``jobs`` > 1 builds spans of ``PLAN_SPAN`` walks in that many processes (the same plan; for
    builders without a column form that cost milliseconds a terrain, such as terrain files).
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
        if progress is not None:
            progress(sum(len(indices) for indices, _ in span.values()))
        for key, (indices, batch) in span.items():
            members.setdefault(key, []).extend(indices)
            parts.setdefault(key, []).append(batch)
    chunks, batches = [], {}
    for g, (key, walks) in enumerate(members.items()):
        stacked = jax.tree.map(_concatenate, *parts[key])
        for start in range(0, len(walks), chunk_size):
            batches[len(chunks)] = jax.tree.map(lambda x: x[start : start + chunk_size], stacked)
            chunks.append(Chunk(len(chunks), g, tuple(walks[start : start + chunk_size])))
    policies = tuple(key[0] for key in members)
    return Plan(spec, n, chunk_size, tuple(chunks), len(members), column_types(spec), policies, batches)


def _concatenate(*parts: np.ndarray) -> np.ndarray:
    """The spans' parts of one leaf end to end; parts that all repeat one walk's value (``np.broadcast_to`` views,
    ``columns.broadcast``) stay one view."""
    first = parts[0]
    if len(parts) == 1:
        return first
    if all(p.strides[:1] == (0,) and np.array_equal(p[0], first[0]) for p in parts):
        return np.broadcast_to(first[0], (sum(len(p) for p in parts),) + first.shape[1:])
    return np.concatenate(parts)


def compiled_size(chunk_size: int, n_devices: int) -> int:
    """Walks per compiled call: each device's share of a chunk padded to a multiple of ``LANES``.

    XLA's CPU code rounds differently in walks that fall outside full SIMD
    vectors (float32: a batch of 12 differs from 8 or 16 in the 6th digit),
    so every device always sees whole vectors. Rows are the same bit for bit
    only for the same compiled size and device count: chunks 4 and 8 (both
    compiled as 8 per device) agree bit for bit, but other compiled sizes and
    other device counts round differently (float32, session 12,
    montecarlo-params, 30 cycles: chunk 32 against 256 on 2 devices changed
    the floats of 240 of 256 rows, statuses equal; 1 device against 2 changed
    3 of 256 statuses, on walks at the edge of falling).
    """
    per_device = -(-chunk_size // n_devices)
    return n_devices * (-(-per_device // LANES) * LANES)


def default_chunk_size(n_walks: int) -> int:
    """The walks in equal chunks of at most ``DEFAULT_MAX_CHUNK`` (900 walks: 4 of 225, not 256 + 256 + 256 + 132,
    so padding to whole chunks costs less)."""
    n_chunks = -(-n_walks // DEFAULT_MAX_CHUNK)
    return -(-n_walks // n_chunks)
