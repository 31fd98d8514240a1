"""Building a span of a sweep's walks as arrays: the walks grouped into programs, each group one stacked
``WalkParams`` (NumPy, a leading walk axis) validated on whole columns, the offending walk named.

A spec's axes play three parts (``roles``):

- *choice* axes (``controller``, ``controller.options.*``, ``strategy``, ``terrain.builder`` and any axis with a
  value that is not a number, such as a static ``robot.with_cage``): each distinct combination is built once with
  ``WalkBuilder`` from its first walk, which raises the errors that walk would;
- *terrain* axes (``terrain.args.*``): one terrain per distinct combination (``WalkBuilder.terrain``, cached),
  or, for a builder with a column form (``registry.COLUMN_BUILDERS``) whose argument an axis gives, the
  terrains of the whole column of that argument in one call (the random grounds: every seed at once);
- *leaf* axes (numbers into ``WalkParams``): set as columns (``builder.set_column``).

Leaves the same for every walk of a group are ``np.broadcast_to`` views (no memory per walk). The result is
the stacked per-walk ``WalkBuilder`` output, bit for bit and dtype for dtype (``tests/test_sweep_columns.py``).
"""
from __future__ import annotations

from typing import Any

import jax
import numpy as np

from afcjax.physics.config import SimConfig
from afcjax.sweep import registry
from afcjax.sweep.builder import Setup, WalkBuilder, set_column, set_path
from afcjax.sweep.generators import is_number
from afcjax.sweep.outcomes import cell_value
from afcjax.sweep.spec import ALIASES, Spec, SpecError
from afcjax.validation import ParameterError

CHOICE_PATHS = ("controller", "strategy", "terrain.builder")


def describe(point: dict) -> str:
    """A walk's point for a message: ``path = value, ...``."""
    return ", ".join(f"{k} = {cell_value(v)}" for k, v in point.items())


def roles(spec: Spec) -> tuple[list[int], list[int], list[int]]:
    """(choice, terrain, leaf) axes of ``spec``: positions in ``spec.axes`` (module docstring)."""
    choice, terrain, leaf = [], [], []
    for k, axis in enumerate(spec.axes):
        if axis.path.startswith("terrain.args."):
            terrain.append(k)
        elif (axis.path in CHOICE_PATHS or axis.path.startswith("controller.options.")
              or not all(is_number(v) for v in axis.values)):
            choice.append(k)
        else:
            leaf.append(k)
    return choice, terrain, leaf


def first_seen(rows: list[np.ndarray], n: int) -> tuple[np.ndarray, np.ndarray]:
    """(first, labels) of the distinct rows of the columns ``rows`` (integer arrays of length ``n``): row ``i``
    has label ``labels[i]``, labels numbered in order of first appearance, label l first at ``first[l]``."""
    if not rows:
        return np.zeros(1, np.int64), np.zeros(n, np.int64)
    matrix = np.stack(rows, axis=1)
    _, first, inverse = np.unique(matrix, axis=0, return_index=True, return_inverse=True)
    order = np.argsort(first)
    rank = np.empty_like(order)
    rank[order] = np.arange(order.size)
    return first[order], rank[inverse.reshape(-1)]


def members(labels: np.ndarray, count: int) -> list[np.ndarray]:
    """The positions of each label 0 .. count - 1 in ``labels``, ascending."""
    order = np.argsort(labels, kind="stable")
    return np.split(order, np.searchsorted(labels[order], np.arange(1, count)))


def broadcast(tree: Any, n: int) -> Any:
    """Every leaf of one walk's ``tree`` as a read-only (n, ...) view, the same walk n times."""
    if n == 1:  # the common cell of a grid: a plain view, cheaper to make
        return jax.tree.map(lambda x: np.asarray(x)[None], tree)
    return jax.tree.map(lambda x: np.broadcast_to(np.asarray(x), (n,) + np.shape(x)), tree)


def take(tree: Any, i) -> Any:
    """Walk (or walks) ``i`` of a stacked ``tree``."""
    return jax.tree.map(lambda x: x[i], tree)


class SpanBuilder:
    """Builds spans of ``spec``'s walks (``build``); the axis values as arrays once per spec."""

    def __init__(self, spec: Spec):
        self.spec = spec
        self.walks = WalkBuilder(spec)
        self.sim = SimConfig(dt=spec.dt, contact_model=spec.contact_model, contact_onset=spec.contact_onset)
        self.choice, self.terrain, self.leaf = roles(spec)
        self.numbers = {k: np.asarray(spec.axes[k].values, dtype=np.float64) for k in self.leaf}
        self.leaf_paths = {spec.axes[k].path for k in self.leaf}

    def build(self, lo: int, hi: int) -> dict[Any, tuple[list[int], Any]]:
        """Build and validate walks lo..hi-1: {group key: (walk indices, their stacked WalkParams)}, groups in
        order of their first walk. The key is (policy, tree structure, leaf shapes): one compiled program."""
        spec, n = self.spec, hi - lo
        idx = spec.indices(np.arange(lo, hi))
        cells: dict[Any, list[tuple[np.ndarray, Any]]] = {}
        first, labels = first_seen([idx[k] for k in self.choice], n)
        for row, at_choice in zip(first, members(labels, first.size)):
            setup = self.walks.setup(spec.point(lo + int(row)))
            batched = self._batched_axis(setup)
            rest = [idx[k][at_choice] for k in self.terrain if k != batched]
            cell_first, cell_labels = first_seen(rest, at_choice.size)
            for cell_row, in_cell in zip(cell_first, members(cell_labels, cell_first.size)):
                at = at_choice[in_cell]
                setup = self.walks.setup(spec.point(lo + int(at_choice[cell_row])))
                key, batch = self._cell(setup, at, lo, idx, batched)
                cells.setdefault(key, []).append((at, batch))
        out = {}
        for key, parts in sorted(cells.items(), key=lambda item: min(at[0] for at, _ in item[1])):
            at = np.concatenate([a for a, _ in parts])
            order = np.argsort(at, kind="stable")
            batch = parts[0][1] if len(parts) == 1 else take(
                jax.tree.map(lambda *xs: np.concatenate(xs), *[b for _, b in parts]), order)
            walks = lo + at[order]
            self._validate(batch, walks)
            out[key] = (walks.tolist(), batch)
        return out

    def _batched_axis(self, setup: Setup) -> int | None:
        """The terrain axis whose whole column the builder of ``setup`` draws at once, if it has such a form."""
        column = registry.COLUMN_BUILDERS.get(setup.builder) if isinstance(setup.builder, str) else None
        if column is None:
            return None
        return next((k for k in self.terrain if self.spec.axes[k].path == f"terrain.args.{column[0]}"), None)

    def _cell(self, setup: Setup, at: np.ndarray, lo: int, idx: list, batched: int | None):
        """(group key, stacked WalkParams) of the walks ``at`` (positions in the span), which share ``setup``'s
        choices and terrain arguments but for the ``batched`` column and the leaf axes."""
        spec = self.spec
        policy, policy_params = self.walks.policy(setup)
        if batched is None:
            params = self.walks.params(setup, policy_params, self.walks.terrain(setup.builder, setup.terrain_args))
            batch = broadcast(params, at.size)
        else:
            name, fn = registry.COLUMN_BUILDERS[setup.builder]
            column = spec.axes[batched].values
            values = [column[i] for i in idx[batched][at].tolist()]
            args = registry.resolve_paths(setup.builder, setup.terrain_args, spec.folder)
            terrains = self._column(fn, values, {k: v for k, v in args.items() if k != name}, setup.builder, lo + at)
            params = self.walks.params(setup, policy_params, take(terrains, 0))
            batch = broadcast(params, at.size).replace(terrain=terrains)
            for path, value in setup.leaves.items():  # fixed values on terrain fields, again over the column's
                if ALIASES.get(path, path).startswith("terrain.") and path not in self.leaf_paths:
                    batch = set_path(batch, path, value)
        for k in self.leaf:
            batch = set_column(batch, spec.axes[k].path, self.numbers[k][idx[k][at]])
        leaves, treedef = jax.tree.flatten(params)
        return (policy, treedef, tuple(np.shape(x) for x in leaves)), batch

    def _column(self, fn, values: list, args: dict, builder: str, walks: np.ndarray):
        try:
            return fn(values, **args)
        except registry.ColumnError as exc:
            i = int(walks[exc.row])
            raise SpecError(f"walk {i} ({describe(self.spec.point(i))}): terrain builder {builder!r}: {exc}") from None
        except (TypeError, ParameterError) as exc:
            raise SpecError(f"terrain builder {builder!r}: {exc}") from None

    def _validate(self, batch: Any, walks: np.ndarray) -> None:
        """``batch.validate`` on the whole group; on a failure, ``SpecError`` naming the first walk that fails on its
        own (found by halving; a failure of the batch alone is a false alarm)."""
        if not self._fails(batch):
            return
        lo, hi = 0, walks.size
        while hi - lo > 1:  # [lo, hi) fails; its first failing walk is in the first half that fails
            mid = (lo + hi) // 2
            lo, hi = (lo, mid) if self._fails(take(batch, slice(lo, mid))) else (mid, hi)
        try:
            take(batch, lo).validate(self.sim)
        except ParameterError as exc:
            i = int(walks[lo])
            raise SpecError(f"walk {i} ({describe(self.spec.point(i))}): {exc}") from None

    def _fails(self, batch: Any) -> bool:
        try:
            batch.validate(self.sim)
        except ParameterError:
            return True
        return False
