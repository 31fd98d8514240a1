"""A sweep's chunks as Ray tasks (``afcjax sweep SPEC --out DIR --engine ray``; ``pip install "afcjax[ray]"``).

The driver (the process running ``run_sweep``) plans as always, then submits
each chunk still to do as one Ray task, which runs ``run_chunk`` in a worker
process and returns the chunk's Arrow table. The driver writes every returned
table through the store itself, in completion order (``ray.wait``), so only
one process ever writes the chunk files and the manifest, and the manifest
stays the single record of what is done. At most ``WINDOW`` tasks per slot of
the cluster are in flight, so the chunks' parameters enter the object store a
few at a time, not the whole plan at once.

Worker processes. A task asks for ``cpus_per_task`` CPUs and ``gpus_per_task``
GPUs; its runtime environment sets ``JAX_NUM_CPU_DEVICES = cpus_per_task``
before JAX starts in the worker (so a CPU worker splits its CPUs into that many
XLA devices, as ``afcjax --cpu-devices N`` does) and, without GPUs,
``JAX_PLATFORMS=cpu``; Ray starts workers of their own for that environment.
The task checks the device count it got and runs under the sweep's precision.
Rows are bit-identical to a single-process run with the same per-process
device count and chunk size (``afcjax --cpu-devices N sweep ... --chunk-size C``;
across device counts they agree to rounding, see
``afcjax.sweep.plan.compiled_size``), whichever worker ran which chunk. Each chunk's Parquet metadata names the worker that computed
it (``worker``: host, pid, Ray node) and its ``device``; a worker whose package
versions differ from the driver's (``run.versions``: the packages, and a digest of the installed afcjax's
files, so a node running other code of the same version number is caught too) stops the sweep before its
chunk is written.

Faults. A worker process or node that dies mid-task is retried by Ray up to
``MAX_RETRIES`` times (that chunk only); an exception inside a task is not
retried (``retry_exceptions=False``) and, like a task out of retries, raises
``TaskFailed`` naming the chunk. Chunks written before stay recorded, so
``--resume`` continues; a killed driver takes its tasks with it and
``--resume`` finishes from the manifest. A Ray instance the driver started for
itself (no ``--address``) dies with it, agents included, even under ``kill -9``
(``afcjax.sweep.reaper``, Linux).
"""
from __future__ import annotations

import dataclasses
import itertools
import logging
import os
import socket
import time
from typing import Any, Callable, Iterator

import jax
import pyarrow as pa
import ray

from afcjax.physics.config import SimConfig
from afcjax.sweep import reaper, run
from afcjax.sweep.plan import Chunk, Plan
from afcjax.sweep.run import TaskFailed
from afcjax.validation import ParameterError

MAX_RETRIES = 3  # Ray retries of a task whose worker process or node died
WINDOW = 2  # tasks in flight per slot (a slot: the CPUs or GPUs of one task in the cluster), at least 2 in all


def _worker() -> dict[str, Any]:
    """Who runs this task: host, pid, Ray node id, its scheduling niceness, JAX devices and package versions."""
    return {"host": socket.gethostname(), "pid": os.getpid(), "node": ray.get_runtime_context().get_node_id(),
            "niceness": os.nice(0), "device": run.device(), "versions": run.versions()}


def _run_task(shared: Plan, chunk: Chunk, batch: Any, cfg: SimConfig, metadata: dict, devices: int):
    """One chunk in a worker: ``run_chunk`` on the ``devices`` local devices the task was given; returns (its
    table, ``_worker()`` with ``run_s``, the seconds in ``run_chunk``: the compilation or cache load of the
    worker's first chunk included). ``shared``: the plan without its batches (one object for every task)."""
    worker = _worker()
    if worker["device"]["count"] != devices:
        raise RuntimeError(f"worker {worker['host']} pid {worker['pid']}: JAX has {worker['device']['count']} "
                           f"{worker['device']['platform']} device(s), the task expects {devices} (JAX started "
                           "before the task's JAX_NUM_CPU_DEVICES took effect?)")
    plan = dataclasses.replace(shared, batches={chunk.index: batch})
    chunk_metadata = dict(metadata, device=worker["device"], worker={k: worker[k] for k in ("host", "pid", "node")})
    t0 = time.perf_counter()
    with run.precision(plan.spec):
        table = run.run_chunk(plan, chunk, cfg, chunk_metadata)
    return table, worker | {"run_s": time.perf_counter() - t0}


class RayEngine:
    """Chunks as Ray tasks (module docstring). ``address``: a running cluster (``host:port`` of its head, or ``auto``
    for the one ``ray start`` began on this machine or ``RAY_ADDRESS``); None starts a Ray instance on this
    machine for the run. ``cpus_per_task`` >= 1, ``gpus_per_task`` >= 0 (integers): the
    resources of one task; the task's JAX devices are its GPUs, else that many CPU devices."""

    def __init__(self, address: str | None = None, cpus_per_task: int = 1, gpus_per_task: int = 0):
        if not isinstance(cpus_per_task, int) or cpus_per_task < 1:
            raise ParameterError(f"--cpus-per-task must be an integer >= 1; got {cpus_per_task!r}")
        if not isinstance(gpus_per_task, int) or gpus_per_task < 0:
            raise ParameterError(f"--gpus-per-task must be an integer >= 0; got {gpus_per_task!r}")
        self.address, self.cpus_per_task, self.gpus_per_task = address, cpus_per_task, gpus_per_task
        self._workers: dict[str, dict[str, Any]] = {}
        self._platforms = None
        self._reaper = None  # afcjax.sweep.reaper's process, for a Ray instance started here

    def __enter__(self) -> "RayEngine":
        self._platforms = jax.config.jax_platforms
        jax.config.update("jax_platforms", "cpu")  # the driver only plans: it never takes a GPU the tasks need
        before = None if self.address else reaper.children()
        try:
            ray.init(address=self.address or "local", include_dashboard=False, logging_level=logging.WARNING,
                     **self._local_config())
        except ConnectionError as exc:  # also ray.exceptions.AuthenticationError
            jax.config.update("jax_platforms", self._platforms)
            where = f"--address {self.address!r}" if self.address else "a local Ray instance"
            raise ParameterError(f"--engine ray: cannot connect to {where}: {exc}") from None
        self._reaper = None if self.address else reaper.watch(before)  # the instance dies with this process
        return self

    def _local_config(self) -> dict[str, Any]:
        """Settings of the Ray instance started for the run (none when joining a cluster: its ``ray start``
        set them). Workers at the driver's niceness (``worker_niceness`` 0: Ray adds it to the niceness its
        raylet inherited): Ray's default of 15 hands the CPU to the driver and Ray's own processes whenever
        they run, which on a few cores slows every chunk (benchmarks/RESULTS.md, "Ray's worker niceness").
        ``RAY_worker_niceness`` in the environment is left to decide."""
        if self.address or "RAY_worker_niceness" in os.environ:
            return {}
        return {"_system_config": {"worker_niceness": 0}}

    def __exit__(self, *exc) -> None:
        ray.shutdown()
        reaper.stop(self._reaper)
        self._reaper = None
        jax.config.update("jax_platforms", self._platforms)

    def describe(self) -> dict[str, Any]:
        """The session's record: the engine, its task resources and the worker processes seen so far (each with
        its chunks and ``busy_s``, its seconds in ``run_chunk``)."""
        return {"name": "ray", "address": self.address or "local", "cpus_per_task": self.cpus_per_task,
                "gpus_per_task": self.gpus_per_task, "max_retries": MAX_RETRIES, "workers": dict(self._workers)}

    def _slots(self) -> int:
        """Tasks the cluster can run at once now (autoscaling clusters grow)."""
        resources = ray.cluster_resources()
        cpus = int(resources.get("CPU", 0) // self.cpus_per_task)
        return min(cpus, int(resources.get("GPU", 0) // self.gpus_per_task)) if self.gpus_per_task else cpus

    def chunks(self, plan: Plan, todo: list[Chunk], cfg: SimConfig, metadata: dict,
               detail: Callable[[str], None] | None) -> Iterator[tuple[Chunk, pa.Table]]:
        if not todo:
            return
        devices = self.gpus_per_task or self.cpus_per_task
        env = {"JAX_NUM_CPU_DEVICES": str(self.cpus_per_task)} | ({} if self.gpus_per_task else {"JAX_PLATFORMS": "cpu"})
        task = ray.remote(_run_task).options(
            num_cpus=self.cpus_per_task, num_gpus=self.gpus_per_task, max_retries=MAX_RETRIES,
            retry_exceptions=False, runtime_env={"env_vars": env})
        shared = ray.put(dataclasses.replace(plan, batches={}))
        queue, pending = iter(todo), {}

        def submit() -> None:
            for chunk in itertools.islice(queue, max(0, max(2, WINDOW * self._slots()) - len(pending))):
                pending[task.remote(shared, chunk, plan.batches[chunk.index], cfg, metadata, devices)] = chunk

        submit()
        detail(f"{len(todo)} chunk(s) for Ray, {self._slots()} task slot(s) now; each worker compiles first")
        try:
            while pending:
                (ready,), _ = ray.wait(list(pending), num_returns=1)
                chunk = pending.pop(ready)
                try:
                    table, worker = ray.get(ready)
                except ray.exceptions.RayError as exc:
                    raise TaskFailed(f"chunk {chunk.index} (walks {chunk.walks[0]}-{chunk.walks[-1]}) failed on Ray "
                                     f"({type(exc).__name__}; a dead worker is retried {MAX_RETRIES} times): "
                                     f"{exc}") from None
                self._check(chunk, worker, metadata["versions"])
                submit()
                yield chunk, table
        finally:
            for ref in pending:  # an error, or the caller stopped: free the cluster
                ray.cancel(ref, force=True)

    def _check(self, chunk: Chunk, worker: dict[str, Any], driver: dict[str, str]) -> None:
        """Record the worker; ``TaskFailed`` if its package versions differ from the driver's."""
        differ = {k: (v, worker["versions"].get(k)) for k, v in driver.items() if worker["versions"].get(k) != v}
        if differ:
            raise TaskFailed(f"chunk {chunk.index} ran on worker {worker['host']} pid {worker['pid']} whose versions "
                             "differ from this process's (here, there): "
                             + ", ".join(f"{k} {a} vs {b}" for k, (a, b) in differ.items())
                             + "; install the same afcjax and packages on every node")
        name = f"{worker['host']}:{worker['pid']}"
        seen = self._workers.setdefault(name, {"node": worker["node"], "niceness": worker["niceness"],
                                               "device": worker["device"], "chunks": 0, "busy_s": 0.0})
        seen["chunks"] += 1
        seen["busy_s"] += worker["run_s"]
