"""Batched and single walks: validation at the boundary, then one jitted call.

Functions in ``afcjax.sim.walk`` simulate one walk; here they are ``vmap``ped over
a leading batch axis of every leaf of ``WalkParams`` (build such trees with
``stack`` or ``broadcast``). Swept values are leaves, so a new batch of values
with the same shapes reuses the compiled program.
"""
from __future__ import annotations

import functools
from typing import Any, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from afcjax.control.policy import FixedGait
from afcjax.physics.config import SimConfig
from afcjax.sim.walk import WalkParams, WalkResult, walk
from afcjax.validation import ParameterError, check_range

_STATIC = ("policy", "cfg", "max_cycles", "max_time", "trajectory_every")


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


@functools.partial(jax.jit, static_argnames=_STATIC)
def _walk_one(params, policy, cfg, max_cycles, max_time, trajectory_every):
    return walk(params, policy, cfg, max_cycles=max_cycles, max_time=max_time, trajectory_every=trajectory_every)


@functools.partial(jax.jit, static_argnames=_STATIC)
def _walk_many(params, policy, cfg, max_cycles, max_time, trajectory_every):
    one = functools.partial(
        walk, policy=policy, cfg=cfg, max_cycles=max_cycles, max_time=max_time, trajectory_every=trajectory_every
    )
    return jax.vmap(one)(params)


def simulate(
    params: WalkParams,
    policy: Any = FixedGait(),
    cfg: SimConfig = SimConfig(),
    *,
    max_cycles: int = 30,
    max_time: float = 20.0,
    trajectory_every: int = 0,
    validate: bool = True,
) -> WalkResult:
    """Validate ``params`` and run one jitted walk (see ``afcjax.sim.walk.walk``)."""
    return _run(_walk_one, params, policy, cfg, max_cycles, max_time, trajectory_every, validate)


def simulate_batch(
    params: WalkParams,
    policy: Any = FixedGait(),
    cfg: SimConfig = SimConfig(),
    *,
    max_cycles: int = 30,
    max_time: float = 20.0,
    trajectory_every: int = 0,
    validate: bool = True,
) -> WalkResult:
    """Run a batch of walks in one jitted, vmapped call.

    Every leaf of ``params`` carries a leading batch axis (``stack`` /
    ``broadcast``). A NaN or a fall in one walk is that walk's status; the
    others are unaffected.
    """
    batch_size(params)
    return _run(_walk_many, params, policy, cfg, max_cycles, max_time, trajectory_every, validate)


MAX_CYCLES_LIMIT = 100_000  # cycles: the record buffers are (max_cycles,) per walk
MAX_TIME_LIMIT = 1e5  # s


def _is_count(value) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool)


def check_run_settings(max_cycles, max_time, trajectory_every) -> None:
    """Reject run settings that cannot make a walk (static arguments, checked before compiling)."""
    if not _is_count(max_cycles) or not 1 <= max_cycles <= MAX_CYCLES_LIMIT:
        raise ParameterError(f"max_cycles must be an integer in [1, {MAX_CYCLES_LIMIT}]; got {max_cycles!r}")
    if not _is_count(trajectory_every) or trajectory_every < 0:
        raise ParameterError(f"trajectory_every must be an integer >= 0 (0 = no trajectory); got {trajectory_every!r}")
    check_range("max_time", max_time, 0.0, MAX_TIME_LIMIT, unit="s", lo_open=True)


def _run(jitted, params, policy, cfg, max_cycles, max_time, trajectory_every, validate) -> WalkResult:
    check_run_settings(max_cycles, max_time, trajectory_every)
    if validate:
        params.validate()
    return jitted(params, policy, cfg, max_cycles, float(max_time), trajectory_every)
