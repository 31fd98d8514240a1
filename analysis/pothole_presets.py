"""The pothole controllers side by side: the robust preset, the strategy as printed over the same AFC, and ablations.

    python -m analysis.pothole_presets --out docs/pothole-presets.md [--mc 256] [--grid] [--csv DIR]

Three studies, each one batched call (docs/potholes.md sections 2-4 explain the controllers):

1. **Fig. 5 ground** (k = 48e4 N/m, c = 100 N*s/m, one pothole at span step 6), whole strategy (both
   substrategies), widths 0.19-0.31 m, u_fd = 0.45, 0.6 and 0.75 m/s, 20 cycles: the robust preset, the
   "printed strategy" (its AFC with the strategy as printed, ``strategy.paper_fields``, on the fixed L_Sd), and the
   robust preset with one departure switched back to the paper's reading (ablation).
2. **Table 3 x 4 grid** (``--grid``): the 25 grounds x the 9 Fig. 5 widths (0.19-0.27 m) at u_fd = 0.45 m/s,
   robust preset, whole strategy, step length only and velocity only.
3. **Monte Carlo** (``--mc N``): N random series from ``afcjax.paper.generator`` (45 steps, 4-8 potholes of
   0.19-0.25 m, k log-uniform on [3e4, 6.9e5] N/m and c on [35, 5.12e4] N*s/m, i.e. Tables 2-4's full
   ranges), the robust preset and the printed strategy at u_fd = 0.45 m/s: completion rate with its Wilson 95 % interval.

Writes a markdown report (``--out``) and, with ``--csv DIR``, one CSV per study. Progress goes to stderr.
"""
from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np
import pandas as pd

from afcjax.control.afc import AFCParams
from afcjax.control.presets import POTHOLE_SPEEDS
from afcjax.control.strategy import VARIANTS, PotholeStrategy, paper_fields
from afcjax.paper import generator as terrain_gen
from afcjax.paper import scenario
from afcjax.paper import tables
from afcjax.paper.reproduce import pothole_placement, strategy_walk
from afcjax.sim import status as st
from afcjax.sim.batch import simulate_batch, stack
from afcjax.sweep.stats import wilson_interval

SPEEDS = (0.45, 0.6, 0.75)  # m/s
WIDE = tuple(round(0.19 + 0.01 * i, 2) for i in range(13))  # m, 0.19 ... 0.31
FIG5 = WIDE[:9]  # 0.19 ... 0.27
POTHOLE_SPEED = POTHOLE_SPEEDS["robust"]  # m/s, u_fd of the grid and the Monte Carlo (as ``afcjax reproduce``)
MC_DIST, MC_CYCLES = terrain_gen.MONTE_CARLO, terrain_gen.MONTE_CARLO_CYCLES
PRINTED = "printed strategy"  # the robust AFC with the strategy as printed, on the paper's fixed L_Sd
# The robust preset with one departure put back to the paper's reading, or all of the strategy's (PRINTED):
# name -> (strategy field overrides, preset whose gait and placement the walks use)
ABLATIONS = {
    PRINTED: (paper_fields(AFCParams()), "literal"),
    "robust": ({}, "robust"),
    "lambda on every cycle": (dict(hold_lambda=0.0), "robust"),
    "lambda identified right after a span": (dict(hold_after=0.0), "robust"),
    "no realignment": (dict(realign=0.0), "robust"),
    "no vault guard": (dict(vault_guard=0.0), "robust"),
    "vault guard without loss floor": (dict(loss_floor=-10.0), "robust"),
    "adjustment x_fc unbounded": (dict(adjust_com_fraction=10.0), "robust"),
    "no slow-down to cross": (dict(crossing=0.0), "robust"),
    "eq. 6 boost + 0.1 m/s": (dict(velocity_cap=0.1), "robust"),
    "eq. 6 unbounded": (dict(velocity_cap=10.0), "robust"),
    "AFC's x_fc floor (0.03 m)": (dict(brake_x_min=0.03), "robust"),
    "span x_fc <= 0.16 m": (dict(span_x_max=0.16), "robust"),
    "give up after 3 no-root cycles": (dict(give_up=1.0), "robust"),
    "fixed L_Sd = 0.18 m": ({}, "literal"),
}


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def run(cases, cycles: int, label: str) -> pd.DataFrame:
    """Simulate (label dict, WalkParams) cases in one batch: one row per walk (labels, status, cycles,
    fall cycle (1-based), no-root cycles)."""
    t0 = time.time()
    _log(f"{label}: {len(cases)} walks x {cycles} cycles in one batch ...")
    r = simulate_batch(stack([p for _, p in cases]), PotholeStrategy(), max_cycles=cycles,
                       max_time=0.6 * cycles + 2.0)
    status, done = np.asarray(r.status), np.asarray(r.cycles)
    no_root = np.asarray(r.records.no_root).sum(axis=1)
    _log(f"{label}: {time.time() - t0:.0f} s")
    rows = []
    for j, (lab, _) in enumerate(cases):
        ok = int(status[j]) == st.COMPLETED
        rows.append(dict(lab, status=st.name(int(status[j])), completed=ok, cycles=int(done[j]),
                         fall_cycle=np.nan if ok else int(done[j]) + 1, no_root_cycles=int(no_root[j])))
    return pd.DataFrame(rows)


def fig5_ground_cases(*controllers: str):
    """(label, WalkParams) of the whole strategy on the Fig. 5 ground, widths 0.19-0.31 m x ``SPEEDS``, for each
    named controller (a key of ``ABLATIONS``; all of them when none is named), all over the robust AFC."""
    cases = []
    for u in SPEEDS:
        for name in controllers or tuple(ABLATIONS):
            overrides, gait_preset = ABLATIONS[name]
            for width in WIDE:
                terrain = scenario.fig5(width, placement=pothole_placement(u, gait_preset, "landing")).terrain
                cases.append((dict(controller=name, u_fd=u, width=width),
                              strategy_walk(terrain, "robust", u, gait_preset=gait_preset, **overrides)))
    return cases


def fig5_study() -> pd.DataFrame:
    return run(fig5_ground_cases(), 20, "Fig. 5 ground, presets and ablations")


def grid_study() -> pd.DataFrame:
    k_values = tables.interpret(3)["stiffness"].to_numpy()
    c_values = tables.interpret(4)["damping"].to_numpy()
    cases = []
    for variant in ("both", "step length", "velocity"):
        step_on, velocity_on = VARIANTS[variant]
        placement = pothole_placement(POTHOLE_SPEED, "robust", scenario.anchor_for(step_on))
        for k in k_values:
            for c in c_values:
                for width in FIG5:
                    terrain = scenario.fig5(width, placement=placement, stiffness=float(k), damping=float(c)).terrain
                    cases.append((dict(variant=variant, k=float(k), c=float(c), width=width),
                                  strategy_walk(terrain, "robust", POTHOLE_SPEED, step_on, velocity_on)))
    return run(cases, 20, "Table 3 x 4 grid x widths")


def mc_study(n: int, speeds=(POTHOLE_SPEED,), presets=("robust", PRINTED), seed0: int = 20261214) -> pd.DataFrame:
    """N random series (seeds seed0 ... seed0 + n - 1, the same series at every speed) per controller (a key of
    ``ABLATIONS``) and speed."""
    cases = []
    for u in speeds:
        for preset in presets:
            overrides, gait_preset = ABLATIONS[preset]
            placement = pothole_placement(u, gait_preset, "landing")
            for seed in range(seed0, seed0 + n):
                sc = terrain_gen.random_scenario(seed, MC_DIST, placement=placement)
                widths = np.asarray(sc.pothole_width)
                count = int((np.asarray(sc.pothole_step) != scenario.NO_POTHOLE).sum())
                cases.append((dict(controller=preset, u_fd=u, seed=seed, potholes=count, widest=float(widths.max())),
                              strategy_walk(sc.terrain, "robust", u, gait_preset=gait_preset, **overrides)))
    return run(cases, MC_CYCLES, f"Monte Carlo, {n} series x {len(presets)} presets x {len(speeds)} speeds")


def plot_mc_map(mc: pd.DataFrame, path: str) -> None:
    """Completion rate of the robust preset per (number of potholes, widest pothole) cell, one panel per
    speed; each cell is labelled with its rate and its n."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    imp = mc[mc.controller == "robust"].copy()
    edges = np.round(np.arange(MC_DIST.width[0], MC_DIST.width[1] + 1e-9, 0.01), 2)  # the widest one goes in the top bin
    imp["width_bin"] = np.clip(np.digitize(imp.widest, edges[1:-1]), 0, len(edges) - 2)
    counts = list(range(MC_DIST.n_potholes[0], MC_DIST.n_potholes[1] + 1))
    speeds = sorted(imp.u_fd.unique())
    fig, axes = plt.subplots(1, len(speeds), figsize=(4.2 * len(speeds) + 1.5, 4.4), squeeze=False, sharey=True)
    for ax, u in zip(axes[0], speeds):
        sub = imp[imp.u_fd == u]
        rate = np.full((len(edges) - 1, len(counts)), np.nan)
        for (b, c), cell in sub.groupby(["width_bin", "potholes"]):
            rate[int(b), counts.index(int(c))] = cell.completed.mean()
            ax.text(counts.index(int(c)), int(b), f"{cell.completed.mean():.2f}\nn={len(cell)}", ha="center",
                    va="center", fontsize=7)
        image = ax.imshow(rate, origin="lower", vmin=0, vmax=1, cmap="RdYlGn", aspect="auto")
        ax.set_xticks(range(len(counts)), counts)
        ax.set_yticks(range(len(edges) - 1), [f"{a:.2f}-{b:.2f}" for a, b in zip(edges[:-1], edges[1:])])
        ax.set_xlabel("potholes in the series")
        if ax is axes[0][0]:
            ax.set_ylabel("widest pothole of the series (m)")
        k, n = int(sub.completed.sum()), len(sub)
        lo, hi = wilson_interval(k, n)
        ax.set_title(f"u_fd = {u} m/s: {k}/{n} complete\n(Wilson 95 % {float(lo):.3f}-{float(hi):.3f})", fontsize=9)
    fig.colorbar(image, ax=axes[0].tolist(), label="share of series walked to the end")
    fig.suptitle(f"Improved preset on random pothole series ({MC_CYCLES} steps, k {MC_DIST.stiffness[0]:g}-"
                 f"{MC_DIST.stiffness[1]:g} N/m, c {MC_DIST.damping[0]:g}-{MC_DIST.damping[1]:g} N*s/m); cell: share "
                 "completed and n", fontsize=10, y=1.04)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)


def _cell(row) -> str:
    return "." if row.completed else f"{row.status[:5]} {int(row.fall_cycle)}"


def report(fig5: pd.DataFrame | None, grid: pd.DataFrame | None, mc: pd.DataFrame | None, command: str,
           mc_map: str | None = None) -> str:
    lines = ["# Pothole controllers: robust, the printed strategy, ablations", "",
             f"Generated by `{command}` (analysis/pothole_presets.py). Cells: `.` = walked all cycles, else the "
             "status and the 1-based cycle it fell in (the span cycle is 6). Controllers: docs/potholes.md section 2.",
             ""]
    if fig5 is not None:
        lines += ["## 1. Fig. 5 ground, whole strategy, widths 0.19-0.31 m", ""]
        for u in SPEEDS:
            sub = fig5[fig5.u_fd == u]
            lines += [f"u_fd = {u} m/s:", "", "| controller | " + " | ".join(f"{w:.2f}" for w in WIDE) + " | walks |",
                      "|---|" + "---|" * (len(WIDE) + 1)]
            for name in ABLATIONS:
                rows = sub[sub.controller == name].sort_values("width")
                lines.append(f"| {name} | " + " | ".join(_cell(r) for r in rows.itertuples())
                             + f" | {int(rows.completed.sum())}/{len(rows)} |")
            lines.append("")
        totals = fig5.groupby("controller").completed.agg(["sum", "count"])
        lines += ["Totals over the three speeds (39 walks each): " + ", ".join(
            f"{name} {int(totals.loc[name, 'sum'])}" for name in ABLATIONS) + ".", ""]
    if grid is not None:
        lines += ["## 2. Table 3 x 4 grounds x widths 0.19-0.27 m (u_fd = 0.45 m/s, robust preset)", "",
                  "| variant | walks | share |", "|---|---|---|"]
        for variant, sub in grid.groupby("variant", sort=False):
            lines.append(f"| {variant} | {int(sub.completed.sum())}/{len(sub)} | {sub.completed.mean():.1%} |")
        both = grid[grid.variant == "both"]
        lines += ["", "Whole strategy, walks per width: " + ", ".join(
            f"{w:.2f}: {int(s.completed.sum())}/{len(s)}" for w, s in both.groupby("width")) + ".", "",
                  "Whole strategy, walks that fell (k N/m, c N*s/m, W m: status, 1-based cycle): " + (", ".join(
                      f"{r.k:g}, {r.c:g}, {r.width:.2f}: {r.status} {int(r.fall_cycle)}"
                      for r in both[~both.completed].itertuples()) or "none") + ".", ""]
    if mc is not None:
        d = MC_DIST
        lines += [f"## 3. Monte Carlo: random series ({MC_CYCLES} steps, {d.n_potholes[0]}-{d.n_potholes[1]} potholes "
                  f"of {d.width[0]:g}-{d.width[1]:g} m, k on [{d.stiffness[0]:g}, {d.stiffness[1]:g}] N/m, c on "
                  f"[{d.damping[0]:g}, {d.damping[1]:g}] N*s/m, log-uniform; seeds from {int(mc.seed.min())}, the same "
                  "series at every speed)", "",
                  "| u_fd (m/s) | controller | completed | P | Wilson 95 % | no-root cycles (mean) |",
                  "|---|---|---|---|---|---|"]
        for (u, name), sub in mc.groupby(["u_fd", "controller"], sort=False):
            k, n = int(sub.completed.sum()), len(sub)
            lo, hi = wilson_interval(k, n)
            lines.append(f"| {u} | {name} | {k}/{n} | {k / n:.3f} | {float(lo):.3f}-{float(hi):.3f} | "
                         f"{sub.no_root_cycles.mean():.2f} |")
        lines.append("")
        for u, sub in mc[mc.controller == "robust"].groupby("u_fd"):
            lines.append(f"Improved preset at {u} m/s, completion by number of potholes: " + ", ".join(
                f"{c}: {int(s.completed.sum())}/{len(s)}" for c, s in sub.groupby("potholes")) + "; how the others "
                "fell: " + (", ".join(f"{k} {v}" for k, v in sub[~sub.completed].status.value_counts().items())
                            or "none") + ".")
        lines.append("")
        if mc_map:
            lines += [f"Figure `{mc_map}`: the robust preset's completion per (number of potholes, widest pothole) "
                      "cell, one panel per speed, each cell labelled with its share and its n.", ""]
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", required=True, help="markdown report")
    parser.add_argument("--csv", default=None, help="folder for the per-walk CSV tables")
    parser.add_argument("--grid", action="store_true", help="also the Table 3 x 4 x widths study (675 walks)")
    parser.add_argument("--mc", type=int, default=0, help="also N random series per preset and speed (0: skip)")
    parser.add_argument("--mc-speeds", default=str(POTHOLE_SPEED),
                        help="comma-separated u_fd (m/s) of the Monte Carlo (default %(default)s)")
    parser.add_argument("--mc-presets", default=f"robust,{PRINTED}",
                        help="comma-separated controllers (ABLATIONS keys) of the Monte Carlo (default %(default)s)")
    parser.add_argument("--mc-map", default=None, help="PNG of the robust preset's completion by width and count")
    parser.add_argument("--skip-fig5", action="store_true", help="leave out study 1")
    args = parser.parse_args(argv)
    fig5 = None if args.skip_fig5 else fig5_study()
    grid = grid_study() if args.grid else None
    mc = mc_study(args.mc, tuple(float(u) for u in args.mc_speeds.split(",")),
                  tuple(args.mc_presets.split(","))) if args.mc else None
    if mc is not None and args.mc_map:
        plot_mc_map(mc, args.mc_map)
    command = "python -m analysis.pothole_presets " + " ".join(argv if argv is not None else sys.argv[1:])
    text = report(fig5, grid, mc, command, args.mc_map)
    with open(args.out, "w") as fh:
        fh.write(text + "\n")
    if args.csv:
        os.makedirs(args.csv, exist_ok=True)
        for name, table in (("fig5", fig5), ("grid", grid), ("mc", mc)):
            if table is not None:
                table.to_csv(os.path.join(args.csv, f"pothole_presets_{name}.csv"), index=False)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
