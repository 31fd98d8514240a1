"""Figures: single walks (CoM velocity per cycle, stick figures) and the pothole reproductions
(``afcjax.paper.reproduce``: u_f per cycle per variant, success grids, Fig. 6 panels).

Matplotlib is imported lazily (Agg backend), so the simulator never needs it.
"""
from __future__ import annotations

import textwrap

import numpy as np

from afcjax.io.files import atomic_write
from afcjax.physics import kinematics as kin
from afcjax.physics.params import RobotParams
from afcjax.physics.terrain import Terrain
from afcjax.sim import status as st
from afcjax.sim.records import trajectory_until_end


def pyplot():
    """matplotlib.pyplot on the Agg backend, imported on first use (the simulator never needs it)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def stick_points(robot: RobotParams, q) -> np.ndarray:
    """Polyline (5, 2) foot A - knee A - hip - knee B - foot B (m) of one configuration."""
    q = np.asarray(q)
    feet = np.asarray(kin.foot_positions(robot, q))
    knees = np.asarray(kin.knee_positions(robot, q))
    return np.stack([feet[0], knees[0], q[:2], knees[1], feet[1]])


def draw_terrain(ax, terrain: Terrain, x_min: float, x_max: float) -> None:
    """Ground line with potholes drawn as gaps (dark boxes) between x_min and x_max (m)."""
    ax.axhline(0.0, color="0.3", lw=1.0)
    for lo, hi in zip(np.asarray(terrain.pothole_start), np.asarray(terrain.pothole_end)):
        if hi > x_min and lo < x_max:
            ax.fill_between([lo, hi], -0.05, 0.0, color="0.15")
            ax.annotate(f"pothole {hi - lo:.2f} m", ((lo + hi) / 2, -0.05), xytext=(0, -2), textcoords="offset points",
                        ha="center", va="top", fontsize=7)
    starts = np.asarray(terrain.unit_start)
    if terrain.basis == "x":
        for s in starts[1:]:
            if x_min < s < x_max:
                ax.axvline(s, color="0.7", lw=0.5, ls=":")


def _span_cycles(terrain: Terrain, n: int) -> list[int]:
    """1-based cycles that cross a pothole given with a span step (the cycle that lands on footstep P is P)."""
    steps = np.asarray(terrain.pothole_step).ravel()
    return sorted({int(p) for p in steps if 1 <= p <= n})


def plot_walk(result, params, path: str, title: str = "") -> None:
    """Write a two-panel PNG: u_i / u_f per cycle (span cycles shaded), and stick figures along the walk
    (colour = time, with a colour bar; potholes labelled with their width).

    ``result`` is a single (unbatched) ``WalkResult`` with a trajectory; ``title``: the run's settings
    (the outcome line is added below it). The file is written atomically (temporary file, then rename).
    """
    plt = pyplot()
    from matplotlib.ticker import MaxNLocator

    rec = result.records
    n = int(result.cycles)
    fig, (ax_v, ax_s) = plt.subplots(2, 1, figsize=(11, 7.5), gridspec_kw={"height_ratios": [1, 1.2]})
    cycles = np.arange(1, n + 1)
    fell = int(result.status) != st.COMPLETED
    for i, c in enumerate(_span_cycles(params.terrain, n + fell)):
        ax_v.axvspan(c - 0.5, c + 0.5, color="0.85", label="span cycle" if i == 0 else None)
    ax_v.plot(cycles, np.asarray(rec.u_f)[:n], "o-", label="u_f (end of cycle)")
    if fell and n:  # as in plot_fig5: a red cross at the cycle it fell in, at its last completed u_f
        last = float(np.asarray(rec.u_f)[n - 1])
        ax_v.plot([n, n + 1], [last, last], ":", color="C0", lw=1)
        ax_v.plot(n + 1, last, "x", color="red", ms=9, mew=2, label=f"fell in cycle {n + 1}")
    ax_v.plot(cycles, np.asarray(rec.u_i)[:n], "s--", ms=3, alpha=0.7, label="u_i (start of cycle)")
    if np.any(np.asarray(rec.u_fd)[:n] != 0):
        ax_v.plot(cycles, np.asarray(rec.u_fd)[:n], "k:", label="u_fd (commanded)")
    ax_v.set_xlabel("cycle (1-based)")
    ax_v.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax_v.set_ylabel("CoM horizontal velocity (m/s)")
    ax_v.grid(alpha=0.3)
    ax_v.legend(loc="best", fontsize=8)
    code = int(result.status)
    outcome = (f"{st.name(code)}: {n} cycles, t = {float(result.time):.2f} s" if code == st.COMPLETED else
               f"{st.name(code)} in cycle {n + 1} ({st.message(code)}), t = {float(result.time):.2f} s")
    ax_v.set_title((title + "\n" if title else "") + outcome, fontsize=10)
    add_status_caption(fig, [st.name(code)])

    t, q, _ = trajectory_until_end(result)
    robot = params.robot
    every = max(1, len(q) // 40)
    frames, times = q[::every], t[::every]
    x_all = np.concatenate([stick_points(robot, f)[:, 0] for f in frames])
    x_min, x_max = float(x_all.min()) - 0.1, float(x_all.max()) + 0.1
    draw_terrain(ax_s, params.terrain, x_min, x_max)
    cmap, norm = plt.cm.viridis, plt.Normalize(float(times.min()), float(times.max()))
    for f, time_s in zip(frames, times):
        pts = stick_points(robot, f)
        ax_s.plot(pts[:3, 0], pts[:3, 1], color=cmap(norm(time_s)), lw=1.2)
        ax_s.plot(pts[2:, 0], pts[2:, 1], color=cmap(norm(time_s)), lw=1.2, ls="--")
    com = np.stack([np.asarray(kin.com_position(robot, f)) for f in q[:: max(1, every // 4)]])
    ax_s.plot(com[:, 0], com[:, 1], "r-", lw=0.8, label="CoM path")
    ax_s.set_aspect("equal", adjustable="datalim")  # true proportions; x widens to fill the panel
    ax_s.set_xlim(x_min, x_max)
    ax_s.set_ylim(-0.09, 0.7)
    ax_s.set_xlabel("x (m)")
    ax_s.set_ylabel("y (m)")
    ax_s.legend(loc="upper right", fontsize=8)
    ax_s.set_title("stick figures (leg A solid, leg B dashed), every "
                   f"{float(times[1] - times[0]) if len(times) > 1 else 0:.2f} s", fontsize=9)
    bar = fig.colorbar(plt.cm.ScalarMappable(norm=norm, cmap=cmap), ax=ax_s, fraction=0.025, pad=0.01)
    bar.set_label("time (s)")
    fig.tight_layout()
    save_atomic(fig, path)
    plt.close(fig)


def save_atomic(fig, path: str) -> None:
    """Save a matplotlib figure to ``path`` as PNG, atomically (``afcjax.io.files.atomic_write``), cropped
    to what is drawn (so a caption below the axes is kept)."""
    atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=120, format="png", bbox_inches="tight"))


def add_status_caption(fig, statuses, width: int = 140) -> None:
    """Write under the figure what each status in ``statuses`` (names) other than completed means, and the
    cycle convention, e.g. "stall: the CoM moved backwards before the next touchdown (fell back)"; nothing
    when every walk completed. The text sits below the figure's bottom edge, where ``save_atomic``'s crop keeps it."""
    failed = [name for name in dict.fromkeys(statuses) if name != st.name(st.COMPLETED)]
    if not failed:
        return
    text = "; ".join(f"{name}: {st.message(st.code_of(name))}" for name in failed)
    text = "cycles counted from 1 (a walk that fell in cycle n completed n - 1). " + text
    fig.text(0.01, 0.0, textwrap.fill(text, width), ha="left", va="top", fontsize=7.5, color="0.25")


def plot_fig5(per_cycle, walks, path: str, span_cycle: int, color_by: str = "width", settings: str = "") -> None:
    """One panel per ``variant``: u_f per cycle, a line per ``color_by`` value (Fig. 5 layout).

    per_cycle / walks: tables of ``afcjax.paper.reproduce``; settings: the run's settings for the title
    (ground, u_fd, preset, ...). The span cycle (1-based: the cycle that lands on footstep ``span_cycle``)
    is shaded; a walk that falls ends in a red cross at the cycle it fell in (``fall_cycle``, at its last
    completed u_f), labelled with its status. Dotted: the commanded u_fd (the largest of the lines).
    """
    plt = pyplot()
    from matplotlib.lines import Line2D
    from matplotlib.ticker import MaxNLocator

    variants = list(dict.fromkeys(walks.variant))
    ncols = 2 if len(variants) > 1 else 1
    nrows = (len(variants) + ncols - 1) // ncols
    fig, axes = plt.subplots(nrows, ncols, figsize=(6.5 * ncols, 3.6 * nrows), sharex=True, sharey=True, squeeze=False)
    values = list(dict.fromkeys(walks[color_by])) if color_by != "variant" else [None]
    colors = plt.cm.viridis(np.linspace(0, 0.9, max(len(values), 1)))
    for ax, variant in zip(axes.flat, variants):
        ax.axvspan(span_cycle - 0.5, span_cycle + 0.5, color="0.85", label=f"span cycle ({span_cycle})")
        sub = per_cycle[per_cycle.variant == variant]
        labelled = []  # (cycle, u_f, status) already written in this panel: one label per cluster of crosses
        for value, col in zip(values, colors):
            line = sub if value is None else sub[sub[color_by] == value]
            if line.empty:
                continue
            label = "u_f" if value is None else (f"{value:.2f} m" if isinstance(value, float) else str(value))
            ax.plot(line.cycle, line.u_f, "o-", ms=3, lw=1.2, color=col, label=label)
            walk = walks[(walks.variant == variant) & ((walks[color_by] == value) if value is not None else True)].iloc[0]
            if not walk.completed:
                x, y = int(walk.fall_cycle), line.u_f.iloc[-1]
                ax.plot([line.cycle.iloc[-1], x], [y, y], ":", color=col, lw=1)
                ax.plot(x, y, "x", color="red", ms=9, mew=2)
                if not any(c == x and st_ == walk.status and abs(u - y) < 0.04 for c, u, st_ in labelled):
                    ax.annotate(walk.status, (x, y), xytext=(4, -10), textcoords="offset points", fontsize=7, color="red")
                    labelled.append((x, y, walk.status))
        if len(sub):
            ax.plot(sub.groupby("cycle").u_fd.max(), "k:", lw=1, label="u_fd commanded")
        ok = walks[walks.variant == variant].completed
        ax.set_title(f"{variant}: {int(ok.sum())}/{len(ok)} walk to the end", fontsize=10)
        ax.grid(alpha=0.3)
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.set_xlabel("cycle (1-based)")
        ax.set_ylabel("u_f (m/s)")
    for ax in list(axes.flat)[len(variants):]:
        ax.axis("off")
    handles, labels = axes.flat[0].get_legend_handles_labels()
    handles.append(Line2D([], [], color="red", marker="x", ls="", mew=2))
    labels.append("fell in this cycle\n(status beside it)")
    fig.legend(handles, labels, loc="center right", fontsize=8, title=color_by if color_by != "variant" else None)
    title = "CoM end-of-cycle velocity u_f per cycle"
    fig.suptitle(title + (f"\n{settings}" if settings else ""), fontsize=11)
    fig.tight_layout(rect=(0, 0, 0.86, 0.97))
    add_status_caption(fig, walks.status)
    save_atomic(fig, path)
    plt.close(fig)


def _outcome(walk) -> str:
    """'completed, n cycles' or 'STATUS in cycle m' (1-based, the fall_cycle column) for a legend."""
    if walk.completed:
        return f"completed, {walk.cycles} cycles"
    return f"{walk.status} in cycle {int(walk.fall_cycle)}"


def plot_success(walks, row: str, col: str, path: str, title: str = "") -> None:
    """Grid of walks (rows: ``row`` values, columns: ``col`` values): green = completed, red = fell,
    annotated with the status and the 1-based cycle it fell in (``@n``, the ``fall_cycle`` column)."""
    plt = pyplot()
    rows = list(dict.fromkeys(walks[row]))
    cols = sorted(walks[col].unique())
    grid = np.zeros((len(rows), len(cols)))
    fig, ax = plt.subplots(figsize=(1.1 * len(cols) + 2.5, 0.7 * len(rows) + 1.5))
    for i, r in enumerate(rows):
        for j, c in enumerate(cols):
            w = walks[(walks[row] == r) & (walks[col] == c)].iloc[0]
            grid[i, j] = 1.0 if w.completed else 0.0
            text = "walks" if w.completed else w.status.replace("_", "\n") + f"\n@{int(w.fall_cycle)}"
            ax.text(j, i, text, ha="center", va="center", fontsize=7)
    ax.imshow(grid, cmap="RdYlGn", vmin=-0.3, vmax=1.3, aspect="auto")
    ax.set_xticks(range(len(cols)), [f"{c:.2f}" if isinstance(c, float) else str(c) for c in cols])
    ax.set_yticks(range(len(rows)), rows)
    ax.set_xlabel(col + (" (m)" if col == "width" else ""))
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    add_status_caption(fig, walks.status, width=int(14 * len(cols) + 40))
    save_atomic(fig, path)
    plt.close(fig)


def plot_fig6(per_cycle, walks, pothole_steps, path: str, settings: str = "") -> None:
    """Fig. 6 layout: per table set, CoM relative position x_f and velocity u_f per cycle, with and
    without the controller; pothole span cycles (``pothole_steps[tables]``, footstep indices) as
    grey bands; a fall ends in a red cross at the cycle it fell in (``fall_cycle``), at its last completed
    value, as in ``plot_fig5``. ``settings``: the run's settings for the title."""
    plt = pyplot()
    sets = list(dict.fromkeys(walks.tables))
    fig, axes = plt.subplots(2, len(sets), figsize=(6.5 * len(sets), 6.5), sharex=True, squeeze=False)
    styles = {"with": ("C0", "o-"), "without": ("C3", "s--")}
    for j, tables in enumerate(sets):
        for i, (field, label) in enumerate((("x_f", "x_f: CoM ahead of stance foot (m)"), ("u_f", "u_f (m/s)"))):
            ax = axes[i, j]
            for p in np.asarray(pothole_steps[tables]):
                if p < 10**6:
                    ax.axvspan(p - 0.5, p + 0.5, color="0.88")
            for controller, (color, style) in styles.items():
                line = per_cycle[(per_cycle.tables == tables) & (per_cycle.controller == controller)]
                walk = walks[(walks.tables == tables) & (walks.controller == controller)].iloc[0]
                name = f"{controller} controller: {_outcome(walk)}"
                ax.plot(line.cycle, line[field], style, ms=3, lw=1.1, color=color, label=name)
                if not walk.completed and len(line):  # as in plot_fig5: the cross at the cycle it fell in
                    x, y = int(walk.fall_cycle), line[field].iloc[-1]
                    ax.plot([line.cycle.iloc[-1], x], [y, y], ":", color=color, lw=1)
                    ax.plot(x, y, "x", color="red", ms=9, mew=2)
            ax.set_ylabel(label)
            ax.grid(alpha=0.3)
            if i == 0:
                ax.set_title(f"{tables} (grey: pothole span cycles)", fontsize=10)
            else:  # the u_f panel has room above the walks' speeds
                ax.legend(fontsize=8, loc="upper right")
        axes[1, j].set_xlabel("cycle (1-based; red cross: the cycle a walk fell in, at its last completed value)")
    if settings:
        fig.suptitle(settings, fontsize=10)
    fig.tight_layout()
    add_status_caption(fig, walks.status, width=180)
    save_atomic(fig, path)
    plt.close(fig)


def plot_experiment(per_cycle, walks, path: str, span_cycle: int, title: str = "") -> None:
    """Figs. 8-10 layout for the experiment analogue: per cycle (1-based) u_fc, v_sc and the average speed u_avg,
    the CoM relative to the stance foot (x_i behind it at the start, x_f ahead at the end) and L_S, one line per
    run; the adjustment, span and recovery cycles shaded in three colours; the stance foot's material as marker
    fill (filled: board, open: PVC)."""
    plt = pyplot()
    fig, axes = plt.subplots(4, 1, figsize=(9, 10.8), sharex=True)
    panels = (("u_f", "u_fc: end velocity (m/s)"), ("v_sc", "v_sc: lowest speed (solid),\nu_avg: average (dotted) (m/s)"),
              ("x_f", "x_f (solid), x_i (dashed) (m)"), ("step_length", "step length L_S (m)"))
    for ax, (field, label) in zip(axes, panels):
        for offset, name, shade in ((-1, "adjustment", "#fdd0a2"), (0, "span", "#c6dbef"), (1, "recovery", "#c7e9c0")):
            ax.axvspan(span_cycle + offset - 0.5, span_cycle + offset + 0.5, color=shade,
                       label=f"{name} cycle" if field == "u_f" else None)
        for k, run in enumerate(dict.fromkeys(walks.run)):
            sub = per_cycle[per_cycle.run == run]
            walk = walks[walks.run == run].iloc[0]
            color = f"C{k}"
            ax.plot(sub.cycle, sub[field], "-", color=color, lw=1.2,
                    label=f"{run} ({_outcome(walk)})" if field == "u_f" else None)
            board = sub.material == "poplar board"
            ax.plot(sub.cycle[board], sub[field][board], "o", color=color, ms=4)
            ax.plot(sub.cycle[~board], sub[field][~board], "o", mfc="white", color=color, ms=4)
            if field == "x_f":
                ax.plot(sub.cycle, sub.x_i, "--", color=color, lw=1.0)
            if field == "v_sc" and "u_avg" in sub:
                ax.plot(sub.cycle, sub.u_avg, ":", color=color, lw=1.2)
            if not walk.completed and len(sub):
                ax.plot(sub.cycle.iloc[-1], sub[field].iloc[-1], "x", color="red", ms=9, mew=2)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, loc="lower left", bbox_to_anchor=(0.0, 1.02), ncol=2, frameon=False)
    axes[-1].set_xlabel("cycle (1-based; markers: filled = stance foot on poplar board, open = on PVC; red x: fall)")
    fig.suptitle(title, fontsize=9)
    fig.tight_layout(rect=(0, 0, 1, 0.97))
    add_status_caption(fig, walks.status, width=130)
    save_atomic(fig, path)
    plt.close(fig)


# Fig. 7's panels: (label, gait, cycle offset from the span cycle, instant within the cycle: 0 start, 0.5 mid, 1 end)
SNAPSHOTS = (("(a) initial", "NG", -2, 0.0), ("(b) SSP", "NG", -2, 0.5), ("(c) final", "NG", -2, 1.0),
             ("(d) initial", "SG", -1, 0.0), ("(e) SSP", "SG", -1, 0.5), ("(f) final", "SG", -1, 1.0),
             ("(g) initial", "LG", 0, 0.0), ("(h) SSP", "LG", 0, 0.5), ("(i) final", "LG", 0, 1.0),
             ("(j) SSP", "RG", 1, 0.5), ("(k) final", "RG", 1, 1.0), ("(l) SSP", "NG", 2, 0.5))
GAIT_NAMES = {"NG": "nominal gait", "SG": "short step (adjustment)", "LG": "long step (span)", "RG": "back-leg recovery"}


def plot_snapshots(robot: RobotParams, terrain: Terrain, t, q, touchdowns, span_cycle: int, path: str,
                   title: str = "") -> None:
    """Fig. 7's layout: the robot (leg A solid, leg B dashed, CoM red) at the start, middle (single support, SSP)
    and end of the normal cycle before the adjustment, of the adjustment (SG), span (LG) and recovery (RG) cycles
    and of the normal cycle after them (``SNAPSHOTS``), on the ground with its potholes. t (n,) s, q (n, 6): one
    walk's trajectory samples; touchdowns: the touchdown time (s) that ends each cycle; span_cycle: 1-based. A
    panel whose cycle the walk did not reach says so."""
    plt = pyplot()
    t, q, touchdowns = np.asarray(t), np.asarray(q), np.asarray(touchdowns)
    fig, axes = plt.subplots(3, 4, figsize=(11, 7.2), sharey=True)
    for ax, (label, gait, offset, where) in zip(axes.ravel(), SNAPSHOTS):
        cycle = span_cycle + offset  # 1-based: from touchdown cycle - 1 (t = 0 for cycle 1) to touchdown cycle
        ax.set_title(f"{label} of {gait}, cycle {cycle}", fontsize=8)
        ax.set_aspect("equal")
        ax.set_ylim(-0.13, 0.66)  # room for the pothole label below the ground
        if cycle > len(touchdowns):
            ax.text(0.5, 0.5, "not reached", transform=ax.transAxes, ha="center")
            continue
        start = touchdowns[cycle - 2] if cycle > 1 else 0.0
        inside = np.flatnonzero((t >= start) & (t <= touchdowns[cycle - 1]))
        i = inside[min(int(round(where * (len(inside) - 1))), len(inside) - 1)]
        pts = stick_points(robot, q[i])
        ax.plot(pts[:3, 0], pts[:3, 1], "-", color="tab:blue", lw=2.2)
        ax.plot(pts[2:, 0], pts[2:, 1], "--", color="tab:orange", lw=2.2)
        c = np.asarray(kin.com_position(robot, q[i]))
        ax.plot([c[0]], [c[1]], "o", color="tab:red", ms=4)
        x0 = float(q[i, 0])
        draw_terrain(ax, terrain, x0 - 0.45, x0 + 0.45)
        ax.set_xlim(x0 - 0.45, x0 + 0.45)
        ax.text(0.02, 0.96, f"t = {t[i]:.2f} s", transform=ax.transAxes, va="top", fontsize=7)
        ax.tick_params(labelsize=7)
    for ax in axes[-1]:
        ax.set_xlabel("x (m)", fontsize=8)
    for ax in axes[:, 0]:
        ax.set_ylabel("y (m)", fontsize=8)
    legend = "; ".join(f"{k}: {v}" for k, v in GAIT_NAMES.items())
    fig.suptitle(f"{title}\nleg A solid, leg B dashed, CoM red; {legend}", fontsize=9)
    fig.tight_layout(rect=(0, 0, 1, 0.94))
    save_atomic(fig, path)
    plt.close(fig)
