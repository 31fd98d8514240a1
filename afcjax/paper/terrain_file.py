"""Terrains from a file: a compliance sequence and a pothole series in TOML or JSON (docs/terrain-files.md).

A terrain file describes a scenario the way the paper's Tables 5-9 do: ground
units by the footstep they start on, potholes by their span step. The format
is chosen by the file's extension (``.toml``: stdlib ``tomllib``; ``.json``:
``json``). Keys (every other key is rejected):

- ``units`` (required, >= 1 entries, start steps strictly ascending): each
  entry ``start_step`` (integer in [0, 1e6]: the unit carries footsteps from this one
  on; footstep 0 is the initial stance foothold at x = 0, footsteps before the
  first start stand on the first unit), ``stiffness`` k (N/m, in (0, 1e9]),
  ``damping`` c (N*s/m, in [0, 1e8]);
- ``potholes`` (optional): each entry ``step`` (integer in [2, 1e6], the span step:
  the step that lands on footstep P past the pothole, Tables 7 and 9) and
  ``width`` W (m, > 0). Placed in x by ``scenario.Placement`` (docs/potholes.md
  section 1) with every rule of ``scenario.pothole_intervals`` (reach, the
  adjustment step, 2 x margin between potholes);
- ``stop`` (optional integer in [1, 1e6]): the last step of the walk (the printed
  "Stop"; ``Scenario.stop``, -1 when absent);
- ``friction`` (optional, in [0, 10]): the Coulomb coefficient (default
  ``Terrain``'s, 0.8). Giving it both in the file and as a keyword is an error;
- ``description`` (optional string): free text.

Example (TOML; the same keys in JSON: ``{"stop": 37, "units": [{"start_step": 1, ...}], ...}``)::

    description = "two units, one pothole"
    stop = 20               # last step
    friction = 0.8          # Coulomb coefficient (optional)

    [[units]]
    start_step = 1          # footstep index
    stiffness = 3.0e4       # N/m
    damping = 200.0         # N*s/m

    [[units]]
    start_step = 8
    stiffness = 4.7e5
    damping = 100.0

    [[potholes]]
    step = 6                # span step
    width = 0.21            # m

Entries are counted from 0 in messages (``units[0]`` is the first
``[[units]]`` table). Every problem raises ``ParameterError`` naming the file
and the entry, e.g. ``terrain file t.toml: units[3].stiffness must be in (0,
1e+09] N/m; got -5``; unparseable files report the parser's line and column.

``load_scenario(path)`` reads a file, ``parse_scenario(data, source)`` an
already-loaded dict; both pad to ``scenario.N_UNITS`` / ``N_POTHOLES`` (more
when the file has more entries; ``n_units`` / ``n_potholes`` keywords
override) and build through ``scenario.build_scenario``. ``preset_data`` /
``to_toml`` write a paper preset in this format (``sweeps/terrains/``).
"""
from __future__ import annotations

import json
import math
import os
import re
import tomllib
from typing import Any

from afcjax.paper import scenario
from afcjax.paper import tables
from afcjax.physics.terrain import DAMPING_RANGE, STIFFNESS_RANGE
from afcjax.validation import ParameterError, check_choice, check_range

FORMATS = {".toml": "TOML", ".json": "JSON"}
TOP_KEYS = ("description", "stop", "friction", "units", "potholes")
UNIT_KEYS = ("start_step", "stiffness", "damping")
POTHOLE_KEYS = ("step", "width")
FRICTION_RANGE = (0.0, 10.0)  # (Terrain.validate)
MAX_STEP = 10**6  # largest start step, span step and stop (int32 leaves, far below the padding at 1e9)


def read(path: str | os.PathLike) -> dict:
    """The file's content as a dict (TOML or JSON by extension); ``ParameterError`` if unreadable."""
    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    if ext not in FORMATS:
        raise ParameterError(
            f"terrain file {path}: unknown extension {ext or '(none)'!r}; a terrain file is .toml or .json"
        )
    if not os.path.exists(path):
        raise ParameterError(
            f"terrain file {path} does not exist (relative paths are read from the current directory, {os.getcwd()})"
        )
    try:
        with open(path, "rb") as f:
            raw = f.read()
    except OSError as exc:
        raise ParameterError(f"terrain file {path}: cannot read it: {exc.strerror}") from None
    try:
        if ext == ".toml":
            return tomllib.loads(raw.decode("utf-8"))
        data = json.loads(raw.decode("utf-8"), object_pairs_hook=lambda pairs: _unique_keys(path, pairs))
    except UnicodeDecodeError as exc:
        raise ParameterError(f"terrain file {path} is not UTF-8 text: {exc}") from None
    except tomllib.TOMLDecodeError as exc:  # its message ends "(at line L, column C)"
        raise ParameterError(f"terrain file {path} is not valid TOML: {exc}") from None
    except json.JSONDecodeError as exc:
        raise ParameterError(
            f"terrain file {path} is not valid JSON: {exc.msg} (at line {exc.lineno}, column {exc.colno})"
        ) from None
    if not isinstance(data, dict):
        raise ParameterError(f"terrain file {path}: the top level must be a JSON object; got {type(data).__name__}")
    return data


def _unique_keys(path: str, pairs: list[tuple[str, Any]]) -> dict:
    """A JSON object from its (key, value) pairs; ``ParameterError`` naming a key given twice (``json`` would
    keep the last value silently; TOML refuses it itself)."""
    data: dict = {}
    for key, value in pairs:
        if key in data:
            raise ParameterError(f"terrain file {path}: key {key!r} appears twice in one object ({data[key]!r} and "
                                 f"{value!r}); give each key once")
        data[key] = value
    return data


def load_scenario(
    path: str | os.PathLike, *, placement: scenario.Placement | None = None, **terrain_kwargs: Any
) -> scenario.Scenario:
    """Validated ``Scenario`` from a terrain file (module docstring). ``placement`` places the potholes
    (default ``scenario.Placement()``, anchor "landing"); other keywords go to ``scenario.build_scenario``
    (``n_units``, ``n_potholes``) and ``Terrain`` (``friction`` unless the file sets it, ...)."""
    path = os.fspath(path)
    return parse_scenario(read(path), f"terrain file {path}", placement=placement, **terrain_kwargs)


def parse_scenario(
    data: dict, source: str = "terrain data", *, placement: scenario.Placement | None = None, **terrain_kwargs: Any
) -> scenario.Scenario:
    """Validated ``Scenario`` from the file format as a dict; ``source`` starts every error message."""
    if not isinstance(data, dict):
        raise ParameterError(f"{source}: must be a table of {', '.join(TOP_KEYS)}; got {type(data).__name__}")
    _known(source, "", data, TOP_KEYS)
    if "description" in data and not isinstance(data["description"], str):
        raise ParameterError(f"{source}: description must be a string; got {data['description']!r}")
    units = _entries(source, data, "units", UNIT_KEYS, required=True)
    holes = _entries(source, data, "potholes", POTHOLE_KEYS, required=False)

    starts, stiffness, damping = [], [], []
    for i, unit in enumerate(units):
        where = f"{source}: units[{i}]"
        step = _integer(f"{where}.start_step", unit["start_step"], 0, "footstep 0 is the initial stance foothold")
        if starts and step <= starts[-1]:
            raise ParameterError(
                f"{where}.start_step = {step} must be greater than units[{i - 1}].start_step = {starts[-1]} "
                "(start steps strictly ascending)"
            )
        starts.append(step)
        stiffness.append(_number(f"{where}.stiffness", unit["stiffness"], *STIFFNESS_RANGE, unit="N/m", lo_open=True))
        damping.append(_number(f"{where}.damping", unit["damping"], *DAMPING_RANGE, unit="N*s/m"))

    steps, widths = [], []
    for i, hole in enumerate(holes):
        where = f"{source}: potholes[{i}]"
        step = _integer(f"{where}.step", hole["step"], scenario.FIRST_POTHOLE_STEP, "steps 0 and 1 start the walk")
        width = _number(f"{where}.width", hole["width"], 0.0, math.inf, unit="m", lo_open=True)
        _placed(source, [i], [step], [width], placement)  # reach and adjustment-step rules, per pothole
        steps.append(step)
        widths.append(width)
    for a in range(len(steps)):  # spacing: any violating pair has a violating neighbour pair, so this is exact
        for b in range(a + 1, len(steps)):
            _placed(source, [a, b], [steps[a], steps[b]], [widths[a], widths[b]], placement)

    stop = -1
    if "stop" in data:
        stop = _integer(f"{source}: stop", data["stop"], 1, "the last step of the walk")
    kwargs = dict(terrain_kwargs)
    if "friction" in data:
        friction = _number(f"{source}: friction", data["friction"], *FRICTION_RANGE)
        if "friction" in kwargs:
            raise ParameterError(
                f"{source}: friction is set in the file ({friction:g}) and given again ({kwargs['friction']}, "
                "e.g. by --friction); set it in one place"
            )
        kwargs["friction"] = friction
    kwargs.setdefault("n_units", max(scenario.N_UNITS, len(starts)))
    kwargs.setdefault("n_potholes", max(scenario.N_POTHOLES, len(steps)))
    try:
        return scenario.build_scenario(
            starts, stiffness, damping, steps, widths, stop=stop, placement=placement, **kwargs
        )
    except ParameterError as exc:
        raise ParameterError(f"{source}: {exc}") from None


def _known(source: str, where: str, table: dict, keys: tuple[str, ...]) -> None:
    for key in table:
        if key not in keys:
            raise ParameterError(f"{source}: {where}unknown key {key!r}; known: {', '.join(keys)}")


def _entries(source: str, data: dict, name: str, keys: tuple[str, ...], required: bool) -> list[dict]:
    """The list of tables ``data[name]``, each with exactly ``keys``."""
    shape = "{" + ", ".join(keys) + "}"
    if name not in data:
        if required:
            raise ParameterError(f"{source}: missing key {name!r} (a list of {shape} tables, at least one)")
        return []
    entries = data[name]
    if not isinstance(entries, list) or (required and not entries):
        raise ParameterError(f"{source}: {name} must be a {'non-empty ' if required else ''}list of {shape} "
                             f"tables ([[{name}]] in TOML); got {entries!r}")
    for i, entry in enumerate(entries):
        if not isinstance(entry, dict):
            raise ParameterError(f"{source}: {name}[{i}] must be a table {shape}; got {entry!r}")
        _known(source, f"{name}[{i}]: ", entry, keys)
        for key in keys:
            if key not in entry:
                raise ParameterError(f"{source}: {name}[{i}]: missing key {key!r} (each entry needs {', '.join(keys)})")
    return entries


def _integer(name: str, value: Any, lo: int, why: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= MAX_STEP:
        raise ParameterError(f"{name} must be an integer in [{lo}, {MAX_STEP}] ({why}); got {value!r}")
    return value


def _number(name: str, value: Any, lo: float, hi: float, *, unit: str = "", lo_open: bool = False) -> float:
    hi_open = math.isinf(hi)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f"{name} must be a number{f' in {unit}' if unit else ''}; got {value!r}")
    check_range(name, value, lo, hi, unit=unit, lo_open=lo_open, hi_open=hi_open)  # rejects NaN and +-inf
    return float(value)


_POTHOLE_NAME = re.compile(r"^potholes? \d+ \(step [^)]*\)( and \d+ \(step [^)]*\))?:? ")


def _placed(source: str, index: list[int], steps: list, widths: list, placement: scenario.Placement | None) -> None:
    """``scenario.pothole_intervals``'s checks on ``potholes[index]``; its messages re-addressed to the entries."""
    try:
        scenario.pothole_intervals(steps, widths, placement)
    except ParameterError as exc:
        text = str(exc)
        rest = _POTHOLE_NAME.sub("", text, count=1)
        if rest == text:  # not a per-pothole message (e.g. a bad placement): keep it whole
            raise ParameterError(f"{source}: {text}") from None
        names = " and ".join(f"potholes[{i}] (step {s}, width {w:g} m)" for i, s, w in zip(index, steps, widths))
        raise ParameterError(f"{source}: {names}{':' if len(index) == 1 else ''} {rest}") from None


def preset_data(name: str, *, damping_unit: str = "printed", order: str = "sort") -> dict:
    """The terrain-file dict of ``scenario.preset(name, damping_unit=..., order=...)`` (same tables, same merge)."""
    check_choice("preset", name, scenario.list_presets())
    k_table, c_table, p_table = scenario.PRESETS[name]
    k = tables.interpret(k_table)
    c = tables.interpret(c_table, damping_unit=damping_unit, order=order)
    holes = tables.interpret(p_table)
    starts, stiffness, damping = scenario.merge_sequences(
        k["start_step"], k["stiffness"], c["start_step"], c["damping"]
    )
    stop = max((s for s in (k.attrs["stop"], c.attrs["stop"]) if s is not None), default=-1)
    data: dict[str, Any] = {
        "description": f"scenario.preset({name!r}, damping_unit={damping_unit!r}, order={order!r}): stiffness of "
        f"Table {k_table}, damping of Table {c_table}, potholes of Table {p_table} (docs/tables.md)",
    }
    if stop > 0:
        data["stop"] = int(stop)
    data["units"] = [
        {"start_step": int(s), "stiffness": float(kv), "damping": float(cv)}
        for s, kv, cv in zip(starts, stiffness, damping)
    ]
    data["potholes"] = [{"step": int(s), "width": float(w)} for s, w in zip(holes["step"], holes["width"])]
    return data


def _float_text(value: float) -> str:
    """Shortest TOML float that reads back as ``value`` exactly: 0.21, 7.0e4, 2.287e5."""
    value = float(value)
    if value == 0.0 or 1e-3 <= abs(value) < 1e3:
        return repr(value)
    for digits in range(17):
        mantissa, exponent = f"{value:.{digits}e}".split("e")
        if float(f"{mantissa}e{exponent}") == value:
            return f"{mantissa if '.' in mantissa else mantissa + '.0'}e{int(exponent)}"
    return repr(value)  # pragma: no cover - 17 digits always round-trip


def to_toml(data: dict) -> str:
    """A terrain-file dict as TOML text (floats read back exactly)."""
    lines = []
    if "description" in data:
        lines.append(f"description = {json.dumps(data['description'])}")
    if "stop" in data:
        lines.append(f"{'stop = ' + str(int(data['stop'])):<24}# last step of the walk")
    if "friction" in data:
        lines.append(f"{'friction = ' + _float_text(data['friction']):<24}# Coulomb coefficient")
    for unit in data.get("units", []):
        lines += [
            "", "[[units]]",
            f"{'start_step = ' + str(int(unit['start_step'])):<24}# footstep index",
            f"{'stiffness = ' + _float_text(unit['stiffness']):<24}# N/m",
            f"{'damping = ' + _float_text(unit['damping']):<24}# N*s/m",
        ]
    for hole in data.get("potholes", []):
        lines += [
            "", "[[potholes]]",
            f"{'step = ' + str(int(hole['step'])):<24}# span step",
            f"{'width = ' + _float_text(hole['width']):<24}# m",
        ]
    return "\n".join(lines) + "\n"
