"""Figures of single walks: CoM velocity per cycle and stick-figure snapshots.

Matplotlib is imported lazily (Agg backend), so the simulator never needs it.
"""
from __future__ import annotations

import os
import tempfile

import numpy as np

from afcjax import kinematics as kin
from afcjax import status as st
from afcjax.params import RobotParams
from afcjax.terrain import Terrain


def _pyplot():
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
    starts = np.asarray(terrain.unit_start)
    if terrain.basis == "x":
        for s in starts[1:]:
            if x_min < s < x_max:
                ax.axvline(s, color="0.7", lw=0.5, ls=":")


def plot_walk(result, params, path: str, title: str = "") -> None:
    """Write a two-panel PNG: u_i / u_f per cycle, and stick figures along the walk.

    ``result`` is a single (unbatched) ``WalkResult`` with a trajectory.
    The file is written atomically (temporary file, then rename).
    """
    plt = _pyplot()
    rec = result.records
    n = int(result.cycles)
    fig, (ax_v, ax_s) = plt.subplots(2, 1, figsize=(10, 7), gridspec_kw={"height_ratios": [1, 1.3]})
    cycles = np.arange(1, n + 1)
    ax_v.plot(cycles, np.asarray(rec.u_f)[:n], "o-", label="u_f (end of cycle)")
    ax_v.plot(cycles, np.asarray(rec.u_i)[:n], "s--", ms=3, alpha=0.7, label="u_i (start of cycle)")
    if np.any(np.asarray(rec.u_fd)[:n] != 0):
        ax_v.plot(cycles, np.asarray(rec.u_fd)[:n], "k:", label="u_fd (desired)")
    ax_v.set_xlabel("cycle")
    ax_v.set_ylabel("CoM horizontal velocity (m/s)")
    ax_v.grid(alpha=0.3)
    ax_v.legend(loc="best", fontsize=8)
    ax_v.set_title(title or f"walk: {st.name(int(result.status))} after {n} cycles, t = {float(result.time):.2f} s")

    t, q, _ = (np.asarray(a) for a in result.trajectory)
    alive = t <= float(result.time) + 1e-9
    q = q[alive]
    robot = params.robot
    every = max(1, len(q) // 40)
    frames = q[::every]
    x_all = np.concatenate([stick_points(robot, f)[:, 0] for f in frames])
    x_min, x_max = float(x_all.min()) - 0.1, float(x_all.max()) + 0.1
    draw_terrain(ax_s, params.terrain, x_min, x_max)
    colors = plt.cm.viridis(np.linspace(0, 1, len(frames)))
    for f, col in zip(frames, colors):
        pts = stick_points(robot, f)
        ax_s.plot(pts[:3, 0], pts[:3, 1], color=col, lw=1.2)
        ax_s.plot(pts[2:, 0], pts[2:, 1], color=col, lw=1.2, ls="--")
    com = np.stack([np.asarray(kin.com_position(robot, f)) for f in q[:: max(1, every // 4)]])
    ax_s.plot(com[:, 0], com[:, 1], "r-", lw=0.8, label="CoM path")
    ax_s.set_aspect("equal")
    ax_s.set_xlim(x_min, x_max)
    ax_s.set_ylim(-0.06, 0.7)
    ax_s.set_xlabel("x (m)")
    ax_s.set_ylabel("y (m)")
    ax_s.legend(loc="upper right", fontsize=8)
    ax_s.set_title("stick figures (leg A solid, leg B dashed; colour = time)", fontsize=9)
    fig.tight_layout()
    save_atomic(fig, path)
    plt.close(fig)


def save_atomic(fig, path: str) -> None:
    """Save a matplotlib figure to ``path`` via a temporary file in the same folder."""
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    fd, tmp = tempfile.mkstemp(suffix=".png", dir=folder)
    os.close(fd)
    try:
        fig.savefig(tmp, dpi=120)
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise
