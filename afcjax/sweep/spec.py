"""Sweep specs (TOML): parsing and axis expansion (``afcjax.sweep.builder`` turns a point into a walk).

A spec (docs/sweeps.md has the full schema) has the sections

- ``[sweep]``: ``name``, ``description``, ``max_cycles``, ``max_time`` (s),
  ``dt`` (s), ``contact_model``, ``contact_onset``, ``precision`` (``float32`` / ``float64``),
  ``seed`` (random draws);
- ``[controller]``: ``name`` (``afcjax.sweep.registry``), ``options`` (static
  constructor arguments), ``params`` (its parameter leaves);
- ``[terrain]``: ``builder`` (a registered name, ``afcjax.sweep.registry``) and ``args``;
- ``[params]``: fixed values by dotted path into ``WalkParams``;
- ``[[axes]]``: groups of axes, ``mode = "product"`` (default) or ``"zip"``,
  every other key a path with a value list or generator. Groups combine as
  a Cartesian product, the first group varying slowest.

Paths: ``robot.*``, ``gait.*``, ``terrain.*`` and ``policy.*`` name fields of
``WalkParams`` (array fields take a scalar broadcast to their shape;
``terrain.stiffness`` / ``terrain.damping`` are every ground unit's k and c);
``terrain.builder``, ``terrain.args.NAME``, ``controller`` (a name or a table
``{name, label, options, params}``) and ``controller.options.NAME`` choose
the builder, its arguments and the controller. ``strategy`` (an axis of
variant names or a ``[params]`` value: "none", "step length", "velocity",
"both", ``afcjax.control.strategy.VARIANTS``) sets the ``strategy`` controller's two
0/1 leaves and the matching pothole placement ``terrain.args.anchor``
("landing" with the step-length substrategy, else "takeoff"). Static fields
(``robot.with_cage``, ``terrain.basis``, controller and its options) are
accepted as static choices: walks are grouped by their static configuration
and array shapes, one compiled program per group. Generator tables expand in
``afcjax.sweep.generators``; the spec's hash is ``afcjax.sweep.identity``'s.
"""
from __future__ import annotations

import dataclasses
import math
import os
import tomllib
from typing import Any

import numpy as np

from afcjax.physics.config import CONTACT_MODELS, CONTACT_ONSETS, DT_MAX
from afcjax.sweep import generators, registry
from afcjax.sweep.generators import GENERATORS, MAX_SEED, value_scale
from afcjax.sweep.identity import spec_hash
from afcjax.validation import ParameterError


class SpecError(ParameterError):
    """A sweep spec is malformed; the message names the key and the problem."""


def call(fn, kwargs: dict, where: str):
    """``fn(**kwargs)``; a TypeError or ParameterError becomes a ``SpecError`` naming ``where``."""
    try:
        return fn(**kwargs)
    except (TypeError, ParameterError) as exc:
        raise SpecError(f"{where}: {exc}") from None


PRECISIONS = ("float32", "float64")
ALIASES = {"terrain.stiffness": "terrain.unit_stiffness", "terrain.damping": "terrain.unit_damping"}
# Without a [terrain] section: the nominal ground of the README (k = 48e4 N/m, c = 100 N*s/m).
DEFAULT_TERRAIN = {"builder": "flat", "args": {"stiffness": 48e4, "damping": 100.0}}

_SECTIONS = {
    "sweep": ("name", "description", "max_cycles", "max_time", "dt", "contact_model", "contact_onset", "precision", "seed"),
    "controller": ("name", "options", "params"),
    "terrain": ("builder", "args"),
    "params": None,
    "axes": None,
}
_CONTROLLER_KEYS = ("name", "label", "options", "params")


@dataclasses.dataclass(frozen=True)
class Axis:
    """One swept path: its values, how they were given (``kind``) and a plotting ``scale``."""

    path: str
    values: tuple
    kind: str
    scale: str  # "log", "linear" or "categorical"


@dataclasses.dataclass(frozen=True)
class Group:
    """Axes combined by ``mode``: ``product`` (every combination, first axis slowest) or ``zip``."""

    mode: str
    axes: tuple[Axis, ...]

    @property
    def size(self) -> int:
        lengths = [len(a.values) for a in self.axes]
        return math.prod(lengths) if self.mode == "product" else lengths[0]

    def indices(self, j: np.ndarray) -> list[np.ndarray]:
        """For the group's points ``j`` (an integer array), the index into each axis's values (``point``'s)."""
        if self.mode == "zip":
            return [j] * len(self.axes)
        return list(np.unravel_index(j, [len(a.values) for a in self.axes]))

    def point(self, i: int) -> dict[str, Any]:
        if self.mode == "zip":
            return {a.path: a.values[i] for a in self.axes}
        idx = np.unravel_index(i, [len(a.values) for a in self.axes])
        return {a.path: a.values[j] for a, j in zip(self.axes, idx)}


@dataclasses.dataclass(frozen=True)
class Spec:
    """A parsed sweep. ``point(i)`` is walk i's {path: value} over every axis."""

    name: str
    description: str
    max_cycles: int
    max_time: float
    dt: float
    contact_model: str
    contact_onset: str
    precision: str
    seed: int
    controller: dict
    terrain: dict
    params: dict
    groups: tuple[Group, ...]
    raw: dict
    hash: str
    folder: str | None = None  # the spec file's folder: relative file arguments of builders resolve here

    @property
    def n_walks(self) -> int:
        return math.prod(g.size for g in self.groups)

    @property
    def axes(self) -> tuple[Axis, ...]:
        return tuple(a for g in self.groups for a in g.axes)

    def indices(self, walks: np.ndarray) -> list[np.ndarray]:
        """For the walks ``walks`` (an integer array), the index into each axis's values (``axes`` order): walk i's
        point is ``{a.path: a.values[idx[i]] for a, idx in zip(axes, indices)}``, as ``point`` gives it."""
        parts = np.unravel_index(walks, [g.size for g in self.groups]) if self.groups else []
        return [idx for group, j in zip(self.groups, parts) for idx in group.indices(j)]

    def point(self, i: int) -> dict[str, Any]:
        point: dict[str, Any] = {}
        for group, j in zip(self.groups, np.unravel_index(i, [g.size for g in self.groups])):
            point.update(group.point(int(j)))
        return point


def load(path: str) -> Spec:
    """Read and parse a TOML spec file (``SpecError`` on any problem)."""
    try:
        with open(path, "rb") as f:
            data = tomllib.load(f)
    except OSError as exc:
        raise SpecError(f"cannot read spec {path!r}: {exc.strerror}") from None
    except tomllib.TOMLDecodeError as exc:
        raise SpecError(f"spec {path!r} is not valid TOML: {exc}") from None
    return parse(data, folder=os.path.dirname(os.path.abspath(path)))


def parse(data: dict, folder: str | None = None) -> Spec:
    """Check a spec's keys and types and expand its axes (walk parameters are checked by ``WalkBuilder``).
    ``folder``: where relative file arguments of builders (``afcjax.sweep.registry.PATH_ARGS``) resolve; None:
    the current directory."""
    for key in data:
        if key not in _SECTIONS:
            raise SpecError(f"unknown top-level key {key!r}; known: {', '.join(_SECTIONS)}")
    for section, keys in _SECTIONS.items():
        if keys is not None:
            _known(section, _table(data, section), keys)
    sweep = _table(data, "sweep")
    max_cycles = _int(sweep, "sweep.max_cycles", 30, 1, 10000)
    max_time = _float(sweep, "sweep.max_time", 0.5 * max_cycles + 2.0, 0.0, 3600.0)
    dt = _float(sweep, "sweep.dt", 1e-4, 0.0, DT_MAX)  # the integrator's trusted range (physics.config)
    contact_model = _choice(sweep, "sweep.contact_model", "sharp", CONTACT_MODELS)
    contact_onset = _choice(sweep, "sweep.contact_onset", "crossing", CONTACT_ONSETS)
    precision = _choice(sweep, "sweep.precision", "float32", PRECISIONS)
    seed = _int(sweep, "sweep.seed", 0, 0, MAX_SEED)
    controller = _controller_entry("controller", _table(data, "controller") or {"name": "fixed"})
    terrain = _table(data, "terrain") or DEFAULT_TERRAIN
    builder = terrain.get("builder", "flat")
    if not isinstance(builder, str):
        raise SpecError(f"terrain.builder must be a string; got {builder!r}")
    terrain = {"builder": builder, "args": dict(_table(terrain, "args", "terrain.args"))}
    params = _flatten(_table(data, "params"), "params")
    axes = data.get("axes", [])
    if not isinstance(axes, list) or not all(isinstance(g, dict) for g in axes):
        raise SpecError("axes must be an array of tables ([[axes]])")
    groups = tuple(_group(g, f"axes[{i}]", seed) for i, g in enumerate(axes))
    seen: dict[str, tuple[str, str]] = {}  # canonical path (ALIASES resolved) -> (where it is set, the name used)
    for path in params:
        _claim(seen, path, "params")
    for i, group in enumerate(groups):
        for axis in group.axes:
            _claim(seen, axis.path, f"axes[{i}]")
    _check_overridden_args(seen, groups)
    if "strategy" in seen:
        _check_strategy(seen, terrain, controller, groups, params)
    return Spec(
        name=str(sweep.get("name", "sweep")), description=str(sweep.get("description", "")),
        max_cycles=max_cycles, max_time=max_time, dt=dt, contact_model=contact_model,
        contact_onset=contact_onset, precision=precision,
        seed=seed, controller=controller, terrain=terrain, params=params, groups=groups, raw=data,
        hash=spec_hash(data), folder=folder,
    )


# Fields of WalkParams that overwrite, for every ground unit, what a builder argument of the same meaning built.
OVERRIDDEN_ARGS = {"terrain.unit_stiffness": "terrain.args.stiffness", "terrain.unit_damping": "terrain.args.damping"}


def _check_overridden_args(seen: dict, groups: tuple) -> None:
    """An axis of a builder's ``stiffness`` / ``damping`` beside ``terrain.stiffness`` / ``terrain.damping`` (any
    group, or ``[params]``): the latter sets every unit after the builder, so the axis's column would report
    values never simulated."""
    for field, arg in OVERRIDDEN_ARGS.items():
        if field not in seen:
            continue
        for i, group in enumerate(groups):
            if any(a.path == arg for a in group.axes):
                where, name = seen[field]
                raise SpecError(f"axes[{i}] key {arg!r}: every ground unit's value is set by {name!r} in {where} "
                                "after the builder, so this axis would be reported but never simulated; sweep one "
                                "of the two")


def _check_strategy(seen: dict, terrain: dict, controller: dict, groups: tuple, params: dict) -> None:
    """A ``strategy`` key owns the substrategy leaves and the placement anchor: nothing else may set them."""
    where = seen["strategy"][0]
    if where == "params":
        call(registry.strategy_setting, {"name": params["strategy"]}, "params key 'strategy'")
    if "anchor" in terrain["args"]:
        raise SpecError(f"terrain.args.anchor: set by the 'strategy' key in {where} (it follows the step-length substrategy)")
    entries = [controller] + [e for g in groups for a in g.axes if a.path == "controller" for e in a.values]
    for path in registry.STRATEGY_PATHS:
        if path in seen:
            raise SpecError(f"{seen[path][0]} key {path!r}: set by the 'strategy' key in {where}")
        leaf = path.removeprefix("policy.")
        for entry in entries:
            if leaf in entry["params"]:
                raise SpecError(f"controller {entry['label']!r} params.{leaf}: set by the 'strategy' key in {where}")


def _table(data: dict, key: str, where: str | None = None) -> dict:
    value = data.get(key, {})
    if not isinstance(value, dict):
        raise SpecError(f"{where or key} must be a table; got {value!r}")
    return value


def _known(where: str, table: dict, keys: tuple[str, ...]) -> None:
    for key in table:
        if key not in keys:
            raise SpecError(f"unknown key {where}.{key}; known: {', '.join(keys)}")


def _int(table, key, default, lo, hi) -> int:
    value = table.get(key.split(".")[-1], default)
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        raise SpecError(f"{key} must be an integer in [{lo}, {hi}]; got {value!r}")
    return value


def _float(table, key, default, lo, hi) -> float:
    value = table.get(key.split(".")[-1], default)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not lo < value <= hi:
        raise SpecError(f"{key} must be a number in ({lo:g}, {hi:g}]; got {value!r}")
    return float(value)


def _choice(table, key, default, choices) -> str:
    value = table.get(key.split(".")[-1], default)
    if value not in choices:
        raise SpecError(f"{key} must be one of {', '.join(map(repr, choices))}; got {value!r}")
    return value


def _controller_entry(where: str, value: Any) -> dict:
    """Normalise a controller given as a name or a table {name, label, options, params}."""
    if isinstance(value, str):
        value = {"name": value}
    if not isinstance(value, dict) or not isinstance(value.get("name"), str):
        raise SpecError(f"{where} must be a controller name or a table with a string 'name'; got {value!r}")
    _known(where, value, _CONTROLLER_KEYS)
    entry = {
        "name": value["name"],
        "label": str(value.get("label", value["name"])),
        "options": dict(_table(value, "options", f"{where}.options")),
        "params": dict(_table(value, "params", f"{where}.params")),
    }
    call(registry.controller, {"name": entry["name"]}, where)
    return entry


def _claim(seen: dict, path: str, where: str) -> None:
    """Record that ``where`` sets ``path``; a path set twice, under any of its names (``ALIASES``), is an error."""
    canonical = ALIASES.get(path, path)
    if canonical in seen:
        first_where, first_path = seen[canonical]
        name = repr(path) if path == first_path else f"{path!r} (the same field as {first_path!r})"
        raise SpecError(f"{where} key {name}: already set in {first_where}")
    seen[canonical] = (where, path)


def _flatten(table: dict, where: str, prefix: str = "") -> dict[str, Any]:
    """Nested tables to dotted paths; a table holding a generator key is a value, not a level. A path given
    twice (a dotted key and a nested table) is an error."""
    out: dict[str, Any] = {}
    for key, value in table.items():
        path = f"{prefix}{key}"
        if isinstance(value, dict) and not any(g in value for g in GENERATORS):
            items = _flatten(value, where, path + ".").items()
        else:
            items = [(path, value)]
        for p, v in items:
            if p in out:
                raise SpecError(f"{where} key {p!r}: given twice (as a dotted key and in a nested table)")
            out[p] = v
    return out


def _group(table: dict, where: str, seed: int) -> Group:
    mode = table.get("mode", "product")
    if mode not in ("product", "zip"):
        raise SpecError(f"{where}.mode must be 'product' or 'zip'; got {mode!r}")
    entries = _flatten({k: v for k, v in table.items() if k != "mode"}, where)
    if not entries:
        raise SpecError(f"{where} has no axes (give 'path = [values]')")
    axes = tuple(_axis(path, value, f"{where} key {path!r}", seed) for path, value in entries.items())
    lengths = {a.path: len(a.values) for a in axes}
    if mode == "zip" and len(set(lengths.values())) > 1:
        raise SpecError(f"{where}: zipped axes must have one length; got {lengths}")
    return Group(mode=mode, axes=axes)


def _axis(path: str, value: Any, where: str, seed: int) -> Axis:
    if path == "controller":
        if not isinstance(value, list) or not value:
            raise SpecError(f"{where}: expected a non-empty list of controllers")
        entries = tuple(_controller_entry(f"{where}[{i}]", v) for i, v in enumerate(value))
        return Axis(path, entries, "list", "categorical")
    if path == "strategy":
        if not isinstance(value, list) or not value:
            raise SpecError(f"{where}: expected a non-empty list of variants ({', '.join(map(repr, registry.VARIANTS))})")
        for name in value:
            call(registry.strategy_setting, {"name": name}, where)
        return Axis(path, tuple(value), "list", "categorical")
    if isinstance(value, list):
        if not value:
            raise SpecError(f"{where}: empty value list")
        return Axis(path, tuple(value), "list", value_scale(value))
    if not isinstance(value, dict):
        raise SpecError(f"{where}: expected a list of values or a generator table ({', '.join(GENERATORS)}); got {value!r}")
    try:
        values, kind, scale = generators.expand(value, path, seed)
    except ValueError as exc:
        raise SpecError(f"{where}: {exc}") from None
    return Axis(path, values, kind, scale)
