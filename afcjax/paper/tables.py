"""The paper's Tables 2-9 as data: verbatim, their printed defects, and an interpreted view.

``afcjax/paper/data/table{n}.csv`` holds every cell of Table n exactly as printed in
the text extraction of the article (``seed-paper.md``), LaTeX markup and
defects included; the first CSV row is the printed header. Three views:

- ``load_table(n)``: the print, every cell a string (``"0.7000"`` stays
  ``"0.7000"``; Table 7's two side-by-side halves keep their duplicated
  column names; the "Stop" rows stay rows).
- ``afcjax.paper.table_defects.anomalies(n)`` / ``report(n)``: the printed
  defects, found by checks on the data (docs/tables.md lists and discusses them).
- ``interpret(n, damping_unit=..., order=...)``: numbers in SI units with the
  documented resolutions: the "Stop" row moves to ``attrs["stop"]``; start
  steps that are not ascending are sorted (``order="sort"``) or the rows off
  the longest ascending run dropped (``order="drop"``); the damping of Tables
  6 and 8 is read in 1e5 N*s/m as printed (``damping_unit="printed"``) or as a
  unit slip for 1e3 N*s/m (``"slip"``). ``attrs["changes"]`` says what the
  interpretation changed.

A user-supplied table (a CSV path or a DataFrame, ``source=``) goes through
the same column check and interpretation.
"""
from __future__ import annotations

import csv
import io
import os
import re
from decimal import Decimal, InvalidOperation
from importlib import resources
from typing import Union

import numpy as np
import pandas as pd

from afcjax.validation import ParameterError, check_choice

TABLE_NUMBERS = (2, 3, 4, 5, 6, 7, 8, 9)
COMPLIANCE_TABLES = {5: "stiffness", 6: "damping", 8: "damping"}  # quantity per start-step table
POTHOLE_TABLES = (7, 9)
DAMPING_UNITS = {"printed": 1e5, "slip": 1e3}  # N*s/m per printed unit of Tables 6 and 8
ORDERS = ("sort", "drop")
TEXT_WIDTH_RANGE = (0.19, 0.25)  # m: section 4.2.2, "the width of each pothole, ranging from 0.19 m to 0.25 m"
# (stiffness, damping, potholes) tables of the two walks of Fig. 6, our reading: Table 7 is "potholes I",
# Table 9 "potholes II"; the print has one stiffness table, so both walks use Table 5.
PAIRINGS = {"I": (5, 6, 7), "II": (5, 8, 9)}

TITLES = {
    2: "TABLE 2: Parameters of 4 mm poplar particle board and semirigid PVC mat.",
    3: "TABLE 3: Set of coefficients of stiffness of the compliant ground ($\\times 10^4$ N/m).",
    4: "TABLE 4: Set of coefficients of damping of the compliant ground ($\\times 10^4$ N·s/m).",
    5: "TABLE 5: Distribution of the coefficients of stiffness of the compliant ground.",
    6: "TABLE 6: Distribution of the coefficients of damping of the compliant ground.",
    7: "TABLE 7: Series of widths and locations of potholes I.",
    8: "TABLE 8: Distribution of the coefficients of damping of the compliant ground.",
    9: "TABLE 9: Series of widths and locations of potholes II.",
}

_K5 = "k_i ($\\times 10^5$ N/m)"
_C5 = "c_i ($\\times 10^5$ N·s/m)"
_POTHOLE_COLUMNS = ("i", "W_{gi} (m)", "P_i")
COLUMNS = {  # printed column names each table must have (Table 7 prints the pothole triple twice)
    2: ("", "Semi-PV", "Poplar particle board"),
    3: ("k1", "k2", "k3", "k4", "k5"),
    4: ("c1", "c2", "c3", "c4", "c5"),
    5: ("i", _K5, "j_i"),
    6: ("i", _C5, "j_i"),
    7: _POTHOLE_COLUMNS,
    8: ("i", _C5, "j_i"),
    9: _POTHOLE_COLUMNS,
}
_SETS = {3: ("stiffness", 4), 4: ("damping", 4)}  # quantity, SI = printed x 10^exponent (the titles)
_STIFFNESS_EXPONENT = 5  # Table 5: printed in 1e5 N/m (its column header)
_TABLE2_ROWS = {
    "Elastic modular": "elastic_modulus",
    "Equivalent coefficient of stiffness": "stiffness",
    "Equivalent coefficient of damping": "damping",
}
_TABLE2_MATERIALS = {"Semi-PV": "semirigid PVC mat", "Poplar particle board": "poplar particle board"}
_TABLE2_UNITS = {"GPa": 9, "N/m": 0, "N·s/m": 0}  # SI exponent of each printed unit
_TABLE2_CELL = re.compile(r"^\s*([0-9.]+)\s*(?:×\s*10\^(-?\d+))?\s*(GPa|N/m|N·s/m)\s*$")

Source = Union[str, os.PathLike, pd.DataFrame, None]


def check_number(n: int) -> None:
    if n not in TABLE_NUMBERS:
        raise ParameterError(f"table number must be one of {list(TABLE_NUMBERS)}; got {n!r}")


def _frame(rows: list[list[str]]) -> pd.DataFrame:
    return pd.DataFrame(rows[1:], columns=rows[0])


def load_table(n: int, source: Source = None) -> pd.DataFrame:
    """Table ``n`` (2-9) exactly as printed: header = printed column names, every cell a string.

    ``source``: None for the shipped print, or a CSV path / DataFrame holding
    a table in the same layout. Raises ``ParameterError`` naming the table and
    the missing column when a printed column is absent.
    """
    check_number(n)
    if source is None:
        where = "shipped"
        text = resources.files("afcjax.paper").joinpath("data", f"table{n}.csv").read_text(encoding="utf-8")
        frame = _frame(list(csv.reader(io.StringIO(text))))
    elif isinstance(source, pd.DataFrame):
        where = "DataFrame"
        frame = source.astype(str)
    else:
        where = os.fspath(source)
        with open(where, newline="", encoding="utf-8") as f:
            frame = _frame(list(csv.reader(f)))
    missing = [c for c in COLUMNS[n] if c not in frame.columns]
    if missing:
        raise ParameterError(
            f"table {n} ({where}) is missing column {missing[0]!r}; expected columns {list(COLUMNS[n])}, "
            f"got {list(frame.columns)}"
        )
    return frame


def _number(n: int, column: str, row: int, text: str, *, integer: bool = False, exponent: int = 0) -> float:
    """A printed cell times 10^exponent, converted from its decimal text (so 0.7 x 10^5 is 70000.0
    exactly); ``row`` is 1-based in the print."""
    try:
        value = float(Decimal(text.strip()).scaleb(exponent))
    except InvalidOperation:
        value = float("nan")
    if not np.isfinite(value) or (integer and value != round(value)):
        kind = "an integer" if integer else "a finite number"
        raise ParameterError(f"table {n}, column {column!r}, row {row}: must be {kind}; got {text!r}")
    return value


def split_stop(n: int, frame: pd.DataFrame) -> tuple[pd.DataFrame, int | None]:
    """Rows of a start-step table without its "Stop" row, and the Stop step (None when absent)."""
    value = COLUMNS[n][1]
    is_stop = frame[value].str.strip() == "Stop"
    stops = [int(_number(n, "j_i", r + 1, frame["j_i"].iloc[r], integer=True)) for r in np.flatnonzero(is_stop)]
    return frame[~is_stop.to_numpy()], (max(stops) if stops else None)


def start_step_rows(
    n: int, source: Source = None, exponent: int = 0
) -> tuple[np.ndarray, np.ndarray, np.ndarray, int | None]:
    """(i, start step j_i, value x 10^exponent) of a start-step table in printed order, and its Stop."""
    rows, stop = split_stop(n, load_table(n, source))
    value = COLUMNS[n][1]
    i = np.array([_number(n, "i", r + 1, t, integer=True) for r, t in enumerate(rows["i"])], dtype=int)
    j = np.array([_number(n, "j_i", r + 1, t, integer=True) for r, t in enumerate(rows["j_i"])], dtype=int)
    v = np.array([_number(n, value, r + 1, t, exponent=exponent) for r, t in enumerate(rows[value])])
    return i, j, v, stop


def pothole_rows(n: int, source: Source = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(i, width W_gi in m, step P_i) of a pothole table, side-by-side blocks stacked in order of i."""
    frame = load_table(n, source)
    names = list(frame.columns)
    blocks = [k for k in range(len(names) - 2) if tuple(names[k : k + 3]) == _POTHOLE_COLUMNS]
    if not blocks:
        raise ParameterError(
            f"table {n}: columns {list(_POTHOLE_COLUMNS)} must appear side by side in this order; got {names}"
        )
    out = []
    for k in blocks:
        for r in range(len(frame)):
            cells = [frame.iat[r, k + m] for m in range(3)]
            if all(c.strip() for c in cells):
                out.append(
                    (
                        _number(n, names[k], r + 1, cells[0], integer=True),
                        _number(n, names[k + 1], r + 1, cells[1]),
                        _number(n, names[k + 2], r + 1, cells[2], integer=True),
                    )
                )
    arr = np.array(sorted(out)).reshape(-1, 3)
    return arr[:, 0].astype(int), arr[:, 1], arr[:, 2].astype(int)


def _ascending_run(steps: np.ndarray) -> list[int]:
    """Indices of a longest strictly increasing subsequence of ``steps`` (the earliest on ties)."""
    best = [1] * len(steps)
    prev = [-1] * len(steps)
    for a in range(len(steps)):
        for b in range(a):
            if steps[b] < steps[a] and best[b] + 1 > best[a]:
                best[a], prev[a] = best[b] + 1, b
    a = int(np.argmax(best))
    keep = []
    while a >= 0:
        keep.append(a)
        a = prev[a]
    return keep[::-1]


def interpret(n: int, *, damping_unit: str = "printed", order: str = "sort", source: Source = None) -> pd.DataFrame:
    """Table ``n`` as numbers in SI units, with the documented resolutions of its defects.

    Returns, by table:

    - 2: index = material, columns ``elastic_modulus`` (Pa), ``stiffness``
      (N/m), ``damping`` (N*s/m);
    - 3 / 4: index = printed name (k1..k5 / c1..c5), column ``stiffness``
      (N/m) / ``damping`` (N*s/m);
    - 5 / 6 / 8: columns ``i``, ``start_step`` (footstep index j_i) and
      ``stiffness`` (N/m, Table 5) or ``damping`` (N*s/m, Tables 6, 8),
      ascending in ``start_step``; ``attrs["stop"]`` the printed Stop step;
    - 7 / 9: columns ``i``, ``step`` (P_i, the span step), ``width`` (m).

    ``damping_unit`` ("printed": 1e5 N*s/m, "slip": 1e3 N*s/m) applies to
    Tables 6 and 8. ``order`` resolves start steps that are not ascending:
    "sort" keeps every printed (start step, value) pair and sorts by start
    step; "drop" keeps the longest ascending run of rows in printed order.
    Two rows starting at the same step are an error either way.
    ``attrs["changes"]`` lists what was changed relative to the print.
    """
    check_number(n)
    check_choice("damping_unit", damping_unit, tuple(DAMPING_UNITS))
    check_choice("order", order, ORDERS)
    if n == 2:
        return _interpret_table2(load_table(2, source))
    if n in _SETS:
        frame = load_table(n, source)
        name, exponent = _SETS[n]
        values = [_number(n, c, 1, frame[c].iloc[0], exponent=exponent) for c in COLUMNS[n]]
        return pd.DataFrame({name: values}, index=list(COLUMNS[n]))
    if n in POTHOLE_TABLES:
        i, width, step = pothole_rows(n, source)
        return pd.DataFrame({"i": i, "step": step, "width": width})
    return _interpret_start_steps(n, damping_unit, order, source)


def _interpret_table2(frame: pd.DataFrame) -> pd.DataFrame:
    out = {}
    for printed, material in _TABLE2_MATERIALS.items():
        values = {}
        for r, label in enumerate(frame[""]):
            if label in _TABLE2_ROWS:
                cell = frame[printed].iloc[r]
                match = _TABLE2_CELL.match(cell)
                if match is None:
                    raise ParameterError(f"table 2, column {printed!r}, row {r + 1}: cannot read {cell!r}")
                mantissa, exponent, unit = match.groups()
                shift = int(exponent or 0) + _TABLE2_UNITS[unit]
                values[_TABLE2_ROWS[label]] = float(Decimal(mantissa).scaleb(shift))
        out[material] = values
    return pd.DataFrame(out).T[list(_TABLE2_ROWS.values())]


def _interpret_start_steps(n: int, damping_unit: str, order: str, source: Source) -> pd.DataFrame:
    quantity = COMPLIANCE_TABLES[n]
    scale = 10.0**_STIFFNESS_EXPONENT if quantity == "stiffness" else DAMPING_UNITS[damping_unit]
    i, j, v, stop = start_step_rows(n, source, exponent=int(round(np.log10(scale))))
    changes = []
    if np.any(np.diff(j) <= 0):
        if order == "sort":
            keep = list(np.argsort(j, kind="stable"))
            changes.append(f"rows reordered by start step: printed rows {[int(i[k]) for k in keep]}")
        else:
            keep = _ascending_run(j)
            dropped = [int(i[k]) for k in sorted(set(range(len(j))) - set(keep))]
            changes.append(f"rows off the longest ascending run of start steps dropped: printed rows {dropped}")
        i, j, v = i[keep], j[keep], v[keep]
    repeated = j[1:][np.diff(j) == 0]
    if repeated.size:
        raise ParameterError(f"table {n}: two units start at the same step j_i = {int(repeated[0])}")
    if quantity == "damping" and damping_unit == "slip":
        changes.append("damping read in 1e3 N*s/m (unit slip) instead of the printed 1e5 N*s/m")
    frame = pd.DataFrame({"i": i, "start_step": j, quantity: v})
    frame.attrs.update(stop=stop, changes=changes)
    return frame
