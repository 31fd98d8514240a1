"""The grounds of ``afcjax.paper.generator.random_scenario`` for many seeds at once: one stacked ``Terrain``
(NumPy leaves, a leading walk axis), the same bit for bit as each seed's own ``random_scenario(seed, ...).terrain``.

The draws are ``random_scenario``'s, in its order, from each seed's ``np.random.default_rng(seed)``
(``afcjax.sweep.seeded_draws``); the ground is what ``scenario.build_scenario`` makes of them: unit starts
1 + cumulative unit lengths (footsteps), log-uniform k (N/m) and c (N*s/m), potholes at span steps P with
widths W (m) placed by ``placement`` (landing: [P L_S - margin - W, ... + W), takeoff: [(P - 1) L_S + margin,
... + W)), padded to ``n_units`` / ``n_potholes`` as ``afcjax.physics.terrain.ground`` pads. Float leaves
have the dtype ``jnp.asarray`` gives them there (float32 unless JAX_ENABLE_X64), ``pothole_step`` int32.

``dist.validate`` runs first, as in ``random_scenario``: it proves every draw of the distribution obeys the
pothole rules (the widest potholes at the closest spacing); the stacked terrain's own ``validate`` (the
sweep's batch check) checks the intervals again, on whole columns.
"""
from __future__ import annotations

import dataclasses

import jax
import numpy as np

from afcjax.paper.generator import TerrainDistribution
from afcjax.paper.scenario import N_POTHOLES, N_UNITS, Placement
from afcjax.physics.terrain import NO_SPAN_STEP, PAD, Terrain
from afcjax.sweep.seeded_draws import SeededDraws

_ARRAY_FIELDS = ("unit_start", "unit_stiffness", "unit_damping", "pothole_start", "pothole_end", "pothole_step")


def _columns(draw, count: np.ndarray, most: int) -> np.ndarray:
    """(n, most): ``draw(active)`` for column j = 0 .. most - 1, active in the streams with j < ``count``."""
    return np.stack([draw(j < count) for j in range(most)] or [np.zeros(count.size, np.int64)], axis=1)[:, :most]


def _log_uniform(draws: SeededDraws, lo: float, hi: float, count: np.ndarray, most: int) -> np.ndarray:
    """(n, most) log-uniform draws on [lo, hi] as the generator's ``_log_uniform``: exp(uniform(log lo, log hi))."""
    a, b = np.log(lo), np.log(hi)
    return np.exp(_columns(lambda active: draws.uniform(a, b, active), count, most))


def _padded(values: np.ndarray, count: np.ndarray, size: int, fill) -> np.ndarray:
    """(n, size): the first ``count`` columns of ``values`` per row, then ``fill`` (a number, or per row)."""
    out = np.empty((values.shape[0], size), dtype=np.result_type(values, np.asarray(fill)))
    out[:] = np.asarray(fill).reshape(-1, 1) if np.ndim(fill) else fill
    real = np.arange(values.shape[1]) < count[:, None]
    out[:, : values.shape[1]][real] = values[real]
    return out


def random_terrains(
    seeds: np.ndarray, dist: TerrainDistribution, placement: Placement, n_units: int = N_UNITS,
    n_potholes: int = N_POTHOLES,
) -> Terrain:
    """``random_scenario(s, dist, placement=placement, n_units=..., n_potholes=...).terrain`` for each seed s of
    ``seeds`` (non-negative integers), stacked on a leading axis (module docstring)."""
    dist.validate(placement, n_units, n_potholes)
    draws = SeededDraws(seeds)
    every = np.ones(len(seeds), bool)
    u = draws.integers(dist.n_units[0], dist.n_units[1] + 1, every)
    most_u = dist.n_units[1]
    lengths = _columns(lambda a: draws.integers(dist.unit_length[0], dist.unit_length[1] + 1, a), u - 1, most_u - 1)
    starts = 1 + np.concatenate([np.zeros((u.size, 1), np.int64), np.cumsum(lengths, axis=1)], axis=1)
    k = _log_uniform(draws, *dist.stiffness, u, most_u)
    c = _log_uniform(draws, *dist.damping, u, most_u)
    last = (np.arange(u.size), u - 1)
    n = draws.integers(dist.n_potholes[0], dist.n_potholes[1] + 1, every)
    most_n = dist.n_potholes[1]
    room = dist.last_step - dist.first_step - (n - 1) * dist.min_spacing
    offsets = _columns(lambda a: draws.integers(0, room + 1, a), n, most_n)
    real = np.arange(most_n) < n[:, None]
    offsets = np.sort(np.where(real, offsets, np.iinfo(np.int64).max), axis=1)
    steps = dist.first_step + dist.min_spacing * np.arange(most_n) + np.where(real, offsets, 0)
    widths = _columns(lambda a: draws.uniform(*dist.width, a), n, most_n)
    span = steps.astype(float)
    if placement.anchor == "landing":
        start = span * placement.step_length - placement.margin - widths
    else:
        start = (span - 1.0) * placement.step_length + placement.margin
    real_float = jax.dtypes.canonicalize_dtype(np.float64)  # what jnp.asarray makes of float64 in ``ground``
    leaves = {
        "unit_start": _padded(starts.astype(float), u, n_units, PAD),
        "unit_stiffness": _padded(k, u, n_units, k[last]),
        "unit_damping": _padded(c, u, n_units, c[last]),
        "pothole_start": _padded(start, n, n_potholes, PAD),
        "pothole_end": _padded(start + widths, n, n_potholes, PAD),
    }
    scalars = {f.name: np.full(u.size, f.default, dtype=np.float64) for f in dataclasses.fields(Terrain)
               if f.name not in _ARRAY_FIELDS and not f.metadata.get("static")}
    return Terrain(
        **{name: value.astype(real_float) for name, value in leaves.items()},
        pothole_step=_padded(steps, n, n_potholes, NO_SPAN_STEP).astype(np.int32),
        basis="step", **scalars,
    )
