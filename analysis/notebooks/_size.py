"""Notebook sizes: ``AFCJAX_NOTEBOOK_SIZE=smoke`` (CI: seconds of simulation, the same code path) or
``full`` (the default: the figures in docs/figures, written only at full size)."""
from __future__ import annotations

import os
import pathlib

SIZE = os.environ.get("AFCJAX_NOTEBOOK_SIZE", "full")
if SIZE not in ("smoke", "full"):
    raise ValueError(f"AFCJAX_NOTEBOOK_SIZE must be 'smoke' or 'full'; got {SIZE!r}")
FULL = SIZE == "full"
ROOT = pathlib.Path(__file__).resolve().parents[2]
FIGURES = ROOT / "docs" / "figures" if FULL else ROOT / "out" / "notebooks-smoke"
FIGURES.mkdir(parents=True, exist_ok=True)


def pick(smoke, full):
    """The smoke or the full value of a setting."""
    return full if FULL else smoke
