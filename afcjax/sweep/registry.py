"""Name registries for sweep specs: terrain builders and controllers.

A sweep spec names its ground by ``[terrain] builder = NAME`` and its
high-level policy by ``[controller] name = NAME``; both are looked up here.

- A terrain builder is a function ``builder(**args) -> Terrain`` (validated,
  fixed array sizes: pass ``n_units`` / ``n_potholes`` so that grounds of one
  sweep share one compiled program). Arguments come from ``[terrain] args``
  and ``terrain.args.NAME`` axes.
- A controller is a ``Controller``: ``policy(**options)`` builds the static
  policy object (``init`` / ``update``, see ``afcjax.control.policy``), ``params(**values)``
  its parameter PyTree placed in ``WalkParams.policy`` (its leaves are
  sweepable as ``policy.NAME``). ``has_target_speed`` (a bool, or a function
  of the policy object) says whether the policy commands a desired end
  velocity u_fd (the sweep's velocity error is then measured against it).

Registered here:

- builders ``flat``, ``ground`` (``afcjax.physics.terrain``), ``fig5`` (one pothole on
  flat ground, ``scenario.fig5``), ``preset`` (the Fig. 6 table sets,
  ``scenario.preset``), ``file`` (a terrain file, ``terrain_file.load_scenario``;
  a relative ``path`` is read from the spec file's folder, ``PATH_ARGS``) and
  ``random`` (``afcjax.paper.generator.random_scenario``; with a ``terrain.args.seed`` axis the planner
  draws every seed's ground at once, ``COLUMN_BUILDERS``); the scenario builders take the pothole placement
  ``anchor`` and ``margin`` (m);
- controllers ``fixed`` (``FixedGait``), ``afc`` (``AFC``) and ``strategy``
  (``PotholeStrategy``: options ``base`` = "afc" | "fixed" and ``mode`` of its
  AFC, default the AFC's; params ``afc`` = a table of ``AFCParams`` fields and the
  ``StrategyParams`` leaves ``step_length_control``, ``velocity_control``,
  ``margin``, ``span_landing``, ``span_com_fraction``, sweepable as
  ``policy.afc.desired_speed``, ``policy.step_length_control`` ...).

``VARIANTS`` names the four substrategy variants of Fig. 5; a spec's
``strategy`` key (``afcjax.sweep.spec``) sets the two 0/1 leaves and the
placement anchor that goes with the step-length substrategy.

Register more with ``register_terrain(name, fn)`` / ``register_controller(name,
Controller(...))`` in the module that defines them, and list that module in
``PLUGIN_MODULES`` so the sweep imports it before looking names up; an installed
package adds builders through the entry-point group ``afcjax.terrain_builders``
(``name = "package.module:function"`` in its metadata). A spec names builders only
from these: never an arbitrary importable function, so a spec file cannot run code
that nobody installed as a builder.
"""
from __future__ import annotations

import dataclasses
import importlib
import os
from typing import Any, Callable, Sequence

import numpy as np

from afcjax.control.afc import AFC, AFCParams
from afcjax.control.policy import FixedGait
from afcjax.control.strategy import VARIANTS, PotholeStrategy, StrategyParams
from afcjax.paper import generator as terrain_gen
from afcjax.paper import scenario
from afcjax.paper import terrain_file
from afcjax.physics.terrain import Terrain, flat, ground
from afcjax.sweep import random_grounds
from afcjax.validation import ParameterError

# Modules that register builders or controllers when imported (terrain scenarios, strategies).
PLUGIN_MODULES: tuple[str, ...] = ()


@dataclasses.dataclass(frozen=True)
class Controller:
    """How to build one named controller: static policy, its parameter PyTree, whether it has a u_fd."""

    policy: Callable[..., Any]
    params: Callable[..., Any]
    has_target_speed: bool | Callable[[Any], bool]

    def commands_speed(self, policy: Any) -> bool:
        """Whether ``policy`` (built by ``self.policy``) commands a desired end velocity u_fd."""
        if callable(self.has_target_speed):
            return bool(self.has_target_speed(policy))
        return self.has_target_speed


# Substrategy variants of Fig. 5: name -> (step_length_control, velocity_control), 1 = on.
# The leaves and the terrain argument a ``strategy`` key sets (afcjax.sweep.spec).
STRATEGY_PATHS = ("policy.step_length_control", "policy.velocity_control", "terrain.args.anchor")


def strategy_setting(name: str) -> dict[str, Any]:
    """{path: value} for the variant ``name``: both 0/1 leaves and the pothole placement anchor,
    "landing" with the step-length substrategy on (eq. 5's plan), "takeoff" with it off."""
    if name not in VARIANTS:
        raise ParameterError(f"strategy {name!r} is not a variant; known: {', '.join(map(repr, VARIANTS))}")
    step_on, velocity_on = VARIANTS[name]
    return dict(zip(STRATEGY_PATHS, (step_on, velocity_on, scenario.anchor_for(step_on))))


def strategy_names(policy_params: Any, n: int) -> list[str | None]:
    """The variant (e.g. "both") of each of ``n`` walks whose parameter trees are stacked in
    ``policy_params``; None for every walk when they are not ``StrategyParams``."""
    if not isinstance(policy_params, StrategyParams):
        return [None] * n
    step = np.broadcast_to(np.asarray(policy_params.step_length_control, dtype=np.float64), (n,))
    velocity = np.broadcast_to(np.asarray(policy_params.velocity_control, dtype=np.float64), (n,))
    names = {value: name for name, value in VARIANTS.items()}
    return [names[(float(a), float(b))] for a, b in zip(step, velocity)]


def _placement(anchor: str, margin: float) -> scenario.Placement:
    return scenario.Placement(margin=margin, anchor=anchor).validate()


def fig5_terrain(
    width: float, anchor: str = "landing", stiffness: float = scenario.FIG5_STIFFNESS,
    damping: float = scenario.FIG5_DAMPING, step: int = scenario.FIG5_STEP, margin: float = 0.01,
) -> Terrain:
    """Fig. 5 ground: one unit of ``stiffness`` (N/m) and ``damping`` (N*s/m), one pothole of ``width``
    (m) at span ``step``, placed by ``anchor`` ("landing" / "takeoff") with ``margin`` (m)."""
    return scenario.flat_with_potholes(
        [step], [width], stiffness=stiffness, damping=damping, placement=_placement(anchor, margin)
    ).terrain


def preset_terrain(
    name: str, damping_unit: str = "printed", anchor: str = "landing", order: str = "sort", margin: float = 0.01
) -> Terrain:
    """A Tables 5-9 ground (``scenario.preset``: "table5-6-7", "table5-8-9" or a cross pairing), potholes
    placed by ``anchor``."""
    return scenario.preset(name, damping_unit=damping_unit, order=order, placement=_placement(anchor, margin)).terrain


def file_terrain(path: str, anchor: str = "landing", margin: float = 0.01) -> Terrain:
    """A terrain file (TOML / JSON, ``terrain_file``; docs/terrain-files.md), potholes placed by ``anchor``
    with ``margin`` (m). A relative ``path`` is read from the current directory; in a sweep spec from the
    spec file's folder (``PATH_ARGS``, ``resolve_paths``)."""
    return terrain_file.load_scenario(path, placement=_placement(anchor, margin)).terrain


def _distribution(dist: dict) -> terrain_gen.TerrainDistribution:
    """``TerrainDistribution`` with the fields ``dist`` gives ([lo, hi] lists as tuples); unknown names refused."""
    fields = {f.name for f in dataclasses.fields(terrain_gen.TerrainDistribution)}
    unknown = sorted(set(dist) - fields)
    if unknown:
        raise ParameterError(f"unknown TerrainDistribution field(s) {unknown}; known: {', '.join(sorted(fields))}")
    return terrain_gen.TerrainDistribution(**{k: tuple(v) if isinstance(v, list) else v for k, v in dist.items()})


def random_terrain(seed: int, anchor: str = "landing", margin: float = 0.01, **dist: Any) -> Terrain:
    """A seeded random ground (``afcjax.paper.generator.random_scenario``); ``dist`` overrides fields of
    ``TerrainDistribution`` (ranges as [lo, hi] lists: ``stiffness`` in N/m, ``width`` in m ...)."""
    return terrain_gen.random_scenario(seed, _distribution(dist), placement=_placement(anchor, margin)).terrain


class ColumnError(ParameterError):
    """A column builder's problem with entry ``row`` (0-based) of its column; the planner names that walk."""

    def __init__(self, row: int, message: str):
        super().__init__(message)
        self.row = row


def random_terrain_columns(seed: Sequence, anchor: str = "landing", margin: float = 0.01, **dist: Any) -> Terrain:
    """``random_terrain`` for every seed of the column ``seed`` at once: one stacked terrain (NumPy leaves, a
    leading walk axis; ``afcjax.sweep.random_grounds``), the same bit for bit as the grounds one at a time."""
    bad = next((i for i, s in enumerate(seed) if isinstance(s, bool) or not isinstance(s, (int, np.integer)) or s < 0),
               None)
    if bad is not None:
        raise ColumnError(bad, f"seed must be a non-negative integer; got {seed[bad]!r}")
    return random_grounds.random_terrains(seed, _distribution(dist), _placement(anchor, margin))


def strategy_policy(base: str = "afc", mode: str = AFC.mode) -> PotholeStrategy:
    """``PotholeStrategy`` over ``base`` ("afc" or "fixed"), its AFC in ``mode`` (``afc.MODES``; default AFC's)."""
    return PotholeStrategy(base=base, afc=AFC(mode=mode))


def strategy_params(afc: dict | None = None, **leaves: Any) -> StrategyParams:
    """``StrategyParams(AFCParams(**afc), **leaves)``; ``afc`` holds AFCParams fields (u_fd in m/s ...)."""
    return StrategyParams(AFCParams(**(afc or {})), **leaves)


TERRAIN_BUILDERS: dict[str, Callable[..., Terrain]] = {
    "flat": flat, "ground": ground, "fig5": fig5_terrain, "preset": preset_terrain, "file": file_terrain,
    "random": random_terrain,
}

# Column forms of builders: name -> (argument, fn). ``fn(values, **other_args)`` builds the terrains of a whole
# column of that argument at once (stacked on a leading axis, each as the builder makes it); it raises
# ``ColumnError`` naming the entry it refuses. The planner uses it when a sweep axis gives the argument.
COLUMN_BUILDERS: dict[str, tuple[str, Callable[..., Terrain]]] = {"random": ("seed", random_terrain_columns)}

# Builder arguments that name files: a sweep spec's relative paths there are read from the spec's folder.
PATH_ARGS: dict[str, tuple[str, ...]] = {"file": ("path",)}


def resolve_paths(builder: str, args: dict, folder: str | None) -> dict:
    """``args`` with the relative file arguments of ``builder`` (``PATH_ARGS``) joined to ``folder``
    (unchanged when ``folder`` is None: the current directory)."""
    names = PATH_ARGS.get(builder, ())
    if folder is None or not any(isinstance(args.get(n), str) for n in names):
        return args
    return {k: os.path.join(folder, v) if k in names and isinstance(v, str) and not os.path.isabs(v) else v
            for k, v in args.items()}


CONTROLLERS: dict[str, Controller] = {
    "fixed": Controller(policy=FixedGait, params=lambda: (), has_target_speed=False),
    "afc": Controller(policy=AFC, params=AFCParams, has_target_speed=True),
    "strategy": Controller(
        policy=strategy_policy, params=strategy_params, has_target_speed=lambda policy: policy.base == "afc"
    ),
}


def register_terrain(name: str, builder: Callable[..., Terrain]) -> None:
    """Make ``builder(**args) -> Terrain`` available to specs as ``builder = name`` (a column form registered
    under that name before goes: it built another builder's terrains)."""
    TERRAIN_BUILDERS[name] = builder
    COLUMN_BUILDERS.pop(name, None)


def register_controller(name: str, controller: Controller) -> None:
    """Make ``controller`` available to specs as ``[controller] name = name``."""
    CONTROLLERS[name] = controller


def _load_plugins() -> None:
    for module in PLUGIN_MODULES:
        importlib.import_module(module)


ENTRY_POINT_GROUP = "afcjax.terrain_builders"


def terrain_builder(name: str) -> Callable[..., Terrain]:
    """The builder registered as ``name`` (``register_terrain`` or the ``ENTRY_POINT_GROUP`` entry points)."""
    _load_plugins()
    if name in TERRAIN_BUILDERS:
        return TERRAIN_BUILDERS[name]
    from importlib.metadata import entry_points

    found = [ep for ep in entry_points(group=ENTRY_POINT_GROUP) if ep.name == name]
    if found:
        return found[0].load()
    raise ParameterError(
        f"terrain.builder {name!r} is not registered; known: {', '.join(sorted(TERRAIN_BUILDERS))} (more through "
        f"register_terrain or the entry-point group {ENTRY_POINT_GROUP!r})"
    )


def controller(name: str) -> Controller:
    """The controller registered as ``name``."""
    _load_plugins()
    if name not in CONTROLLERS:
        raise ParameterError(f"controller {name!r} is not registered; known: {', '.join(sorted(CONTROLLERS))}")
    return CONTROLLERS[name]
