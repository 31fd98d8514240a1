"""Reproductions of the paper's pothole experiments: Fig. 5, Fig. 6 and the kappa = 0.32 case.

Each ``reproduce_*`` function runs its walks in one batched, jitted call, writes
into ``out_dir``

- ``<name>_cycles.csv``: one row per walk and cycle (variant columns, then the
  ``CycleRecord`` fields: t, u_i, v_i, x_i, y_i, u_f, v_f, x_f, y_f, step_length,
  x_fc, u_fd, lam; units as in ``afcjax.sim.walk.CycleRecord``),
- ``<name>_walks.csv``: one row per walk (status, cycles completed, fall cycle),
- PNG figures and ``<name>.md``, a short summary,

and returns the per-walk table. ``afcjax reproduce fig5|fig6|kappa --out DIR``
calls them. Set-ups (docs/potholes.md):

- Fig. 5 (section 4.2.1): k = 48e4 N/m, c = 100 N*s/m, one pothole of width
  W_g = 0.19 ... 0.27 m at span step 6; four variants: no substrategy, step
  length only (eq. 5), desired velocity only (eq. 6), both; AFC base. Potholes
  of variants with the step-length substrategy are placed with
  ``Placement(anchor="landing")``, the others with ``anchor="takeoff"``
  (afcjax.control.strategy explains why).
- Fig. 6 (section 4.2.2): the presets "table5-6-7" and "table5-8-9" walked to
  the end of the pothole series, with the controller (AFC + both
  substrategies) and without it (the fixed gait, which only takes the span
  steps that clear the potholes).
- kappa (the physical experiment's kappa = 0.32, model-notes section 5):
  span L_S(i) = (1 + kappa) L_Sd, adjustment L_S(i-1) = (1 - kappa) L_Sd, i.e.
  a pothole of width (1 + kappa) L_Sd - 2 margin, on the two Table 2
  materials, AFC with no substrategy (span steps only) and with the whole strategy.
- experiment (section 4.3, Figs. 7-10): the same kappa = 0.32 virtual pothole on a
  mixed pavement of the two Table 2 materials, three runs (three pavement
  layouts, ``EXPERIMENT_LAYOUTS``), whole strategy; per cycle u_fc (u_f), v_sc
  (the lowest horizontal CoM speed of the cycle, measured on the trajectory),
  the CoM's position relative to the stance foot (x_i, x_f) and the step length.
"""
from __future__ import annotations

import os
import time
from typing import Sequence

import numpy as np
import pandas as pd

from afcjax.control.presets import POTHOLE_SPEEDS, pothole_gait, strategy_preset
from afcjax.control.strategy import VARIANTS
from afcjax.io.files import atomic_write, write_text
from afcjax.io.progress import ChunkProgress
from afcjax.paper import scenario
from afcjax.physics.params import RobotParams
from afcjax.sim import status as st
from afcjax.sim.batch import simulate_batch, stack
from afcjax.sim.records import CycleRecord
from afcjax.sim.types import WalkParams

FIG5_WIDTHS = tuple(round(0.19 + 0.01 * i, 2) for i in range(9))  # m
FIG5_CYCLES = 20
FIG6_PRESETS = ("table5-6-7", "table5-8-9")
KAPPA = 0.32
KAPPA_GROUNDS = {"PVC": (9.7e4, 115.0), "poplar board": (69e4, 35.0)}  # Table 2: (k in N/m, c in N*s/m)
KAPPA_STEP = 6
KAPPA_CYCLES = 16
# Three runs of the physical-experiment analogue: ground material (a KAPPA_GROUNDS key) from each footstep on.
EXPERIMENT_LAYOUTS = {
    "run 1: board, PVC from step 4, board from step 9": ((1, 4, 9), ("poplar board", "PVC", "poplar board")),
    "run 2: PVC, board from step 4, PVC from step 9": ((1, 4, 9), ("PVC", "poplar board", "PVC")),
    "run 3: board and PVC every 2 steps": ((1, 3, 5, 7, 9, 11, 13, 15),
                                            ("poplar board", "PVC") * 4),
}
EXPERIMENT_CYCLES = 16


def run_cases(cases: list[tuple[dict, WalkParams]], policy, cycles: int, trajectory_every: int = 0):
    """Simulate ``cases`` (label dict, WalkParams) in one batch with ``policy``: (per-walk table, per-cycle
    table, WalkResult, with a trajectory sampled every ``trajectory_every`` steps when > 0). Label keys become
    the leading columns of both tables."""
    labels = [label for label, _ in cases]
    result = simulate_batch(stack([p for _, p in cases]), policy, max_cycles=cycles, max_time=0.6 * cycles + 2.0,
                            trajectory_every=trajectory_every, progress=ChunkProgress(f"chunks ({len(cases)} walks)"))
    walks, rows = [], []
    rec = {name: np.asarray(getattr(result.records, name)) for name in CycleRecord._fields}
    for j, label in enumerate(labels):
        n = int(result.cycles[j])
        code = int(result.status[j])
        walks.append(dict(label, status=st.name(code), cycles=n, completed=code == st.COMPLETED,
                          fall_cycle=np.nan if code == st.COMPLETED else n + 1, time_s=float(result.time[j])))
        for i in range(n):
            row = dict(label, cycle=i + 1)
            row.update({name: float(rec[name][j, i]) for name in CycleRecord._fields if name != "status"})
            rows.append(row)
    return pd.DataFrame(walks), pd.DataFrame(rows), result


def _fall(walk) -> str:
    """A walk's fall cycle for a table: the 1-based cycle it fell in, '-' when it completed."""
    return "-" if walk.completed else str(int(walk.fall_cycle))


def _save(out_dir: str, name: str, walks: pd.DataFrame, cycles: pd.DataFrame) -> None:
    for table, suffix in ((walks, "walks"), (cycles, "cycles")):
        atomic_write(os.path.join(out_dir, f"{name}_{suffix}.csv"), lambda tmp, t=table: t.to_csv(tmp, index=False))


def pothole_speed(preset: str, u_fd: float | None = None) -> float:
    """u_fd (m/s) of a reproduction: ``u_fd``, or the preset's ``presets.POTHOLE_SPEEDS`` when None."""
    return float(POTHOLE_SPEEDS[preset] if u_fd is None else u_fd)


def pothole_placement(u_fd: float, preset: str, anchor: str, margin: float = 0.01) -> scenario.Placement:
    """Pothole placement (``scenario.Placement``) on the plan step of ``preset``'s gait at u_fd (m/s)."""
    return scenario.Placement.for_robot(gait=pothole_gait(u_fd, preset), anchor=anchor, margin=margin)


def strategy_walk(terrain, preset: str, u_fd: float | None = None, step_on: float = 1.0, velocity_on: float = 1.0, *,
                  gait_preset: str | None = None, robot: RobotParams = RobotParams(), **overrides) -> WalkParams:
    """Validated ``WalkParams`` of a pothole walk of ``robot``: preset ``preset``'s strategy (``presets.strategy_preset``)
    at u_fd (m/s, default the preset's ``POTHOLE_SPEEDS``) with the substrategy switches, ``overrides`` of its fields,
    and the gait of ``gait_preset`` (default: ``preset``; the gait must match the placement the terrain was built with,
    ``pothole_placement``). Walk it with ``controller(preset)``."""
    speed = pothole_speed(preset, u_fd)
    _, params = strategy_preset(preset, speed, step_length_control=step_on, velocity_control=velocity_on, **overrides)
    return WalkParams(robot, terrain, pothole_gait(speed, gait_preset or preset), params).validate()


def controller(preset: str, base: str = "afc"):
    """The policy object (``PotholeStrategy``) that walks preset ``preset``'s ``strategy_walk``s."""
    return strategy_preset(preset, base=base)[0]


# ----------------------------------------------------------------------------------------------- Fig. 5


def fig5_cases(widths: Sequence[float] = FIG5_WIDTHS, preset: str = "robust", u_fd: float | None = None,
               gait_preset: str | None = None):
    """(label, WalkParams) for every variant x width of Fig. 5 with the ``preset`` controller at u_fd (m/s, default
    the preset's) on the pothole gait of ``gait_preset`` (default ``preset``); walk them with ``controller(preset)``."""
    speed = pothole_speed(preset, u_fd)
    cases = []
    for variant, (step_on, velocity_on) in VARIANTS.items():
        placement = pothole_placement(speed, gait_preset or preset, scenario.anchor_for(step_on))
        for width in widths:
            terrain = scenario.fig5(width, placement=placement).terrain
            cases.append((dict(preset=preset, variant=variant, width=width),
                          strategy_walk(terrain, preset, speed, step_on, velocity_on, gait_preset=gait_preset)))
    return cases


def reproduce_fig5(out_dir: str, widths: Sequence[float] = FIG5_WIDTHS, cycles: int = FIG5_CYCLES,
                   preset: str = "robust", u_fd: float | None = None) -> pd.DataFrame:
    """Fig. 5: variants x widths on k = 48e4, c = 100 with the ``preset`` controller ("literal", "calibrated" or
    "robust", ``afcjax.control.presets``) at u_fd (m/s, default the preset's); writes data, figures, fig5.md;
    per-walk table."""
    from afcjax.io import plotting

    t0 = time.time()
    speed = pothole_speed(preset, u_fd)
    walks, per_cycle, _ = run_cases(fig5_cases(widths, preset, speed), controller(preset), cycles)
    seconds = time.time() - t0
    _save(out_dir, "fig5", walks, per_cycle)
    settings = (f"Fig. 5 ground k = {scenario.FIG5_STIFFNESS:.3g} N/m, c = {scenario.FIG5_DAMPING:.3g} N*s/m; one "
                f"pothole, span step {scenario.FIG5_STEP}; AFC u_fd = {speed:.2f} m/s; "
                f"preset {preset!r}; {cycles} cycles")
    plotting.plot_fig5(per_cycle, walks, os.path.join(out_dir, "fig5_velocity.png"), span_cycle=scenario.FIG5_STEP,
                       settings=settings)
    plotting.plot_success(walks, "variant", "width", os.path.join(out_dir, "fig5_success.png"),
                          title=f"Fig. 5, preset {preset!r}: k = {scenario.FIG5_STIFFNESS:.3g} N/m, "
                          f"c = {scenario.FIG5_DAMPING:.3g} N*s/m, u_fd = {speed:.2f} m/s, "
                          f"span step {scenario.FIG5_STEP}\n(cell: 'walks' = all {cycles} cycles, else the status "
                          "@ the 1-based cycle it fell in)")
    lines = [f"# Fig. 5 reproduction ({cycles} cycles, {len(walks)} walks, {seconds:.0f} s)", "",
             f"k = {scenario.FIG5_STIFFNESS:.3g} N/m, c = {scenario.FIG5_DAMPING:.3g} N*s/m, pothole at span step "
             f"{scenario.FIG5_STEP}, AFC u_fd = {speed:.2f} m/s, controller preset "
             f"{preset!r} (docs/potholes.md section 2). "
             "Figures: fig5_velocity.png, fig5_success.png. Data: fig5_walks.csv, fig5_cycles.csv. "
             "Cells: `walks` = all cycles walked, else the status @ the 1-based cycle the walk fell in "
             "(fall_cycle = completed cycles + 1; README \"Reading the outputs\").", "",
             "| variant | " + " | ".join(f"{w:.2f}" for w in sorted(walks.width.unique())) + " |",
             "|---|" + "---|" * walks.width.nunique()]
    for variant in VARIANTS:
        sub = walks[walks.variant == variant].sort_values("width")
        lines.append(f"| {variant} | " + " | ".join(
            "walks" if r.completed else f"{r.status} @{int(r.fall_cycle)}" for r in sub.itertuples()) + " |")
    from afcjax.paper.claims import fig5_claims  # it judges this function's tables

    lines += ["", "| where | the paper says | ours | holds |", "|---|---|---|---|"]
    lines += [f"| {c.source} | {c.claim} | {c.measured} | {c.verdict} |"
              for c in fig5_claims(preset, walks, per_cycle, speed)]
    write_text(os.path.join(out_dir, "fig5.md"), "\n".join(lines) + "\n")
    return walks


# ----------------------------------------------------------------------------------------------- Fig. 6


def fig6_cases(damping_unit: str = "printed", preset: str = "robust", u_fd: float | None = None):
    """{"with": [(label, WalkParams)], "without": [...]}: both table sets with the ``preset`` controller at u_fd
    (m/s, default the preset's; AFC + both substrategies, landing anchor, walked by ``controller(preset)``) and
    without it (fixed gait, takeoff anchor, walked by ``controller(preset, "fixed")``)."""
    speed = pothole_speed(preset, u_fd)
    cases = {"with": [], "without": []}
    for name in FIG6_PRESETS:
        for with_or_without, anchor, on in (("with", "landing", 1.0), ("without", "takeoff", 0.0)):
            sc = scenario.preset(name, damping_unit=damping_unit, placement=pothole_placement(speed, preset, anchor))
            cases[with_or_without].append((dict(preset=preset, tables=name, controller=with_or_without,
                                                stop=int(sc.stop)), strategy_walk(sc.terrain, preset, speed, on, on)))
    return cases


def reproduce_fig6(out_dir: str, damping_unit: str = "printed", preset: str = "robust",
                   u_fd: float | None = None) -> pd.DataFrame:
    """Fig. 6: both table sets with and without the controller, walked to the Stop step; per-walk table."""
    from afcjax.io import plotting

    t0 = time.time()
    speed = pothole_speed(preset, u_fd)
    cases = fig6_cases(damping_unit, preset, speed)
    cycles = max(label["stop"] for label, _ in cases["with"])
    with_w, with_c, _ = run_cases(cases["with"], controller(preset), cycles)
    without_w, without_c, _ = run_cases(cases["without"], controller(preset, "fixed"), cycles)
    seconds = time.time() - t0
    walks, per_cycle = pd.concat([with_w, without_w]), pd.concat([with_c, without_c])
    _save(out_dir, "fig6", walks, per_cycle)
    holes = {label["tables"]: params.terrain.pothole_step for label, params in cases["with"]}
    settings = (f"Fig. 6: Tables 5-9, damping of Tables 6 and 8 read as {damping_unit!r}; with the controller: AFC "
                f"u_fd = {speed:.2f} m/s, both substrategies, preset {preset!r}; "
                f"without: the fixed gait; {cycles} cycles")
    plotting.plot_fig6(per_cycle, walks, holes, os.path.join(out_dir, "fig6.png"), settings=settings)
    lines = [f"# Fig. 6 reproduction ({len(walks)} walks to step {cycles}, {seconds:.0f} s)", "",
             f"Damping of Tables 6 and 8 read as {damping_unit!r} (docs/tables.md). With the controller: AFC "
             "(u_fd = {:.2f} m/s) and both substrategies, preset {!r}; without: the fixed gait, which only takes the "
             "span steps that clear the potholes. Figure: fig6.png. Data: fig6_walks.csv, fig6_cycles.csv.".format(
                 speed, preset), "",
             "| tables | controller | status | cycles completed | fell in cycle (1-based) | min u_f (m/s) |",
             "|---|---|---|---|---|---|"]
    for r in walks.itertuples():
        sub = per_cycle[(per_cycle.tables == r.tables) & (per_cycle.controller == r.controller)]
        lines.append(f"| {r.tables} | {r.controller} | {r.status} | {r.cycles} | {_fall(r)} | "
                     f"{sub.u_f.min() if len(sub) else float('nan'):.3f} |")
    write_text(os.path.join(out_dir, "fig6.md"), "\n".join(lines) + "\n")
    return walks


# ----------------------------------------------------------------------------------------------- kappa


def kappa_cases(kappa: float = KAPPA, margin: float = 0.01, preset: str = "robust", u_fd: float | None = None):
    """(label, WalkParams) on both Table 2 materials: span (1 + kappa) L_Sd, adjustment (1 - kappa) L_Sd; preset
    ``preset`` at u_fd (m/s, default the preset's)."""
    speed = pothole_speed(preset, u_fd)
    nominal = float(pothole_gait(speed, preset).step_length)
    width = (1.0 + kappa) * nominal - 2.0 * margin
    cases = []
    for material, (k, c) in KAPPA_GROUNDS.items():
        for variant, on in (("no substrategy", 0.0), ("whole strategy", 1.0)):
            placement = pothole_placement(speed, preset, scenario.anchor_for(on), margin)
            sc = scenario.flat_with_potholes([KAPPA_STEP], [width], stiffness=k, damping=c, placement=placement)
            cases.append((dict(preset=preset, material=material, variant=variant, width=round(width, 4)),
                          strategy_walk(sc.terrain, preset, speed, on, on)))
    return cases


def reproduce_kappa(out_dir: str, kappa: float = KAPPA, cycles: int = KAPPA_CYCLES,
                    preset: str = "robust", u_fd: float | None = None) -> pd.DataFrame:
    """The physical-experiment-like case on Table 2 materials; per-walk table; writes kappa.png, kappa.md."""
    from afcjax.io import plotting

    speed = pothole_speed(preset, u_fd)
    cases = kappa_cases(kappa, preset=preset, u_fd=speed)
    walks, per_cycle, _ = run_cases(cases, controller(preset), cycles)
    _save(out_dir, "kappa", walks, per_cycle)
    plotting.plot_fig5(per_cycle.assign(variant=per_cycle.material + ", " + per_cycle.variant),
                       walks.assign(variant=walks.material + ", " + walks.variant),
                       os.path.join(out_dir, "kappa.png"), span_cycle=KAPPA_STEP, color_by="variant",
                       settings=f"kappa = {kappa}: pothole of {walks.width.iloc[0]:.3f} m at span step {KAPPA_STEP} on "
                                f"the Table 2 materials; AFC u_fd = {speed:.2f} m/s; "
                                f"preset {preset!r}; {cycles} cycles")
    lines = [f"# kappa = {kappa} on the Table 2 materials ({cycles} cycles, preset {preset!r})", "",
             f"Pothole of width {walks.width.iloc[0]:.3f} m at span step {KAPPA_STEP} (span (1 + kappa) L_Sd with "
             "1 cm margins). Figure: kappa.png.", "",
             "| material | variant | status | cycles completed | fell in cycle (1-based) |",
             "|---|---|---|---|---|"]
    lines += [f"| {r.material} | {r.variant} | {r.status} | {r.cycles} | {_fall(r)} |" for r in walks.itertuples()]
    write_text(os.path.join(out_dir, "kappa.md"), "\n".join(lines) + "\n")
    return walks


# ----------------------------------------------------------------------------------------------- experiment


def experiment_cases(kappa: float = KAPPA, margin: float = 0.01, preset: str = "robust", u_fd: float | None = None,
                     cage: bool = False):
    """(label, WalkParams) of the three runs: ``EXPERIMENT_LAYOUTS`` pavements with a kappa virtual pothole
    (width (1 + kappa) L_Sd - 2 margin) at span step ``KAPPA_STEP``, whole strategy of ``preset`` at u_fd (m/s,
    default the preset's); ``cage``: the robot in the paper's 5.8 kg guide cage (``RobotParams.with_cage``:
    horizontal-only inertia at the hip, no weight)."""
    robot = RobotParams(with_cage=cage)
    speed = pothole_speed(preset, u_fd)
    nominal = float(pothole_gait(speed, preset).step_length)
    width = (1.0 + kappa) * nominal - 2.0 * margin
    placement = pothole_placement(speed, preset, "landing", margin)
    cases = []
    for run, (starts, materials) in EXPERIMENT_LAYOUTS.items():
        k, c = zip(*(KAPPA_GROUNDS[m] for m in materials))
        sc = scenario.build_scenario(starts, k, c, [KAPPA_STEP], [width], placement=placement)
        cases.append((dict(preset=preset, run=run, width=round(width, 4), cage=cage),
                      strategy_walk(sc.terrain, preset, speed, robot=robot)))
    return cases


def lowest_speeds(robot: RobotParams, trajectory, touchdown_times, cycles: int) -> np.ndarray:
    """v_sc per cycle (m/s): the lowest horizontal CoM speed between consecutive touchdowns (cycle 0 from t = 0),
    from a sampled trajectory (t (S,), q (S, 6), qd (S, 6)) of one walk; NaN for cycles without samples."""
    import jax

    from afcjax.physics import kinematics as kin

    t, q, qd = (np.asarray(a) for a in trajectory)
    com_rate = jax.vmap(lambda qq, vv: jax.jvp(lambda x: kin.com_position(robot, x), (qq,), (vv,))[1])
    u = np.asarray(com_rate(q, qd))[:, 0]
    bounds = np.concatenate([[0.0], np.asarray(touchdown_times)[:cycles]])
    out = np.full(cycles, np.nan)
    for n in range(cycles):
        inside = (t > bounds[n]) & (t <= bounds[n + 1])
        if inside.any():
            out[n] = u[inside].min()
    return out


def mean_speeds(x_i, x_f, t) -> np.ndarray:
    """Fig. 8's average horizontal CoM speed of each cycle of one walk (m/s): the CoM moves from x_i behind the stance
    foot to x_f ahead of it, (x_i + x_f) / (t_n - t_(n-1)), cycle 0 from t = 0. x_i, x_f (m), t (s, the touchdown that
    ends each cycle): (n,) arrays in cycle order."""
    t = np.asarray(t, dtype=float)
    return (np.asarray(x_i, dtype=float) + np.asarray(x_f, dtype=float)) / np.diff(np.concatenate([[0.0], t]))


def reproduce_experiment(out_dir: str, kappa: float = KAPPA, cycles: int = EXPERIMENT_CYCLES,
                         preset: str = "robust", u_fd: float | None = None, cage: bool = False) -> pd.DataFrame:
    """Section 4.3's experiment analogue (three runs; ``cage``: in the guide cage, as the paper's robot walked);
    per-walk table; writes experiment.png, experiment_snapshots.png, experiment.md and the CSVs (the per-cycle
    table gains v_sc, the average speed u_avg (``mean_speeds``) and the stance foot's material), named
    experiment_cage* with the cage."""
    from afcjax.io import plotting

    t0 = time.time()
    speed = pothole_speed(preset, u_fd)
    cases = experiment_cases(kappa, preset=preset, u_fd=speed, cage=cage)
    name, in_cage = ("experiment_cage", ", in the 5.8 kg cage") if cage else ("experiment", "")
    walks, per_cycle, result = run_cases(cases, controller(preset), cycles, trajectory_every=20)
    v_sc, material = [], []  # per cycle, in per_cycle's order (walk by walk, cycle by cycle)
    for j, (label, params) in enumerate(cases):
        n = int(result.cycles[j])
        one = [np.asarray(a)[j] for a in result.trajectory]
        v_sc.extend(lowest_speeds(params.robot, one, np.asarray(result.records.t)[j], n))
        starts, materials = EXPERIMENT_LAYOUTS[label["run"]]  # footstep i stands on the last unit started by i
        material.extend(materials[max(int(np.searchsorted(starts, i, side="right")) - 1, 0)] for i in range(n))
    u_avg = np.concatenate([mean_speeds(sub.x_i, sub.x_f, sub.t) for _, sub in per_cycle.groupby("run", sort=False)])
    per_cycle = per_cycle.assign(v_sc=v_sc, u_avg=u_avg, material=material)
    _save(out_dir, name, walks, per_cycle)
    first_label, first = cases[0]
    t, q, _ = (np.asarray(a)[0] for a in result.trajectory)
    plotting.plot_snapshots(first.robot, first.terrain, t, q, np.asarray(result.records.t)[0][:int(result.cycles[0])],
                            KAPPA_STEP, os.path.join(out_dir, f"{name}_snapshots.png"),
                            title=f"Fig. 7 analogue, {first_label['run']}{in_cage}: kappa = {kappa} pothole "
                            f"(W = {first_label['width']:.3f} m), u_fd = {speed:.2f} m/s, preset {preset!r}")
    plotting.plot_experiment(per_cycle, walks, os.path.join(out_dir, f"{name}.png"), span_cycle=KAPPA_STEP,
                             title=f"kappa = {kappa} virtual pothole (W = {walks.width.iloc[0]:.3f} m) on a mixed "
                             f"pavement{in_cage}, u_fd = {speed:.2f} m/s, preset {preset!r}")
    lines = [f"# Physical-experiment analogue: kappa = {kappa} on a mixed pavement{in_cage} ({cycles} cycles, preset "
             f"{preset!r}, {time.time() - t0:.0f} s)", "",
             f"Pothole of width {walks.width.iloc[0]:.3f} m at span step {KAPPA_STEP}; poplar board "
             f"{KAPPA_GROUNDS['poplar board']} and PVC {KAPPA_GROUNDS['PVC']} (k N/m, c N*s/m). v_sc: the lowest "
             f"horizontal CoM speed of the cycle; u_avg: its average speed (Fig. 8's caption). Figure: {name}.png (u_fc, "
             f"v_sc and u_avg, x_i and x_f, L_S per cycle), {name}_snapshots.png (Fig. 7: the robot in the normal, "
             "adjustment, span and recovery gaits of run 1).", "",
             "| run | status | cycles completed | fell in cycle (1-based) | min v_sc (m/s) | u_fc range (m/s) | u_avg range (m/s) |",
             "|---|---|---|---|---|---|---|"]
    for r in walks.itertuples():
        sub = per_cycle[per_cycle.run == r.run]
        lines.append(f"| {r.run} | {r.status} | {r.cycles} | {_fall(r)} | {sub.v_sc.min():.3f} | "
                     f"{sub.u_f.min():.3f}-{sub.u_f.max():.3f} | {sub.u_avg.min():.3f}-{sub.u_avg.max():.3f} |")
    write_text(os.path.join(out_dir, f"{name}.md"), "\n".join(lines) + "\n")
    return walks
