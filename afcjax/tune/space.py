"""A box of tunable parameters, mapped to an unconstrained vector for optimisers.

Each ``Knob`` names a leaf of ``WalkParams`` by its dotted path (``gait.com_height``,
``policy.relaxation``, ...) and a range [lo, hi] in the leaf's units. A knob's
unconstrained coordinate z maps to

    value = lo + (hi - lo) sigmoid(z)                    (linear knob)
    value = exp(log lo + (log hi - log lo) sigmoid(z))   (``log=True``)

so every z in R^n is a valid parameter set and gradient steps never leave the
box. ``ParameterSpace.apply(params, z)`` sets every knob in a (batched or
single) ``WalkParams``, broadcasting the value over the leaf's shape, with
traced values (differentiable in z).
"""
from __future__ import annotations

import dataclasses
from typing import Any, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from afcjax.validation import ParameterError


@dataclasses.dataclass(frozen=True)
class Knob:
    """One tunable leaf: dotted ``path`` into ``WalkParams``, range [lo, hi] (the leaf's units), log scale."""

    path: str
    lo: float
    hi: float
    log: bool = False

    def __post_init__(self):
        if not (np.isfinite(self.lo) and np.isfinite(self.hi) and self.lo < self.hi):
            raise ParameterError(f"knob {self.path}: needs finite lo < hi; got [{self.lo!r}, {self.hi!r}]")
        if self.log and self.lo <= 0:
            raise ParameterError(f"knob {self.path}: a log-scale knob needs lo > 0; got {self.lo!r}")

    def value(self, z):
        u = jax.nn.sigmoid(z)
        if self.log:
            return jnp.exp(np.log(self.lo) + (np.log(self.hi) - np.log(self.lo)) * u)
        return self.lo + (self.hi - self.lo) * u

    def coordinate(self, value) -> float:
        """The z of ``value`` (clipped just inside the open box)."""
        lo, hi, v = (np.log(self.lo), np.log(self.hi), np.log(value)) if self.log else (self.lo, self.hi, value)
        u = np.clip((v - lo) / (hi - lo), 1e-6, 1 - 1e-6)
        return float(np.log(u / (1 - u)))


def leaf_at(tree: Any, parts: Sequence[str], path: str):
    """The leaf of ``tree`` at the dotted path split into ``parts`` (``ParameterError`` naming ``path``)."""
    for part in parts:
        fields = getattr(tree, "_fields", None) or (
            [f.name for f in dataclasses.fields(tree)] if dataclasses.is_dataclass(tree) else ())
        if part not in fields:
            raise ParameterError(f"knob {path}: {type(tree).__name__} has no field {part!r}")
        tree = getattr(tree, part)
    return tree


def replace_at(tree: Any, parts: Sequence[str], value):
    """``tree`` (dataclasses or NamedTuples) with the leaf at ``parts`` replaced by ``value`` broadcast to its
    shape and dtype (traceable)."""
    current = getattr(tree, parts[0])
    new = (jnp.broadcast_to(value, jnp.shape(current)).astype(jnp.result_type(current)) if len(parts) == 1
           else replace_at(current, parts[1:], value))
    return tree._replace(**{parts[0]: new}) if hasattr(tree, "_replace") else tree.replace(**{parts[0]: new})


@dataclasses.dataclass(frozen=True)
class ParameterSpace:
    """An ordered set of ``Knob`` s; z has shape (len(knobs),)."""

    knobs: tuple[Knob, ...]

    def __post_init__(self):
        paths = [k.path for k in self.knobs]
        if len(set(paths)) != len(paths):
            raise ParameterError(f"knobs must have distinct paths; got {paths}")

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(k.path for k in self.knobs)

    def check(self, params: Any) -> "ParameterSpace":
        """Raise ``ParameterError`` unless every knob names a numeric leaf of ``params``."""
        for k in self.knobs:
            leaf = leaf_at(params, k.path.split("."), k.path)
            if not np.issubdtype(np.result_type(leaf), np.floating):
                raise ParameterError(f"knob {k.path}: the leaf is not a float array ({np.result_type(leaf)})")
        return self

    def apply(self, params: Any, z) -> Any:
        """``params`` with every knob set to its value at z (n,), broadcast over the leaf's shape."""
        for i, k in enumerate(self.knobs):
            params = replace_at(params, k.path.split("."), k.value(z[i]))
        return params

    def values(self, z) -> dict[str, float]:
        """{path: value} at z (host floats, the knobs' units)."""
        return {k.path: float(k.value(jnp.asarray(z[i]))) for i, k in enumerate(self.knobs)}

    def encode(self, params: Any) -> np.ndarray:
        """z (n,) of the knobs' current values in ``params`` (their mean over a batch)."""
        self.check(params)
        return np.array([k.coordinate(float(np.mean(leaf_at(params, k.path.split("."), k.path))))
                         for k in self.knobs])
