"""Per-walk parameter trees of a sweep: ``WalkBuilder(spec)(point)`` -> (policy, WalkParams), and dotted-path access
(``set_path``, ``get_path``) into ``WalkParams`` with the spec's aliases resolved."""
from __future__ import annotations

import dataclasses
import json
from typing import Any

import numpy as np

from afcjax.control.strategy import StrategyParams
from afcjax.physics.params import GaitParams, RobotParams
from afcjax.sim.types import WalkParams
from afcjax.sweep import registry
from afcjax.sweep.generators import is_number
from afcjax.sweep.spec import ALIASES, Spec, SpecError, call


@dataclasses.dataclass(frozen=True)
class Setup:
    """What a point chooses before any array is built: the controller ``entry`` and its ``options``, the terrain
    ``builder`` and its ``terrain_args``, the ``leaves`` ({path: value} set on ``WalkParams``) and the strategy
    ``variant`` (None without one)."""

    entry: dict
    options: dict
    builder: Any
    terrain_args: dict
    leaves: dict
    variant: str | None


class WalkBuilder:
    """Builds (policy, WalkParams) for points of one spec; caches terrains per builder arguments.

    ``builder(point)`` runs the parts in turn: ``setup`` (the point's choices), ``policy``, ``terrain``
    and ``params``; the planner (``afcjax.sweep.columns``) calls them to build the walks of many points at once. Leaves are NumPy float64 (converted to the run's precision when placed on the
    device). Every problem raises ``SpecError`` naming the path.
    """

    def __init__(self, spec: Spec):
        self.spec = spec
        self._terrains: dict[str, Any] = {}

    def __call__(self, point: dict[str, Any]):
        setup = self.setup(point)
        policy, policy_params = self.policy(setup)
        return policy, self.params(setup, policy_params, self.terrain(setup.builder, setup.terrain_args))

    def setup(self, point: dict[str, Any]) -> Setup:
        """The choices of ``point`` over the spec's fixed values (the strategy key expanded)."""
        spec = self.spec
        entry = point.get("controller", spec.controller)
        options = dict(entry["options"])
        terrain_args = dict(spec.terrain["args"])
        builder = spec.terrain["builder"]
        leaves = dict(spec.params)
        variant = point.get("strategy", leaves.pop("strategy", None))
        if variant is not None:
            point = {k: v for k, v in point.items() if k != "strategy"} | registry.strategy_setting(variant)
        for path, value in point.items():
            if path.startswith("controller.options."):
                options[path.removeprefix("controller.options.")] = value
            elif path.startswith("terrain.args."):
                terrain_args[path.removeprefix("terrain.args.")] = value
            elif path == "terrain.builder":
                builder = value
            elif path != "controller":
                leaves[path] = value
        return Setup(entry, options, builder, terrain_args, leaves, variant)

    def policy(self, setup: Setup):
        """(policy, its parameter tree) of ``setup``'s controller."""
        entry = setup.entry
        ctrl = registry.controller(entry["name"])
        policy = call(ctrl.policy, setup.options, f"controller {entry['name']!r} options")
        policy_params = call(ctrl.params, entry["params"], f"controller {entry['name']!r} params")
        if setup.variant is not None and not isinstance(policy_params, StrategyParams):
            raise SpecError(f"strategy = {setup.variant!r} needs the 'strategy' controller; got controller "
                            f"{entry['name']!r}")
        return policy, policy_params

    def params(self, setup: Setup, policy_params: Any, terrain: Any) -> WalkParams:
        """The ``WalkParams`` of ``setup`` on ``terrain``, its leaves set."""
        params = WalkParams(RobotParams(), terrain, GaitParams(), policy_params)
        for path, value in setup.leaves.items():
            params = set_path(params, path, value)
        return params

    def terrain(self, builder: Any, args: dict):
        """The terrain ``builder`` (a registered name) makes of ``args`` (built once per arguments)."""
        if not isinstance(builder, str):
            raise SpecError(f"terrain.builder must be a string; got {builder!r}")
        key = json.dumps([builder, args], sort_keys=True, default=str)
        if key not in self._terrains:
            fn = call(registry.terrain_builder, {"name": builder}, "terrain.builder")
            args = registry.resolve_paths(builder, args, self.spec.folder)
            self._terrains[key] = call(fn, args, f"terrain builder {builder!r}")
        return self._terrains[key]


def set_path(tree: Any, path: str, value: Any) -> Any:
    """``tree`` with the field at dotted ``path`` set to ``value`` (scalars broadcast to array fields, of one walk
    or of a batch)."""
    return _set(tree, ALIASES.get(path, path).split("."), value, path)


def set_column(batch: Any, path: str, values: np.ndarray) -> Any:
    """``batch`` (leaves with a leading walk axis) with the array field at dotted ``path`` set to ``values``, one
    number per walk (float64, broadcast over the field's entries: ``terrain.stiffness`` sets every unit)."""
    return _set(batch, ALIASES.get(path, path).split("."), values, path, column=True)


def get_path(tree: Any, path: str) -> Any:
    """The field of ``tree`` at dotted ``path``."""
    for part in ALIASES.get(path, path).split("."):
        _field(tree, part, path)
        tree = getattr(tree, part)
    return tree


def _field(obj: Any, name: str, path: str) -> dataclasses.Field:
    if isinstance(obj, tuple) and not obj:
        raise SpecError(f"unknown parameter path {path!r}: the controller has no parameters")
    if not dataclasses.is_dataclass(obj):
        raise SpecError(f"unknown parameter path {path!r}: {type(obj).__name__} has no field {name!r}")
    fields = {f.name: f for f in dataclasses.fields(obj)}
    if name not in fields:
        raise SpecError(
            f"unknown parameter path {path!r}: {type(obj).__name__} has no field {name!r}; known: {', '.join(fields)}"
        )
    return fields[name]


def _set(obj: Any, parts: list[str], value: Any, path: str, column: bool = False) -> Any:
    field = _field(obj, parts[0], path)
    current = getattr(obj, parts[0])
    if len(parts) > 1:
        return obj.replace(**{parts[0]: _set(current, parts[1:], value, path, column)})
    if column:
        values = np.asarray(value, dtype=np.float64)
        return obj.replace(**{parts[0]: np.broadcast_to(values.reshape((-1,) + (1,) * (np.ndim(current) - 1)),
                                                        np.shape(current))})
    if field.metadata.get("static", False):
        if type(value) is not type(current):
            raise SpecError(f"{path} is a static choice of type {type(current).__name__}; got {value!r}")
        return obj.replace(**{parts[0]: value})
    if not is_number(value):
        raise SpecError(f"{path} must be a number; got {value!r}")
    return obj.replace(**{parts[0]: np.broadcast_to(np.float64(value), np.shape(current))})
