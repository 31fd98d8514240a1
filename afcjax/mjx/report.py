"""Result rows of the cross-check and their text / JSON forms.

A row is a plain dict::

    {"check": str, "quantity": str, "error": float, "tolerance": float, "passed": bool, "detail": str}

``error`` and ``tolerance`` are in the unit the quantity names (relative
errors are dimensionless). A row passes when error <= tolerance, except rows
whose quantity says "must be >=" (a time before divergence), which pass when
error >= tolerance.
"""
from __future__ import annotations

import json
import math


def row(check: str, quantity: str, error: float, tolerance: float, detail: str = "", at_least: bool = False) -> dict:
    """One result row; ``at_least`` flips the test to error >= tolerance. NaN never passes."""
    error = float(error)
    passed = (error >= tolerance) if at_least else (error <= tolerance)
    return {
        "check": check,
        "quantity": quantity,
        "error": error,
        "tolerance": float(tolerance),
        "passed": bool(passed and not math.isnan(error)),
        "detail": detail,
    }


def format_table(rows) -> str:
    """Fixed-width text table of ``rows``, one line each, with a PASS/FAIL column and a summary line."""
    head = ("check", "quantity", "error", "tolerance", "result", "detail")
    body = [
        (r["check"], r["quantity"], f"{r['error']:.3g}", f"{r['tolerance']:.3g}", "PASS" if r["passed"] else "FAIL", r["detail"])
        for r in rows
    ]
    widths = [max(len(str(x[i])) for x in [head, *body]) for i in range(5)]
    fmt = lambda cells: "  ".join(str(c).ljust(w) for c, w in zip(cells[:5], widths)) + "  " + cells[5]
    lines = [fmt(head), fmt(tuple("-" * w for w in widths) + ("-" * 6,))]
    lines += [fmt(b) for b in body]
    failed = sum(not r["passed"] for r in rows)
    lines.append(f"{len(rows) - failed}/{len(rows)} passed" + (f", {failed} FAILED" if failed else ""))
    return "\n".join(lines)


def format_json(rows) -> str:
    """``rows`` as a JSON array (inf written as a string, so the output is strict JSON)."""
    clean = lambda v: str(v) if isinstance(v, float) and not math.isfinite(v) else v
    return json.dumps([{k: clean(v) for k, v in r.items()} for r in rows], indent=2)
