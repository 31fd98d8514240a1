"""Batched and single walks: validation at the boundary, then one jitted call.

Functions in ``afcjax.sim.walk`` simulate one walk; here they are ``vmap``ped over
a leading batch axis of every leaf of ``WalkParams`` (build such trees with
``stack`` or ``broadcast``). Swept values are leaves, so a new batch of values
with the same shapes reuses the compiled program.
"""
from __future__ import annotations

import functools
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
from afcjax.sim.walk import walk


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


@functools.partial(jax.jit, static_argnames=("run",))
def _walk_many(params, run: RunConfig):
    return jax.vmap(functools.partial(walk, run=run))(params)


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
) -> WalkResult:
    """Run a batch of walks in one jitted, vmapped call.

    Every leaf of ``params`` carries a leading batch axis (``stack`` /
    ``broadcast``). A NaN or a fall in one walk is that walk's status; the
    others are unaffected. ``throw``: raise ``WalkFailure`` naming the walks that did not complete;
    ``progress``: as in ``simulate``, called once per chunk of steps for the whole batch.
    """
    batch_size(params)
    run = RunConfig(policy, cfg, max_cycles, max_time, trajectory_every, progress is not None)
    return _run(_walk_many, params, run, validate, throw, progress)


def _run(jitted, params: WalkParams, run: RunConfig, validate: bool, throw: bool, progress) -> WalkResult:
    """Validate, run ``jitted`` (``_walk_one`` / ``_walk_many``) under the progress listener, raise on failure."""
    if validate:
        params.validate()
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
