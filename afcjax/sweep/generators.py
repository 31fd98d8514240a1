"""The values of a sweep axis given by a generator table (``{ linspace = [a, b], num = n }`` ..., docs/sweeps.md),
and the map scale of a value list."""
from __future__ import annotations

import math
import zlib
from typing import Any

import numpy as np

GENERATORS = ("linspace", "logspace", "uniform", "loguniform", "range")
LOG_KINDS = ("logspace", "loguniform")
RANDOM_KINDS = ("uniform", "loguniform")
MAX_AXIS_VALUES = 1_000_000  # values of one axis (a generator's num, a range's length)
MAX_SEED = 2**63 - 1  # seeds of random draws (sweep.seed, a generator's seed): numpy's SeedSequence takes any int >= 0


def expand(value: dict, path: str, seed: int) -> tuple[tuple, str, str]:
    """(values, kind, map scale) of the generator table ``value`` of axis ``path``; ``seed``: the spec's, from
    which random draws without a ``seed`` of their own derive theirs (with the path's CRC-32). ValueError with
    the problem (the caller names the key) for a table that is not exactly one valid generator."""
    kinds = [g for g in GENERATORS if g in value]
    if len(kinds) != 1:
        raise ValueError(f"give exactly one of {', '.join(GENERATORS)}; got keys {sorted(value)}")
    kind = kinds[0]
    allowed = {kind, "num", "seed"} if kind in RANDOM_KINDS else {kind} if kind == "range" else {kind, "num"}
    extra = set(value) - allowed
    if extra:
        raise ValueError(f"unknown key(s) {sorted(extra)} for {kind}; allowed: {sorted(allowed)}")
    bounds = value[kind]
    if kind == "range":
        if not (isinstance(bounds, list) and len(bounds) in (2, 3) and all(_is_int(b) for b in bounds)):
            raise ValueError(f"range must be [start, stop] or [start, stop, step] integers; got {bounds!r}")
        if len(bounds) == 3 and bounds[2] == 0:
            raise ValueError(f"range step must be a non-zero integer; got {bounds!r}")
        if len(range(*bounds)) > MAX_AXIS_VALUES:
            raise ValueError(f"range {bounds} has {len(range(*bounds))} values, more than {MAX_AXIS_VALUES}")
        values = tuple(range(*bounds))
        if not values:
            raise ValueError(f"range {bounds} is empty")
        return values, kind, "linear"
    if not (isinstance(bounds, list) and len(bounds) == 2 and all(is_number(b) and math.isfinite(b) for b in bounds)):
        raise ValueError(f"{kind} must be [low, high] finite numbers; got {bounds!r}")
    if kind in RANDOM_KINDS and not bounds[0] < bounds[1]:
        raise ValueError(f"{kind} draws from [low, high], low < high; got {bounds!r}")
    num = value.get("num")
    if isinstance(num, bool) or not isinstance(num, int) or not 1 <= num <= MAX_AXIS_VALUES:
        raise ValueError(f"{kind} needs an integer num in [1, {MAX_AXIS_VALUES}]; got {num!r}")
    lo, hi = (float(b) for b in bounds)
    if kind in LOG_KINDS and not (lo > 0 and hi > 0):
        raise ValueError(f"{kind} bounds must be > 0; got {bounds!r}")
    if kind == "linspace":
        values = np.linspace(lo, hi, num)
    elif kind == "logspace":
        values = np.geomspace(lo, hi, num)
    else:
        draw_seed = value.get("seed", [seed, zlib.crc32(path.encode())])
        if "seed" in value and not (_is_int(draw_seed) and 0 <= draw_seed <= MAX_SEED):
            raise ValueError(f"{kind} seed must be an integer in [0, {MAX_SEED}]; got {draw_seed!r}")
        rng = np.random.default_rng(draw_seed)
        values = rng.uniform(lo, hi, num) if kind == "uniform" else np.exp(rng.uniform(np.log(lo), np.log(hi), num))
    return tuple(float(v) for v in values), kind, "log" if kind in LOG_KINDS else "linear"


def _is_int(v: Any) -> bool:
    """An integer, not a boolean (TOML's ``true`` is Python's 1)."""
    return isinstance(v, int) and not isinstance(v, bool)


def is_number(v: Any) -> bool:
    """A number (int or float), not a boolean."""
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def value_scale(values: list) -> str:
    """``log`` for >= 3 positive values with a constant ratio, ``linear`` for other numbers, else categorical."""
    if not all(is_number(v) for v in values):
        return "categorical"
    v = np.sort(np.asarray(values, dtype=float))
    if v.size >= 3 and v[0] > 0:
        ratios = v[1:] / v[:-1]
        if np.all(ratios > 1.0) and np.ptp(np.log(ratios)) < 0.01 * np.mean(np.log(ratios)) + 1e-12:
            return "log"
    return "linear"
