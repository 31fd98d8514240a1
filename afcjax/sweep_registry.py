"""Name registries for sweep specs: terrain builders and controllers.

A sweep spec names its ground by ``[terrain] builder = NAME`` and its
high-level policy by ``[controller] name = NAME``; both are looked up here.

- A terrain builder is a function ``builder(**args) -> Terrain`` (validated,
  fixed array sizes: pass ``n_units`` / ``n_potholes`` so that grounds of one
  sweep share one compiled program). Arguments come from ``[terrain] args``
  and ``terrain.args.NAME`` axes.
- A controller is a ``Controller``: ``policy(**options)`` builds the static
  policy object (``init`` / ``update``, see ``afcjax.policy``), ``params(**values)``
  its parameter PyTree placed in ``WalkParams.policy`` (its leaves are
  sweepable as ``policy.NAME``). ``has_target_speed`` says whether the
  policy commands a desired end velocity u_fd (the sweep's velocity error is
  then measured against it).

Register more with ``register_terrain(name, fn)`` / ``register_controller(name,
Controller(...))`` in the module that defines them, and list that module in
``PLUGIN_MODULES`` so the sweep imports it before looking names up. A spec
may also name any importable function as ``"package.module:function"``
(builders) without registering it.
"""
from __future__ import annotations

import dataclasses
import importlib
from typing import Any, Callable

from afcjax.afc import AFC, AFCParams
from afcjax.policy import FixedGait
from afcjax.terrain import Terrain, flat, ground
from afcjax.validation import ParameterError

# Modules that register builders or controllers when imported (terrain scenarios, strategies).
PLUGIN_MODULES: tuple[str, ...] = ()


@dataclasses.dataclass(frozen=True)
class Controller:
    """How to build one named controller: static policy, its parameter PyTree, whether it has a u_fd."""

    policy: Callable[..., Any]
    params: Callable[..., Any]
    has_target_speed: bool


TERRAIN_BUILDERS: dict[str, Callable[..., Terrain]] = {"flat": flat, "ground": ground}

CONTROLLERS: dict[str, Controller] = {
    "fixed": Controller(policy=FixedGait, params=lambda: (), has_target_speed=False),
    "afc": Controller(policy=AFC, params=AFCParams, has_target_speed=True),
}


def register_terrain(name: str, builder: Callable[..., Terrain]) -> None:
    """Make ``builder(**args) -> Terrain`` available to specs as ``builder = name``."""
    TERRAIN_BUILDERS[name] = builder


def register_controller(name: str, controller: Controller) -> None:
    """Make ``controller`` available to specs as ``[controller] name = name``."""
    CONTROLLERS[name] = controller


def _load_plugins() -> None:
    for module in PLUGIN_MODULES:
        importlib.import_module(module)


def terrain_builder(name: str) -> Callable[..., Terrain]:
    """The builder registered as ``name``, or the function ``"module:function"``."""
    _load_plugins()
    if name in TERRAIN_BUILDERS:
        return TERRAIN_BUILDERS[name]
    if ":" in name:
        module, _, attr = name.partition(":")
        try:
            return getattr(importlib.import_module(module), attr)
        except (ImportError, AttributeError) as exc:
            raise ParameterError(f"terrain.builder {name!r} cannot be imported: {exc}") from None
    raise ParameterError(
        f"terrain.builder {name!r} is not registered; known: {', '.join(sorted(TERRAIN_BUILDERS))} "
        "(or give 'module:function')"
    )


def controller(name: str) -> Controller:
    """The controller registered as ``name``."""
    _load_plugins()
    if name not in CONTROLLERS:
        raise ParameterError(f"controller {name!r} is not registered; known: {', '.join(sorted(CONTROLLERS))}")
    return CONTROLLERS[name]
