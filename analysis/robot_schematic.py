"""The robot and the pothole placement rule, drawn from the parameters (docs/model.md, docs/potholes.md).

    python -m analysis.robot_schematic --out docs/figures/robot-schematic.png

(a) UABOT at the first touchdown of the nominal gait (``afcjax.sim.initial.initial_state``): link lengths,
CoM offsets and masses from ``RobotParams``, the generalised coordinates (hip x, y; thigh angles theta
from the downward vertical; knee angles psi relative to the thigh), the link CoMs and the whole-robot
CoM. (b) Where a pothole of width W with span step P goes relative to the nominal foothold plan
(``afcjax.paper.scenario.Placement``): the landing anchor (step-length substrategy on) and the take-off
anchor (off), each a margin m from the planned foothold beside it.
"""
from __future__ import annotations

import argparse

import numpy as np

import afcjax
from afcjax.io.plotting import pyplot, save_atomic, stick_points
from afcjax.physics import kinematics as kin
from afcjax.paper.scenario import Placement, pothole_intervals
from afcjax.sim.initial import initial_state


def _arc(ax, centre, radius, start, end, label, color):
    """An angle arc between absolute directions ``start`` and ``end`` (rad from the downward vertical)."""
    phi = np.linspace(start, end, 30)
    ax.plot(centre[0] + radius * np.sin(phi), centre[1] - radius * np.cos(phi), color=color, lw=1)
    mid = 0.5 * (start + end)
    ax.text(centre[0] + 1.35 * radius * np.sin(mid), centre[1] - 1.35 * radius * np.cos(mid), label, color=color,
            ha="center", va="center", fontsize=9)


def draw_robot(ax, robot: afcjax.RobotParams, gait: afcjax.GaitParams) -> None:
    params = afcjax.WalkParams(robot, afcjax.flat_ground(48e4, 100.0), gait)
    q, _ = initial_state(params, afcjax.FixedGait().init(params)[0])
    q = np.asarray(q)
    pts = stick_points(robot, q)
    ax.axhline(0.0, color="0.3", lw=1)
    ax.plot(pts[:3, 0], pts[:3, 1], "-", color="tab:blue", lw=3, label="leg A (stance)")
    ax.plot(pts[2:, 0], pts[2:, 1], "--", color="tab:orange", lw=3, label="leg B (swing, about to lift)")
    links = np.asarray(kin.link_com_positions(robot, q))
    ax.plot(links[1:, 0], links[1:, 1], "kx", ms=6, label="link CoMs")
    ax.plot(*q[:2], "ko", ms=9)
    com = np.asarray(kin.com_position(robot, q))
    ax.plot(*com, "o", color="tab:red", ms=7, label="robot CoM")
    hip, knee_a = q[:2], pts[1]
    ax.plot([hip[0], hip[0]], [hip[1], hip[1] - 0.2], ":", color="0.5", lw=1)
    ax.plot([knee_a[0], knee_a[0] + 0.15 * np.sin(q[2])], [knee_a[1], knee_a[1] - 0.15 * np.cos(q[2])], ":",
            color="0.5", lw=1)
    _arc(ax, hip, 0.09, 0.0, q[2], r"$\theta_A$", "tab:blue")
    _arc(ax, hip, 0.14, 0.0, q[4], r"$\theta_B$", "tab:orange")
    _arc(ax, knee_a, 0.07, q[2], q[2] + q[3], r"$\psi_A$", "tab:blue")
    ax.annotate(f"hip ({robot.hip_mass:g} kg): (x, y); hip motor on $\\theta_B - \\theta_A$", hip,
                xytext=(10, 12), textcoords="offset points", fontsize=8)
    ax.annotate(f"thigh l1 = {robot.thigh_length:g} m, {robot.thigh_mass:g} kg, CoM {robot.thigh_com:g} m below the hip",
                links[1], xytext=(14, 0), textcoords="offset points", fontsize=8)
    ax.annotate(f"shank l2 = {robot.shank_length:g} m, {robot.shank_mass:g} kg, CoM {robot.shank_com:g} m below the knee;"
                " knee motor on $\\psi$", links[2], xytext=(14, -4), textcoords="offset points", fontsize=8)
    ax.annotate("point foot: Kelvin-Voigt ground unit (k, c)", pts[0], xytext=(8, -14), textcoords="offset points",
                fontsize=8)
    ax.set_aspect("equal")
    ax.set_xlim(-0.45, 0.75)
    ax.set_ylim(-0.08, 0.72)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(loc="upper left", fontsize=8)
    ax.set_title(f"(a) UABOT at the first touchdown: L_S = {float(gait.step_length):g} m, x_fc = "
                 f"{float(gait.final_com_x):g} m, CoM height {float(gait.com_height):g} m; "
                 f"{robot.total_mass:g} kg without the cage ({robot.cage_mass:g} kg on x only)", fontsize=9)


def draw_placement(ax, step: int = 6, width: float = 0.23) -> None:
    landing, takeoff = Placement(anchor="landing"), Placement(anchor="takeoff")
    plan = landing.step_length
    for j in range(step - 3, step + 2):
        ax.plot([j * plan] * 2, [-0.3, 2.3], ":", color="0.6", lw=0.8)
        ax.text(j * plan, 2.4, f"foothold {j}\n{j * plan:.2f} m", ha="center", va="bottom", fontsize=7)
    rows = [("landing anchor (eq. 5 on)", landing, 1.5), ("take-off anchor (eq. 5 off)", takeoff, 0.3)]
    for label, placement, y in rows:
        (start, w), = pothole_intervals([step], [width], placement)
        ax.fill_between([start, start + w], y, y + 0.6, color="0.15")
        ax.text(start + w / 2, y + 0.3, f"W = {w:.2f} m", color="w", ha="center", va="center", fontsize=8)
        ax.text((step - 3) * plan - 0.02, y + 0.3, label, ha="right", va="center", fontsize=8)
        near = step * plan if placement.anchor == "landing" else (step - 1) * plan
        edge = start + w if placement.anchor == "landing" else start
        ax.annotate("", (edge, y + 0.65), (near, y + 0.65), arrowprops=dict(arrowstyle="<->", lw=0.8))
        ax.text(0.5 * (edge + near), y + 0.72, f"m = {placement.margin * 100:g} cm", ha="center", fontsize=7)
    for j, name in ((step - 2, "adjustment"), (step - 1, "span"), (step, "recovery")):
        ax.text((j + 0.5) * plan, -0.2, f"{name} cycle\n(0-based {j}, lands on foothold {j + 1})", ha="center",
                va="top", fontsize=7)
    ax.set_xlim((step - 4.6) * plan, (step + 1.4) * plan)
    ax.set_ylim(-0.75, 3.0)
    ax.set_yticks([])
    ax.set_xlabel("x (m)")
    ax.set_title(f"(b) A pothole of W = {width:g} m with span step P = {step} on the plan footholds j L_Sd "
                 f"(L_Sd = {plan:g} m): [P L_Sd - m - W, P L_Sd - m) or [(P - 1) L_Sd + m, ... + W)", fontsize=9)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="docs/figures/robot-schematic.png")
    args = ap.parse_args()
    plt = pyplot()
    fig, (ax_r, ax_p) = plt.subplots(2, 1, figsize=(11, 10), gridspec_kw={"height_ratios": [1.5, 1]})
    draw_robot(ax_r, afcjax.RobotParams(), afcjax.GaitParams())
    draw_placement(ax_p)
    fig.tight_layout()
    save_atomic(fig, args.out)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
