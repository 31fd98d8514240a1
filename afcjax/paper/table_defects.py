"""The printed defects of the paper's Tables 2-9, found by checks on the data (docs/tables.md).

``anomalies(n)`` lists them (those involving table ``n``; all when None), ``report(n)`` prints them one
per line. Only Table 2's two typos are read by eye; every other defect is a check on ``afcjax.paper.tables``.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from afcjax.paper import tables


class Anomaly(NamedTuple):
    """One printed defect: the tables involved, a short kind, 1-based printed rows of ``tables[0]``
    (empty when it concerns the whole table), and a sentence describing it."""

    tables: tuple[int, ...]
    kind: str
    rows: tuple[int, ...]
    message: str


def anomalies(n: int | None = None) -> list[Anomaly]:
    """The printed defects of the shipped tables (those involving table ``n``; all when None)."""
    if n is not None:
        tables.check_number(n)
    found = (
        _typos()
        + _start_step_anomalies()
        + _copied_values()
        + _duplicate_titles()
        + _scale_anomalies()
        + _pothole_anomalies()
    )
    return [a for a in found if n is None or n in a.tables]


def report(n: int | None = None) -> str:
    """``anomalies(n)`` as text, one line each."""
    return "\n".join(f"Table {a.tables[0]} [{a.kind}]: {a.message}" for a in anomalies(n))


def _typos() -> list[Anomaly]:
    """Table 2's two misprints (read by eye; the only defects not found by a check)."""
    return [
        Anomaly((2,), "typo", (), "column header 'Semi-PV' is truncated: the title names a semirigid PVC mat"),
        Anomaly((2,), "typo", (1,), "row 'Elastic modular' means the elastic modulus"),
    ]


def _start_step_anomalies() -> list[Anomaly]:
    out = []
    for n in tables.COMPLIANCE_TABLES:
        i, j, _, stop = tables.start_step_rows(n)
        down = np.flatnonzero(np.diff(j) <= 0) + 1
        if down.size:
            out.append(
                Anomaly((n,), "start_steps_not_ascending", tuple(int(i[k - 1]) for k in down),
                        f"start steps j_i = {j.tolist()} are not ascending (row {int(i[down[0] - 1])}: "
                        f"j = {int(j[down[0] - 1])} before j = {int(j[down[0]])})")
            )
        late = np.flatnonzero(j > stop) if stop is not None else np.array([], int)
        if late.size:
            out.append(
                Anomaly((n,), "start_after_stop", tuple(int(i[k]) for k in late),
                        f"'Stop {stop}' comes before the start steps {j[late].tolist()} of rows {i[late].tolist()}")
            )
    return out


def _copied_values() -> list[Anomaly]:
    """Rows of two start-step tables with the same i and the same printed value."""
    printed = {n: tables.split_stop(n, tables.load_table(n))[0] for n in tables.COMPLIANCE_TABLES}
    out = []
    numbers = sorted(printed)
    for a_pos, a in enumerate(numbers):
        for b in numbers[a_pos + 1 :]:
            fa, fb = printed[a].set_index("i"), printed[b].set_index("i")
            same = [r for r in fa.index if r in fb.index and fa.loc[r, tables.COLUMNS[a][1]] == fb.loc[r, tables.COLUMNS[b][1]]]
            if same:
                rows = tuple(int(r) for r in same)
                values = [fa.loc[r, tables.COLUMNS[a][1]] for r in same]
                steps = ", ".join(f"{fa.loc[r, 'j_i']}/{fb.loc[r, 'j_i']}" for r in same)
                out.append(
                    Anomaly((b, a), "copied_values", rows,
                            f"rows {list(rows)} ({tables.COMPLIANCE_TABLES[b]}) print the same values {values} as the same "
                            f"rows of Table {a} ({tables.COMPLIANCE_TABLES[a]}); start steps (Table {a}/Table {b}): {steps}")
                )
    return out


def _duplicate_titles() -> list[Anomaly]:
    out = []
    for a in tables.COMPLIANCE_TABLES:
        for b in tables.COMPLIANCE_TABLES:
            if a < b and tables.TITLES[a].split(":", 1)[1] == tables.TITLES[b].split(":", 1)[1]:
                out.append(
                    Anomaly((b, a), "duplicate_title", (),
                            f"titled like Table {a} ('{tables.TITLES[b].split(': ', 1)[1]}'): two damping tables and one "
                            "stiffness table (Table 5) for two scenarios; we pair each with Table 5")
                )
    return out


def _scale_anomalies() -> list[Anomaly]:
    k_set = tables.interpret(3)["stiffness"].to_numpy()
    c_set = tables.interpret(4)["damping"].to_numpy()
    out = []
    k = tables.interpret(5)["stiffness"].to_numpy()
    above = tables.interpret(5)["i"].to_numpy()[k > k_set.max()]
    out.append(
        Anomaly((5, 3), "outside_table_3", tuple(int(r) for r in above),
                f"stiffness {k[k > k_set.max()].tolist()} N/m in rows {above.tolist()} exceeds Table 3's largest "
                f"{k_set.max():g} N/m; {int(np.sum(~np.isin(k, k_set)))} of {k.size} values are not in Table 3's set "
                "(section 4.2.2 says units were 'selected randomly from Tables 5 and 6', the tables themselves)")
    )
    for n in (6, 8):
        c = tables.interpret(n)["damping"].to_numpy()
        slip = tables.interpret(n, damping_unit="slip")["damping"].to_numpy()
        inside = np.all((slip >= c_set.min()) & (slip <= c_set.max()))
        out.append(
            Anomaly((n, 4), "damping_scale", (),
                    f"damping in 1e5 N*s/m: {c.min():g} to {c.max():g} N*s/m, {c.min() / c_set.max():.1f} to "
                    f"{c.max() / c_set.max():.1f} times Table 4's largest ({c_set.max():g} N*s/m); read in 1e3 "
                    f"(a unit slip) it is {slip.min():g} to {slip.max():g} N*s/m, "
                    + ("inside" if inside else "outside") + f" Table 4's range [{c_set.min():g}, {c_set.max():g}]; "
                    f"{int(np.sum(~np.isin(c, c_set)))} of {c.size} values are not in Table 4's set")
        )
    return out


def _pothole_anomalies() -> list[Anomaly]:
    lo, hi = tables.TEXT_WIDTH_RANGE
    stops = {n: tables.start_step_rows(n)[3] for n in tables.COMPLIANCE_TABLES}
    out = []
    for n in tables.POTHOLE_TABLES:
        i, width, step = tables.pothole_rows(n)
        outside = (width < lo - 1e-12) | (width > hi + 1e-12)
        if np.any(outside):
            out.append(
                Anomaly((n,), "width_outside_text_range", tuple(int(r) for r in i[outside]),
                        f"widths {width[outside].tolist()} m (rows {i[outside].tolist()}) are outside the "
                        f"{lo:g} to {hi:g} m range section 4.2.2 gives for Tables 5-9")
            )
        half = i.size // 2
        if half and np.array_equal(width[:half], width[half : 2 * half]):
            shift = np.unique(step[half : 2 * half] - step[:half])
            out.append(
                Anomaly((n,), "repeated_series", tuple(int(r) for r in i[half : 2 * half]),
                        f"rows {i[half:2 * half].tolist()} repeat the widths of rows {i[:half].tolist()} "
                        f"(steps shifted by {shift.tolist()}), although the widths are said to be random")
            )
    for stiffness, damping, potholes in tables.PAIRINGS.values():
        _, _, step = tables.pothole_rows(potholes)
        for m in (stiffness, damping):
            late = step[step >= stops[m]] if stops[m] is not None else step[:0]
            if late.size:
                out.append(
                    Anomaly((potholes, m), "pothole_at_stop", (),
                            f"potholes at steps {late.tolist()} are at or after 'Stop {stops[m]}' of Table {m}, "
                            "its partner in the same walk (tables.PAIRINGS): no recovery steps follow within the printed walk")
                )
    return out
