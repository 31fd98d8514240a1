"""Batched and single walks: validation at the boundary, then one jitted call.

Functions in ``afcjax.sim.walk`` simulate one walk; here they are ``vmap``ped over
a leading batch axis of every leaf of ``WalkParams`` (build such trees with
``stack`` or ``broadcast``). Swept values are leaves, so a new batch of values
with the same shapes reuses the compiled program.
"""
from __future__ import annotations

import functools
import os
from typing import Any, Callable, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from afcjax.control.policy import FixedGait
from afcjax.physics.config import SimConfig
from afcjax.sim import status as st
from afcjax.sim.records import WalkResult
from afcjax.sim.types import RunConfig, WalkParams
from afcjax.sim.reporting import reporting
from afcjax.sim.walk import walk, walk_batch
from afcjax.validation import ParameterError


def stack(trees: Sequence[Any]) -> Any:
    """Stack PyTrees of identical structure along a new leading axis."""
    return jax.tree.map(lambda *xs: jnp.stack([jnp.asarray(x) for x in xs]), *trees)


def broadcast(tree: Any, n: int) -> Any:
    """Repeat every leaf of ``tree`` ``n`` times along a new leading axis."""
    return jax.tree.map(lambda x: jnp.broadcast_to(jnp.asarray(x), (n,) + jnp.shape(x)), tree)


def batch_size(tree: Any) -> int:
    """Leading-axis size shared by every leaf of a batched tree."""
    sizes = {int(np.shape(x)[0]) for x in jax.tree.leaves(tree)}
    if len(sizes) != 1:
        raise ValueError(f"batched parameters must share one leading axis size; got sizes {sorted(sizes)}")
    return sizes.pop()


def unstack(tree: Any, i: int) -> Any:
    """Element ``i`` of a batched tree."""
    return jax.tree.map(lambda x: x[i], tree)


@functools.partial(jax.jit, static_argnames=("run",))
def _walk_one(params, run: RunConfig):
    return walk(params, run)


def over_local_devices(batched_fn: Callable) -> Callable:
    """``batched_fn`` (PyTree with a leading batch axis -> the same) split along the batch over the local
    devices (``shard_map``: each device runs its share on its own, no communication), the batch padded
    with copies of its last entry to a multiple of their number and the padding dropped from the result.
    XLA runs one program on one CPU core, so several CPU devices (``use_cpu_cores``) are how a batch uses
    every core. One device, or a batch smaller than their number: ``batched_fn`` itself."""
    def split(tree):
        devices = jax.local_devices()
        size = batch_size(tree)
        if len(devices) == 1 or size < len(devices):
            return batched_fn(tree)
        pad = -size % len(devices)
        padded = jax.tree.map(lambda x: jnp.concatenate([x, jnp.repeat(x[-1:], pad, axis=0)]), tree) if pad else tree
        spec = jax.sharding.PartitionSpec("walks")
        sharded = jax.shard_map(batched_fn, mesh=jax.sharding.Mesh(np.array(devices), ("walks",)), in_specs=spec,
                                out_specs=spec, check_vma=False)
        return jax.tree.map(lambda x: x[:size], sharded(padded))

    return split


@functools.partial(jax.jit, static_argnames=("run",))
def _walk_many(params, run: RunConfig):
    """``walk_batch`` over the local devices (``over_local_devices``)."""
    return over_local_devices(functools.partial(walk_batch, run=run))(params)


def use_cpu_cores(n: int | None = None) -> int:
    """Split the host CPU into ``n`` XLA devices, so that ``simulate_batch`` runs a batch on all of them
    (XLA runs one program on one CPU core); returns the number of CPU devices in force.

    Call it before the first JAX computation; the command-line tools do (``afcjax --cpu-devices``).
    ``n = None``: every core (``os.cpu_count()``), or, once JAX has started, whatever count it started
    with. An explicit ``n`` that JAX has already started without raises RuntimeError naming the count
    in force. GPU runs are unaffected (the GPU stays the default device).
    """
    if n is not None and int(n) < 1:
        raise ParameterError(f"cpu devices must be >= 1; got {n}")
    wanted = (os.cpu_count() or 1) if n is None else int(n)
    try:
        jax.config.update("jax_num_cpu_devices", wanted)
    except RuntimeError as err:  # the backend has started: its count is fixed
        in_force = len(jax.devices("cpu"))
        if n is not None and in_force != wanted:
            raise RuntimeError(f"use_cpu_cores({n}): JAX has already started with {in_force} CPU devices; call "
                               f"it before the first JAX computation") from err
        return in_force
    return wanted


class WalkFailure(RuntimeError):
    """Raised by ``simulate(..., throw=True)`` when a walk ends in anything but COMPLETED."""


def simulate(
    params: WalkParams,
    policy: Any = FixedGait(),
    cfg: SimConfig = SimConfig(),
    *,
    max_cycles: int = 30,
    max_time: float = 20.0,
    trajectory_every: int = 0,
    validate: bool = True,
    throw: bool = False,
    progress: Callable[[int, int], None] | None = None,
) -> WalkResult:
    """Validate ``params`` and run one jitted walk (``afcjax.sim.walk.walk`` with a ``RunConfig``).

    ``throw``: raise ``WalkFailure`` with the status's message when the walk does not complete (like
    Diffrax's ``throw``); by default the status is returned and nothing raises. ``progress``: called on
    the host as ``progress(chunks_done, n_chunks)`` while the walk runs (``afcjax.io.progress.ChunkProgress``
    draws a bar); it compiles a program with the callback, once.
    """
    run = RunConfig(policy, cfg, max_cycles, max_time, trajectory_every, progress is not None)
    return _run(_walk_one, params, run, validate, throw, progress)


def simulate_batch(
    params: WalkParams,
    policy: Any = FixedGait(),
    cfg: SimConfig = SimConfig(),
    *,
    max_cycles: int = 30,
    max_time: float = 20.0,
    trajectory_every: int = 0,
    validate: bool = True,
    throw: bool = False,
    progress: Callable[[int, int], None] | None = None,
    fused_kernels: bool = False,
) -> WalkResult:
    """Run a batch of walks in one jitted call (``walk_batch``, over every local device).

    Every leaf of ``params`` carries a leading batch axis (``stack`` /
    ``broadcast``). A NaN or a fall in one walk is that walk's status; the
    others are unaffected. ``throw``: raise ``WalkFailure`` naming the walks that did not complete;
    ``progress``: as in ``simulate``, called once per chunk of steps for the whole batch;
    ``fused_kernels``: the ordinary steps in GPU kernels (``RunConfig``).
    """
    batch_size(params)
    run = RunConfig(policy, cfg, max_cycles, max_time, trajectory_every, progress is not None, fused_kernels)
    return _run(_walk_many, params, run, validate, throw, progress)


def _run(jitted, params: WalkParams, run: RunConfig, validate: bool, throw: bool, progress) -> WalkResult:
    """Validate, run ``jitted`` (``_walk_one`` / ``_walk_many``) under the progress listener, raise on failure."""
    if validate:
        params.validate(run.sim)
    if progress is None:
        result = jitted(params, run)
    else:
        with reporting(progress):
            result = jax.block_until_ready(jitted(params, run))
    if throw:
        _raise_failures(result, batched=jitted is _walk_many)
    return result


def _raise_failures(result: WalkResult, batched: bool) -> None:
    codes = np.atleast_1d(np.asarray(result.status))
    cycles = np.atleast_1d(np.asarray(result.cycles))
    failed = np.flatnonzero(codes != st.COMPLETED)
    if failed.size == 0:
        return
    lines = [f"{'walk ' + str(i) + ': ' if batched else ''}{st.name(codes[i])} in cycle {int(cycles[i]) + 1} "
             f"(1-based): {st.message(codes[i])}" for i in failed[:5]]
    more = f"; and {failed.size - 5} more" if failed.size > 5 else ""
    head = f"{failed.size} of {codes.size} walks did not complete: " if batched else "the walk did not complete: "
    raise WalkFailure(head + "; ".join(lines) + more)
