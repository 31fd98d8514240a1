"""Sensitivities of per-walk outcomes to parameters, by forward-mode autodiff and by central differences.

A parameter is a dotted path into ``WalkParams`` (``terrain.unit_stiffness``,
``terrain.pothole_end``, ...) and a perturbation ``delta`` of it, either
multiplicative (``log=True``: leaf * exp(delta), so d/d delta = d/d log p) or
additive (leaf + delta). ``derivatives`` evaluates d outcome / d delta at
delta = 0 in one forward-mode pass (``jax.jacfwd``); ``central_differences`` the
same from [f(+h) - f(-h)] / 2h, so the two can be checked against each other
with exactly the same perturbation. Both take one walk's ``outcome(params)``
and a batched ``WalkParams``, ``vmap`` over it and compile the whole batch as
one program (``jax.jit``): run eagerly, every ``lax.scan`` of the walk was
compiled on its own at each call (notebook 3 spent minutes compiling). Each
call compiles afresh (its ``outcome`` is a new function), so pass the whole
batch to one call rather than calling once per walk.
"""
from __future__ import annotations

import dataclasses
from typing import Callable, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from afcjax.tune.space import leaf_at, replace_at


@dataclasses.dataclass(frozen=True)
class Direction:
    """A perturbation of the leaf at ``path``: leaf * exp(delta) (``log``) or leaf + delta; ``mask`` (the
    leaf's shape, or None = all) picks which entries move."""

    path: str
    log: bool = False
    mask: Sequence[float] | None = None

    def apply(self, params, delta):
        parts = self.path.split(".")
        leaf = leaf_at(params, parts, self.path)
        mask = jnp.ones_like(leaf) if self.mask is None else jnp.asarray(self.mask, leaf.dtype)
        moved = leaf * jnp.exp(delta * mask) if self.log else leaf + delta * mask
        return replace_at(params, parts, moved)


def _moved(directions, params, deltas):
    """``params`` moved along every direction by its entry of ``deltas`` (D,); a zero delta leaves a leaf
    exactly as it was (leaf * exp(0) = leaf + 0 = leaf)."""
    for d, delta in zip(directions, deltas):
        params = d.apply(params, delta)
    return params


def derivatives(outcome: Callable, params, directions: Sequence[Direction]):
    """(values (B,), derivatives (B, D)) of ``outcome`` over the batch ``params`` along each direction
    (one forward-mode pass with D tangents per walk)."""
    def one(p):
        def moved(deltas):
            value = outcome(_moved(directions, p, deltas))
            return value, value

        slopes, value = jax.jacfwd(moved, has_aux=True)(jnp.zeros(len(directions), jnp.result_type(float)))
        return value, slopes

    return jax.jit(jax.vmap(one))(params)


def central_differences(outcome: Callable, params, directions: Sequence[Direction], step):
    """(B, D) central differences [f(+step) - f(-step)] / (2 step) along each direction; ``step`` a float,
    or a sequence of S steps: (B, D, S), all of them in one compiled program (the step is traced).

    The 2 D S walks of one batch entry are one ``vmap`` of a single trace of ``outcome`` over the rows
    +h e_d and -h e_d (each row moves one direction by one step), so tracing and compiling cost about one
    walk's, not 2 D S."""
    steps = jnp.atleast_1d(jnp.asarray(step, jnp.result_type(float)))  # (S,)
    n = len(directions)

    def one(p, h):  # one walk's parameters, the (S,) steps
        deltas = (h[:, None, None, None] * jnp.array([1.0, -1.0])[:, None, None] * jnp.eye(n)).reshape(-1, n)
        values = jax.vmap(lambda row: outcome(_moved(directions, p, row)))(deltas).reshape(len(h), 2, n)
        return ((values[:, 0] - values[:, 1]) / (2 * h[:, None])).T  # (D, S)

    differences = jax.jit(jax.vmap(one, in_axes=(0, None)))(params, steps)
    return differences if np.ndim(step) else differences[..., 0]
