"""Binomial confidence intervals."""
from __future__ import annotations

import numpy as np

Z_95 = 1.959963984540054  # two-sided 95 % normal quantile


def wilson_interval(successes, n, z: float = Z_95):
    """Wilson score interval (low, high) for a success probability from ``successes`` of ``n`` trials.

    Element-wise on arrays; NaN where n = 0. Unlike the normal (Wald)
    interval it stays inside [0, 1] and is sensible at 0 or n successes.
    """
    s = np.asarray(successes, dtype=np.float64)
    n = np.asarray(n, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        p = s / n
        denom = 1.0 + z**2 / n
        centre = (p + z**2 / (2.0 * n)) / denom
        half = z / denom * np.sqrt(p * (1.0 - p) / n + z**2 / (4.0 * n**2))
        low = np.where(n > 0, np.clip(centre - half, 0.0, 1.0), np.nan)
        high = np.where(n > 0, np.clip(centre + half, 0.0, 1.0), np.nan)
    return low, high
