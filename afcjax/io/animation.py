"""Animation of one walk: the robot over its ground units and potholes, with the cycle and u_f drawn.

``animate_walk`` writes a GIF (Pillow, which Matplotlib brings) or, when ffmpeg is on the PATH, an MP4.
The camera follows the hip; the ground's units are coloured by stiffness (log scale) and potholes are
dark gaps labelled with their width; leg A is solid, leg B dashed; the red dot is the CoM. Frames are
the walk's trajectory samples (``RunConfig.trajectory_every``) played at ``speed`` x real time.
"""
from __future__ import annotations

import os
import shutil
import textwrap

import numpy as np

from afcjax.io.files import atomic_write
from afcjax.io.plotting import pyplot, stick_points
from afcjax.physics import kinematics as kin
from afcjax.physics.terrain import Terrain
from afcjax.sim import status as st
from afcjax.sim.records import trajectory_until_end
from afcjax.validation import ParameterError

FORMATS = (".gif", ".mp4")
VIEW_WIDTH = 1.6  # m of ground in view


def _units(terrain: Terrain, x_min: float, x_max: float):
    """(start, end, k) of the x-basis ground units overlapping [x_min, x_max] (m); one flat unit otherwise."""
    starts, k = np.asarray(terrain.unit_start, float), np.asarray(terrain.unit_stiffness, float)
    if terrain.basis != "x":
        return [(x_min, x_max, float(k[0]))]
    ends = np.append(starts[1:], np.inf)
    return [(max(a, x_min), min(b, x_max), float(kk)) for a, b, kk in zip(starts, ends, k) if b > x_min and a < x_max]


def animate_walk(result, params, path: str, title: str = "", fps: int = 25, speed: float = 1.0) -> int:
    """Write the animation of one (unbatched) walk ``result`` with a trajectory to ``path`` (.gif or .mp4);
    returns the number of frames. ``title``: the run's settings (the status line goes below it)."""
    suffix = path[path.rfind("."):].lower() if "." in path else ""
    if suffix not in FORMATS:
        raise ParameterError(f"the animation must be a {' or '.join(FORMATS)} file; got {path!r}")
    if suffix == ".mp4" and shutil.which("ffmpeg") is None:
        raise ParameterError("an .mp4 animation needs ffmpeg on the PATH; write a .gif instead")
    if result.trajectory is None:
        raise ParameterError("animate_walk needs a walk simulated with trajectory_every > 0")
    plt = pyplot()
    from matplotlib import animation
    from matplotlib.colors import LogNorm

    t, q, _ = trajectory_until_end(result)
    step = max(1, int(round(speed / (fps * max(float(t[1] - t[0]), 1e-9))))) if len(t) > 1 else 1
    t, q = t[::step], q[::step]
    robot, terrain = params.robot, params.terrain
    n = int(result.cycles)
    touchdowns = np.asarray(result.records.t)[:n]
    u_f = np.asarray(result.records.u_f)[:n]
    code = int(result.status)
    outcome = (f"{st.name(code)}: {n} cycles" if code == st.COMPLETED else
               f"{st.name(code)} in cycle {n + 1} (1-based): {st.message(code)}")
    hips = q[:, 0]
    x_lo, x_hi = float(hips.min()) - VIEW_WIDTH, float(hips.max()) + VIEW_WIDTH
    k_all = np.asarray(terrain.unit_stiffness, float)
    norm = LogNorm(vmin=max(float(k_all.min()), 1.0) / 1.5, vmax=float(k_all.max()) * 1.5)
    cmap = plt.cm.cividis

    fig, ax = plt.subplots(figsize=(8, 4.4))
    for a, b, k in _units(terrain, x_lo, x_hi):
        ax.fill_between([a, b], -0.04, 0.0, color=cmap(norm(k)), lw=0)
    for lo, hi in zip(np.asarray(terrain.pothole_start), np.asarray(terrain.pothole_end)):
        if hi > x_lo and lo < x_hi:
            ax.fill_between([lo, hi], -0.1, 0.0, color="0.1", lw=0)
            ax.text((lo + hi) / 2, -0.105, f"pothole {hi - lo:.2f} m", ha="center", va="top", fontsize=7,
                    clip_on=True)  # the camera moves: a label out of view must not be drawn beside the axes
    ax.axhline(0.0, color="0.3", lw=0.8)
    bar = fig.colorbar(plt.cm.ScalarMappable(norm=norm, cmap=cmap), ax=ax, fraction=0.03, pad=0.01)
    bar.set_label("ground stiffness k (N/m)")
    leg_a, = ax.plot([], [], "-", color="tab:blue", lw=2.5, label="leg A")
    leg_b, = ax.plot([], [], "--", color="tab:orange", lw=2.5, label="leg B")
    com, = ax.plot([], [], "o", color="tab:red", ms=5, label="CoM")
    label = ax.text(0.01, 0.97, "", transform=ax.transAxes, va="top", fontsize=9, family="monospace")
    ax.set_aspect("equal")
    ax.set_ylim(-0.16, 0.68)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title("\n".join(textwrap.wrap(title, 105) + [outcome]), fontsize=8)

    def draw(i):
        pts = stick_points(robot, q[i])
        leg_a.set_data(pts[:3, 0], pts[:3, 1])
        leg_b.set_data(pts[2:, 0], pts[2:, 1])
        c = np.asarray(kin.com_position(robot, q[i]))
        com.set_data([c[0]], [c[1]])
        done = int(np.searchsorted(touchdowns, t[i], side="right"))
        last = f"u_f of cycle {done} = {u_f[done - 1]:.3f} m/s" if done else "u_f: -"
        label.set_text(f"t = {t[i]:5.2f} s   cycle {min(done + 1, max(n, 1))}\n{last}")
        ax.set_xlim(q[i, 0] - VIEW_WIDTH / 2, q[i, 0] + VIEW_WIDTH / 2)
        return leg_a, leg_b, com, label

    movie = animation.FuncAnimation(fig, draw, frames=len(q), blit=False)
    writer = animation.PillowWriter(fps=fps) if suffix == ".gif" else animation.FFMpegWriter(fps=fps)

    def write(tmp: str) -> None:  # the writers infer the format from the file name's suffix
        try:
            movie.save(tmp + suffix, writer=writer)
            os.replace(tmp + suffix, tmp)
        except BaseException:  # a full disk, Ctrl-C: no partial movie left beside the temporary
            if os.path.exists(tmp + suffix):
                os.unlink(tmp + suffix)
            raise

    try:
        atomic_write(path, write)
    finally:
        plt.close(fig)
    return len(q)
