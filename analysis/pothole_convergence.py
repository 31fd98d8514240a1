"""Are the pothole outcomes converged? The same walks at dt = 1e-4 s, dt = 2.5e-5 s and in float64.

    python -m analysis.pothole_convergence --out docs/pothole-convergence.md [--csv DIR]

Walks (robust preset, the default controller): the Fig. 5 table (4 variants x 9 widths at u_fd = 0.45 m/s,
``reproduce.fig5_cases``), the whole strategy on the Fig. 5 ground for widths 0.19-0.31 m at u_fd = 0.45, 0.6
and 0.75 m/s (``pothole_presets.fig5_ground_cases``) and Fig. 6 (both table sets, with and without the
controller, ``reproduce.fig6_cases``). Each set runs in one batch per setting; the report lists every walk whose
status or fall cycle differs from the dt = 1e-4 s, float32 reference.
"""
from __future__ import annotations

import argparse
import contextlib
import os
import sys
import time

import numpy as np
import pandas as pd

from afcjax.control.strategy import PotholeStrategy
from afcjax.paper.reproduce import FIG5_CYCLES, fig5_cases, fig6_cases
from afcjax.physics.config import SimConfig, float64
from afcjax.sim import status as st
from afcjax.sim.batch import simulate_batch, stack
from analysis.pothole_presets import fig5_ground_cases

SETTINGS = {  # name -> (SimConfig, float64 on)
    "dt 1e-4 s, float32": (SimConfig(dt=1e-4), False),
    "dt 2.5e-5 s, float32": (SimConfig(dt=2.5e-5), False),
    "dt 1e-4 s, float64": (SimConfig(dt=1e-4), True),
}
REFERENCE = "dt 1e-4 s, float32"


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def case_sets():
    """name -> (policy, cycles, [(label, WalkParams)]); built inside the precision context of the caller."""
    fig6 = fig6_cases()
    fig6_cycles = max(label["stop"] for label, _ in fig6["with"])
    return {
        "Fig. 5 table": (PotholeStrategy(), FIG5_CYCLES, fig5_cases()),
        "Fig. 5 ground, whole strategy": (PotholeStrategy(), FIG5_CYCLES, fig5_ground_cases("robust")),
        "Fig. 6, with the controller": (PotholeStrategy("afc"), fig6_cycles, fig6["with"]),
        "Fig. 6, without it": (PotholeStrategy("fixed"), fig6_cycles, fig6["without"]),
    }


def run_setting(name: str) -> pd.DataFrame:
    cfg, x64 = SETTINGS[name]
    rows = []
    with float64() if x64 else contextlib.nullcontext():
        for set_name, (policy, cycles, cases) in case_sets().items():
            t0 = time.time()
            r = simulate_batch(stack([p for _, p in cases]), policy, cfg=cfg, max_cycles=cycles,
                               max_time=0.6 * cycles + 2.0)
            status, done = np.asarray(r.status), np.asarray(r.cycles)
            _log(f"{name}: {set_name}, {len(cases)} walks, {time.time() - t0:.0f} s")
            for j, (label, _) in enumerate(cases):
                ok = int(status[j]) == st.COMPLETED
                rows.append(dict(setting=name, set=set_name, walk=", ".join(f"{k}={v}" for k, v in label.items()),
                                 status=st.name(int(status[j])), fall_cycle=np.nan if ok else int(done[j]) + 1))
    return pd.DataFrame(rows)


def report(table: pd.DataFrame, command: str, seconds: float) -> str:
    ref = table[table.setting == REFERENCE].set_index(["set", "walk"])
    lines = ["# Pothole outcomes against the time step and the precision", "",
             f"Command: `{command}` ({seconds:.0f} s on the 2-core development CPU). Reference: {REFERENCE}. "
             "Fall cycles are 1-based (the cycle in which the walk ended).", "",
             "| setting | walk set | walks | completed | differ from the reference |", "|---|---|---|---|---|"]
    flips = []
    for (setting, set_name), sub in table.groupby(["setting", "set"], sort=False):
        sub = sub.set_index(["set", "walk"])
        other = ref.loc[sub.index]
        differ = (sub.status != other.status) | ~((sub.fall_cycle == other.fall_cycle)
                                                   | (sub.fall_cycle.isna() & other.fall_cycle.isna()))
        lines.append(f"| {setting} | {set_name} | {len(sub)} | {int((sub.status == 'completed').sum())} | "
                     f"{int(differ.sum())} |")
        for (s, walk), row in sub[differ].iterrows():
            flips.append(f"| {setting} | {s} | {walk} | {other.loc[(s, walk)].status} "
                         f"{other.loc[(s, walk)].fall_cycle:.0f} | {row.status} {row.fall_cycle:.0f} |")
    lines += ["", "Walks that differ (reference status and fall cycle, then this setting's; nan = completed):", ""]
    if flips:
        lines += ["| setting | walk set | walk | reference | this setting |", "|---|---|---|---|---|"] + flips
    else:
        lines.append("None.")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True, help="markdown report to write")
    ap.add_argument("--csv", help="folder for the per-walk table")
    args = ap.parse_args(argv)
    t0 = time.time()
    table = pd.concat([run_setting(name) for name in SETTINGS])
    command = "python -m analysis.pothole_convergence " + " ".join(argv if argv is not None else sys.argv[1:])
    with open(args.out, "w") as f:
        f.write(report(table, command, time.time() - t0))
    if args.csv:
        os.makedirs(args.csv, exist_ok=True)
        table.to_csv(os.path.join(args.csv, "pothole_convergence.csv"), index=False)
    _log(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
