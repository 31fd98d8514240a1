"""A sweep's rows: the outcome columns of every walk (status, fall, speed tracking, distance, work), the
ground summaries, the swept and main parameter columns, and their Arrow types and units."""
from __future__ import annotations

import json
from typing import Any

import numpy as np
import pyarrow as pa

from afcjax.physics.terrain import is_real
from afcjax.sim import status as st
from afcjax.sim.records import WalkResult
from afcjax.sweep import registry
from afcjax.sweep.builder import get_path
from afcjax.sweep.spec import Spec


# Fixed parameters written as columns of every row (besides the swept ones and [params]).
MAIN_PATHS = ("gait.step_length", "gait.final_com_x", "gait.initial_speed", "robot.with_cage")


# Outcome columns: name -> (Arrow type, unit, meaning).
OUTCOMES = {
    "walk_index": (pa.int64(), "", "position of the walk in the spec's expansion (0-based)"),
    "status": (pa.string(), "", "final status name (afcjax.status)"),
    "status_code": (pa.int32(), "", "final status code (afcjax.status)"),
    "success": (pa.bool_(), "", "status == completed (walked max_cycles cycles)"),
    "cycles": (pa.int32(), "", "completed walking cycles"),
    "fall_cycle": (pa.int32(), "", "1-based cycle in which the walk fell or failed; null if it did not"),
    "fall_cause": (pa.string(), "", "status name of the fall or failure; null if none"),
    "u_f_min": (pa.float64(), "m/s", "smallest CoM end velocity u_f over completed cycles (NaN if none)"),
    "u_f_final": (pa.float64(), "m/s", "u_f of the last completed cycle (NaN if none)"),
    "speed_reference": (pa.string(), "", "'u_fd' (controller's desired speed) or 'own_mean' (mean u_f)"),
    "u_ref": (pa.float64(), "m/s", "reference velocity of the error: mean u_fd or mean u_f over completed cycles"),
    "u_f_error_rms": (pa.float64(), "m/s", "RMS over completed cycles of u_f - reference (u_fd per cycle or mean u_f)"),
    "u_f_error_rel": (pa.float64(), "", "u_f_error_rms / u_ref"),
    "distance": (pa.float64(), "m", "sum of step lengths L_S over completed cycles"),
    "walk_time": (pa.float64(), "s", "time of the last completed touchdown"),
    "mean_speed": (pa.float64(), "m/s", "distance / walk_time"),
    "sim_time": (pa.float64(), "s", "simulated time at the end or the fall"),
    "max_penetration": (pa.float64(), "m", "deepest foot penetration over supported ground"),
    "actuator_work": (pa.float64(), "J", "actuator work from WalkResult.actuator_work; NaN where the result has none"),
    "cost_of_transport": (pa.float64(), "", "actuator_work / (robot mass * g * distance); NaN without actuator_work"),
}


# Summaries of each walk's whole ground (derived, not settable): name -> (Arrow type, unit, meaning).
# They make Monte Carlo maps over random terrains possible (e.g. --x ground.max_pothole_width).
GROUND_COLUMNS = {
    "ground.pothole_count": (pa.int32(), "", "number of potholes of the ground"),
    "ground.max_pothole_width": (pa.float64(), "m", "widest pothole of the ground (0 without potholes)"),
    "ground.min_stiffness": (pa.float64(), "N/m", "smallest ground-unit stiffness k"),
    "ground.min_damping": (pa.float64(), "N*s/m", "smallest ground-unit damping c"),
}


def _arrow_type(values) -> pa.DataType:
    values = list(values)
    if all(isinstance(v, bool) for v in values):
        return pa.bool_()
    if all(isinstance(v, int) and not isinstance(v, bool) for v in values):
        return pa.int64()
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
        return pa.float64()
    return pa.string()


def column_types(spec: Spec) -> dict[str, pa.DataType]:
    """Arrow type of every parameter column (from the spec, so every chunk has one schema)."""
    types = {a.path: pa.int64() if a.kind == "range" else _arrow_type(a.values) for a in spec.axes}
    for path, value in spec.params.items():
        types[path] = _arrow_type([value])
    types.setdefault("controller", pa.string())
    types.setdefault("terrain.builder", pa.string())
    controllers = [spec.controller] + [e for a in spec.axes if a.path == "controller" for e in a.values]
    if any(e["name"] == "strategy" for e in controllers):
        types.setdefault("strategy", pa.string())  # the variant of the strategy controller's leaves
    for path in MAIN_PATHS:
        types.setdefault(path, pa.bool_() if path == "robot.with_cage" else pa.float64())
    return types


def cell_value(value: Any) -> Any:
    """A parameter value as a table cell: controllers by label, lists and tables as JSON."""
    if isinstance(value, dict) and "label" in value:
        return value["label"]
    if isinstance(value, (list, tuple, dict)):
        return json.dumps(value)
    return value


def param_column(spec: Spec, points: list[dict], batch: Any, path: str) -> list:
    """One parameter column of a chunk: swept values, fixed values, or read from the stacked ``batch``."""
    n = len(points)
    if path in points[0]:
        return [cell_value(p[path]) for p in points]
    if path in spec.params:
        return [spec.params[path]] * n
    if path == "controller":
        return [spec.controller["label"]] * n
    if path == "terrain.builder":
        return [spec.terrain["builder"]] * n
    if path == "strategy":
        return registry.strategy_names(batch.policy, n)
    value = get_path(batch, path)
    return [value] * n if isinstance(value, bool) else np.asarray(value, dtype=np.float64).tolist()


def outcomes(result: WalkResult, params: Any, has_target_speed: bool) -> dict[str, np.ndarray]:
    """Per-walk outcome arrays (see ``OUTCOMES``) from a batched, host-side ``WalkResult``.

    ``params`` is the batched ``WalkParams`` (for the robot's mass and g in
    the cost of transport). Statistics run over the completed cycles.
    """
    status = np.asarray(result.status).astype(np.int32)
    cycles = np.asarray(result.cycles).astype(np.int32)
    rec = result.records
    u_f = np.asarray(rec.u_f, dtype=np.float64)
    mask = np.arange(u_f.shape[1])[None, :] < cycles[:, None]  # the first `cycles` rows are written
    count = mask.sum(axis=1)
    any_cycle = count > 0
    last = np.maximum(cycles - 1, 0)[:, None]

    def mean(x):
        return np.where(any_cycle, np.where(mask, x, 0.0).sum(axis=1) / np.maximum(count, 1), np.nan)

    u_f_min = np.where(any_cycle, np.where(mask, u_f, np.inf).min(axis=1), np.nan)
    u_f_final = np.where(any_cycle, np.take_along_axis(u_f, last, axis=1)[:, 0], np.nan)
    reference = np.asarray(rec.u_fd, dtype=np.float64) if has_target_speed else mean(u_f)[:, None]
    u_ref = mean(np.broadcast_to(reference, u_f.shape))
    err = np.sqrt(mean((u_f - reference) ** 2))
    distance = np.where(mask, np.asarray(rec.step_length, dtype=np.float64), 0.0).sum(axis=1)
    walk_time = np.where(any_cycle, np.take_along_axis(np.asarray(rec.t, dtype=np.float64), last, axis=1)[:, 0], np.nan)
    fell = status >= st.STALL
    robot = params.robot
    weight = np.asarray(robot.total_mass, dtype=np.float64) * np.asarray(robot.gravity, dtype=np.float64)
    work = getattr(result, "actuator_work", None)
    work = np.full(status.shape, np.nan) if work is None else np.asarray(work, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        return {
            "status": np.array([st.name(s) for s in status], dtype=object),
            "status_code": status,
            "success": status == st.COMPLETED,
            "cycles": cycles,
            "fall_cycle": np.ma.masked_array(cycles + 1, mask=~fell),
            "fall_cause": np.ma.masked_array(np.array([st.name(s) for s in status], dtype=object), mask=~fell),
            "u_f_min": u_f_min,
            "u_f_final": u_f_final,
            "speed_reference": np.full(status.shape, "u_fd" if has_target_speed else "own_mean", dtype=object),
            "u_ref": u_ref,
            "u_f_error_rms": err,
            "u_f_error_rel": err / u_ref,
            "distance": distance,
            "walk_time": walk_time,
            "mean_speed": np.where(any_cycle, distance / walk_time, np.nan),
            "sim_time": np.asarray(result.time, dtype=np.float64),
            "max_penetration": np.asarray(result.max_penetration, dtype=np.float64),
            "actuator_work": work,
            "cost_of_transport": work / (weight * distance),
        }


def ground_summary(terrain: Any) -> dict[str, np.ndarray]:
    """``GROUND_COLUMNS`` of a stacked (walks first) ``Terrain``, padding entries left out."""
    units = is_real(terrain.unit_start)
    start, end = np.asarray(terrain.pothole_start), np.asarray(terrain.pothole_end)
    holes = is_real(start)
    return {
        "ground.pothole_count": holes.sum(axis=1).astype(np.int32),
        "ground.max_pothole_width": np.max(end - start, axis=1, where=holes, initial=0.0),
        "ground.min_stiffness": np.where(units, np.asarray(terrain.unit_stiffness), np.inf).min(axis=1),
        "ground.min_damping": np.where(units, np.asarray(terrain.unit_damping), np.inf).min(axis=1),
    }


def arrow_array(values: Any, type_: pa.DataType) -> pa.Array:
    if isinstance(values, np.ma.MaskedArray):
        return pa.array(values.data, type=type_, mask=np.ma.getmaskarray(values))
    return pa.array(values, type=type_)
