"""One walk's cycle records as rows (``afcjax walk``'s table and JSON): 1-based cycles, units in ``CYCLE_UNITS``."""
from __future__ import annotations

import numpy as np

CYCLE_COLUMNS = ("t", "u_i", "v_i", "x_i", "y_i", "u_f", "v_f", "x_f", "y_f", "step_length", "x_fc", "u_fd", "lam")
CYCLE_UNITS = {"cycle": "1-based", "t": "s", "u_i": "m/s", "v_i": "m/s", "x_i": "m", "y_i": "m", "u_f": "m/s", "v_f": "m/s",
          "x_f": "m", "y_f": "m", "step_length": "m", "x_fc": "m", "u_fd": "m/s", "lam": "1"}


def cycle_rows(result, has_desired_speed: bool) -> list[dict]:
    """One dict per completed cycle (keys ``CYCLE_COLUMNS``, units ``CYCLE_UNITS``); u_fd is None for a policy
    without a desired speed (the fixed gait)."""
    n = int(result.cycles)
    rec = result.records
    rows = []
    for i in range(n):
        row = {"cycle": i + 1}
        row.update({name: float(np.asarray(getattr(rec, name))[i]) for name in CYCLE_COLUMNS})
        if not has_desired_speed:
            row["u_fd"] = None
        rows.append(row)
    return rows


def cycle_table(rows: list[dict]) -> str:
    """The rows of ``cycle_rows`` as the fixed-width text table ``afcjax walk`` prints."""
    head = ["cycle", "t[s]", "u_i[m/s]", "x_i[m]", "y_i[m]", "u_f[m/s]", "v_f[m/s]", "x_f[m]", "L_S[m]", "x_fc[m]",
            "lambda"]
    keys = ["cycle", "t", "u_i", "x_i", "y_i", "u_f", "v_f", "x_f", "step_length", "x_fc", "lam"]
    lines = ["  ".join(f"{h:>9}" for h in head)]
    for r in rows:
        lines.append("  ".join(f"{r[k]:>9d}" if k == "cycle" else f"{r[k]:>9.4f}" for k in keys))
    return "\n".join(lines)
