"""``afcjax walk`` and ``afcjax export-mjcf``: one walk from command-line options (registered by ``afcjax.cli``).

Both take the same ground, controller, gait and simulation options and run the same walk
(``simulate_walk``); ``walk`` prints its per-cycle table and can plot or animate it, ``export-mjcf`` writes
the walk's MuJoCo model with its states as keyframes (``afcjax.mjx.export``). Input errors raise
``ParameterError`` before any simulation.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import sys

from afcjax.control.presets import AFC_PRESETS, afc_preset
from afcjax.control.strategy import VARIANTS
from afcjax.io.cycle_table import CYCLE_UNITS, cycle_rows, cycle_table
from afcjax.physics.config import CONTACT_MODELS, CONTACT_ONSETS
from afcjax.sim import status as st
from afcjax.validation import ParameterError, check_writable

TRAJECTORY_SAMPLE_S = 0.01  # s between the trajectory samples kept for a plot, an animation or keyframes


def add_parsers(sub) -> None:
    """Add the ``walk`` and ``export-mjcf`` subcommands to an argparse subparsers object."""
    p = sub.add_parser(
        "walk",
        help="simulate one walk and print a per-cycle table",
        description="Simulate one walk of the UABOT biped and print one row per walking cycle.",
        epilog=st.help_text(),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    _walk_arguments(p)
    o = p.add_argument_group("output")
    o.add_argument("--json", action="store_true", help="print JSON instead of a table")
    o.add_argument("--plot", metavar="FILE.png", help="write CoM velocity per cycle and stick figures")
    o.add_argument("--animate", metavar="FILE.gif|FILE.mp4", help="write an animation of the walk (MP4 needs ffmpeg)")
    p.set_defaults(func=_cmd_walk)

    m = sub.add_parser(
        "export-mjcf",
        help="write a walk's MuJoCo model (robot, ground units, potholes) with its states as keyframes "
        "(needs afcjax[mjx])",
        description="Simulate the walk the options describe (as `afcjax walk`) and write its MJCF: the robot, "
        "the ground units and potholes with the contact parameters for --dt, and one keyframe per --key-every "
        "seconds of the walk. `python -m mujoco.viewer --mjcf=FILE.xml` opens it; the Simulation panel's Key "
        "slider and 'Load key' step through the walk. MuJoCo run from a key does not walk: the gait "
        "controller is afcjax's, and the file's motors get ctrl = 0.",
        epilog=st.help_text(),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    _walk_arguments(m)
    e = m.add_argument_group("output")
    e.add_argument("--out", required=True, metavar="FILE.xml", help="MJCF file to write")
    e.add_argument("--key-every", type=float, default=0.05, metavar="S",
                   help="seconds of the walk between keyframes, a multiple of 0.01 in [0.01, 10], default 0.05")
    m.set_defaults(func=_cmd_export_mjcf)


# the Fig. 5 variants with option-style names (step-length)
STRATEGIES = {name.replace(" ", "-"): flags for name, flags in VARIANTS.items()}


def _pothole(text: str) -> tuple[str, float, float]:
    """Parse W@P (width in m at span step P) -> ("step", W, P), or START:WIDTH (m) -> ("x", START, WIDTH)."""
    try:
        if "@" in text:
            width, step = text.split("@")
            return "step", float(width), float(step)
        start, width = (float(v) for v in text.split(":"))
        return "x", start, width
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--pothole expects W@P (width in m at span step P, e.g. 0.2@6) or START:WIDTH in m (e.g. 1.0:0.2); "
            f"got {text!r}") from None


def _walk_arguments(p) -> None:
    """The ground, controller, gait and simulation options of one walk."""
    g = p.add_argument_group("ground")
    g.add_argument("--stiffness", "-k", type=float, default=48e4, help="ground stiffness k (N/m), default 48e4")
    g.add_argument("--damping", "-c", type=float, default=100.0, help="ground damping c (N*s/m), default 100")
    g.add_argument("--friction", type=float, default=None,
                   help="Coulomb friction coefficient, default 0.8 (or a terrain file's; not both)")
    g.add_argument(
        "--pothole", type=_pothole, action="append", default=[], metavar="W@P|START:WIDTH",
        help="pothole of width W m at span step P (placed on the foothold plan, docs/potholes.md), or from "
        "x = START m of WIDTH m (repeatable; one form per walk)",
    )
    g.add_argument("--terrain", default="flat", metavar="flat|PRESET|FILE",
                   help=f"flat (-k, -c, --pothole), a paper preset ({', '.join(_presets())}: compliance Tables 5+6 "
                   "or 5+8 with pothole Tables 7 or 9), or a terrain file (TOML/JSON, docs/terrain-files.md)")
    g.add_argument("--damping-unit", choices=("printed", "slip"), default="printed",
                   help="presets: Tables 6 and 8 damping in 1e5 N*s/m as printed, or 1e3 (unit slip)")
    c = p.add_argument_group("controller")
    c.add_argument("--controller", choices=("fixed", "afc"), default="fixed",
                   help="fixed: the nominal gait every cycle; afc: the adaptive feedforward controller (eqs. 2-3)")
    c.add_argument("--u-fd", type=float, default=0.6, help="AFC desired end-of-cycle CoM velocity u_fd (m/s), default 0.6")
    c.add_argument("--preset", choices=AFC_PRESETS, default="robust",
                   help="the controller (afcjax.control.presets): robust (default; the AFC on the paper's rod with exact "
                   "roots, lambda in [-2, 1], relaxation 0.75, tracking offset, x_fc floor; with --strategy the robust "
                   "pothole strategy), calibrated (the printed eqs. 2-3 on the rod model fitted to this robot, "
                   "|lambda| <= 1, relaxation alpha(u_fd); with --strategy the strategy as printed) or literal (the "
                   "printed eqs. 2-3 on the paper's rod, |lambda| <= 1, deadbeat, fixed L_S; with --strategy the "
                   "strategy as printed); docs/calibration.md, docs/potholes.md section 2")
    c.add_argument("--afc-mode", choices=("closed", "exact", "paper"), default=None,
                   help="override the preset's eqs. 2-3: exact roots from closed forms (robust), the same by Newton "
                   "iterations, or the paper's first-order steps (calibrated, literal)")
    c.add_argument("--relaxation", type=float, default=None,
                   help="override the preset's x_fc update relaxation alpha in (0, 1] (robust 0.75)")
    c.add_argument("--strategy", choices=tuple(STRATEGIES), default=None,
                   help="pothole strategy over the controller: eq. 5 step length, eq. 6 desired velocity (AFC "
                   "only), both, or none (span steps only); needs potholes given as W@P or a --terrain preset; the "
                   "walk keeps --step-length as the plan step L_Sd at every u_fd (afcjax reproduce uses the "
                   "preset's pothole gait, afcjax.control.presets.pothole_gait)")
    a = p.add_argument_group("gait (nominal; the AFC starts from it)")
    a.add_argument("--step-length", type=float, default=0.18, help="step length L_S (m), default 0.18; with --controller afc the step at u_fd = 0.6 m/s, "
                   "scaled by u_fd / 0.6 (afcjax.control.afc.step_length)")
    a.add_argument("--final-com-x", type=float, default=0.10, help="CoM x_f ahead of the stance foot at touchdown (m), default 0.10")
    a.add_argument("--com-height", type=float, default=0.40, help="CoM height (m), default 0.40")
    a.add_argument("--clearance", type=float, default=0.04, help="swing-foot clearance (m), default 0.04")
    a.add_argument("--initial-speed", type=float, default=0.7, help="CoM speed at the first touchdown (m/s), default 0.7")
    s = p.add_argument_group("simulation")
    s.add_argument("--cycles", type=int, default=30, help="walking cycles to simulate, default 30")
    s.add_argument("--max-time", type=float, default=None, help="simulated time limit (s), default 0.5 s per cycle + 2")
    s.add_argument("--dt", type=float, default=1e-4, help="time step (s), default 1e-4; at most 2e-3 and within the "
                   "ground's stable step, (c + sqrt(c^2 + 4 k m)) / k (docs/model.md section 4)")
    s.add_argument("--contact-model", choices=CONTACT_MODELS, default="sharp",
                   help="sharp: Kelvin-Voigt with exact switches (the physics, default); smooth: softened switches "
                        "for gradients (docs/model.md section 3)")
    s.add_argument("--contact-onset", choices=CONTACT_ONSETS, default="crossing",
                   help="crossing: a foot reaching the ground within a step is in contact after the crossing "
                        "(default); step_start: only in steps that begin in penetration, MuJoCo's rule "
                        "(docs/model.md section 4)")
    s.add_argument("--float64", action="store_true", help="simulate in float64")


def _presets() -> tuple[str, ...]:
    from afcjax.paper import scenario

    return scenario.list_presets()


def _terrain_kind(value: str) -> str:
    """"flat", "preset" or "file" for a --terrain value; ParameterError when it is none of them."""
    import os

    if value == "flat":
        return "flat"
    if value in _presets():
        return "preset"
    if os.path.exists(value):
        return "file"  # terrain_file checks the extension and the content
    raise ParameterError(
        f"--terrain must be flat, a preset ({', '.join(_presets())}) or a terrain file (.toml/.json, "
        f"docs/terrain-files.md); got {value!r}: not a preset, and no such file exists"
    )


def _walk_terrain_and_policy(args):
    """(Terrain, policy, policy parameters) from the walk options; ParameterError on bad combinations."""
    from afcjax.control.afc import AFC
    from afcjax.control.policy import FixedGait
    from afcjax.control.presets import strategy_params
    from afcjax.control.strategy import PotholeStrategy
    from afcjax.paper import scenario
    from afcjax.physics.terrain import PAD, ground

    by_step = [(w, p) for kind, w, p in args.pothole if kind == "step"]
    by_x = [(a, b) for kind, a, b in args.pothole if kind == "x"]
    if by_step and by_x:
        raise ParameterError("--pothole: give every pothole as W@P or every one as START:WIDTH, not both")
    kind = _terrain_kind(args.terrain)
    if kind != "flat" and args.pothole:
        where = "its potholes are Table 7 or 9" if kind == "preset" else "the file lists its potholes"
        raise ParameterError(f"--pothole cannot be added to --terrain {args.terrain} ({where})")
    if args.strategy is not None and not (by_step or kind != "flat"):
        raise ParameterError("--strategy needs potholes given as W@P (span steps), a --terrain preset or a terrain file")
    step_on, velocity_on = STRATEGIES.get(args.strategy, (0.0, 0.0))
    if velocity_on and args.controller != "afc":
        raise ParameterError("--strategy velocity/both needs --controller afc (eq. 6 sets the AFC's u_fd)")
    placement = scenario.Placement(anchor=scenario.anchor_for(step_on))
    friction = 0.8 if args.friction is None else args.friction
    if kind == "file":  # the file's friction, else --friction's; both given is an error (terrain_file)
        from afcjax.paper import terrain_file

        given = {} if args.friction is None else {"friction": args.friction}
        terrain = terrain_file.load_scenario(args.terrain, placement=placement, **given).terrain
    elif kind == "preset":
        terrain = scenario.preset(args.terrain, damping_unit=args.damping_unit, placement=placement,
                                  friction=friction).terrain
    elif by_step:
        widths, steps = zip(*by_step)
        terrain = scenario.flat_with_potholes(steps, widths, stiffness=args.stiffness, damping=args.damping,
                                              placement=placement, friction=friction).terrain
    else:
        terrain = ground([-PAD], [args.stiffness], [args.damping], potholes=by_x, friction=friction)
    afc_policy, afc = afc_preset(args.preset, args.u_fd,
                                 **({} if args.relaxation is None else dict(relaxation=args.relaxation)))
    if args.afc_mode is not None:
        afc_policy = dataclasses.replace(afc_policy, mode=args.afc_mode)
    if args.strategy is not None:
        base = "afc" if args.controller == "afc" else "fixed"
        return terrain, PotholeStrategy(base, afc_policy), strategy_params(
            args.preset, afc, step_length_control=step_on, velocity_control=velocity_on)
    if args.controller == "afc":
        return terrain, afc_policy, afc
    return terrain, FixedGait(), ()


MAX_TIME_S = 3600.0  # s, the longest simulated time of one command-line walk


def _max_time(args) -> float:
    """--max-time, or 0.5 s per cycle + 2 s; ParameterError naming what to change when over ``MAX_TIME_S``."""
    if args.max_time is not None:
        if not 0 < args.max_time <= MAX_TIME_S:
            raise ParameterError(f"--max-time must be in (0, {MAX_TIME_S:g}] s; got {args.max_time}")
        return args.max_time
    implied = 0.5 * args.cycles + 2.0
    if implied > MAX_TIME_S:
        raise ParameterError(
            f"--cycles {args.cycles} implies a simulated time limit of 0.5 s per cycle + 2 s = {implied:g} s, above "
            f"the {MAX_TIME_S:g} s a walk may take: --cycles must be in [1, {int((MAX_TIME_S - 2.0) / 0.5)}]")
    return implied


def _check_potholes_reached(args, robot, gait) -> None:
    """Every --pothole must be one the walk steps over: W@P with P <= --cycles (step P is cycle P's); START:WIDTH
    ahead of the initial stance foot (x = 0) and before the walk's last nominal foothold (--cycles steps of the
    nominal step length), no wider than the longest step the legs reach."""
    from afcjax.control.afc import step_length
    from afcjax.paper.scenario import max_step_length

    for kind, a, b in args.pothole:
        if kind == "step" and b > args.cycles:
            raise ParameterError(f"--pothole {a:g}@{b:g}: span step {b:g} is never walked: --cycles {args.cycles} "
                                 f"walks steps 1-{args.cycles}; the span step must be in [2, {args.cycles}]")
    by_x = [(a, b) for kind, a, b in args.pothole if kind == "x"]
    if not by_x:
        return
    nominal = float(step_length(gait, afc_preset(args.preset, args.u_fd)[1]) if args.controller == "afc"
                    else gait.step_length)
    end, widest = args.cycles * nominal, max_step_length(robot, gait)
    for start, width in by_x:
        if not 0 < start < end:
            raise ParameterError(
                f"--pothole {start:g}:{width:g}: the walk starts with its feet at x = -{nominal:g} and 0 m and "
                f"--cycles {args.cycles} nominal steps of {nominal:g} m end at x = {end:g} m; the start must be in "
                f"(0, {end:g}) m")
        if width >= widest:
            raise ParameterError(
                f"--pothole {start:g}:{width:g}: no step can cross a pothole {width:g} m wide: the legs reach at "
                f"most {widest:.3f} m; the width must be in (0, {widest:.3f}) m")


def simulate_walk(args, trajectory: bool):
    """(WalkParams, WalkResult, SimConfig) of the walk the options describe, with a progress bar;
    ``trajectory``: keep (t, q, qd) every ``TRAJECTORY_SAMPLE_S``. ParameterError on bad options."""
    import contextlib

    from afcjax.io.progress import ChunkProgress
    from afcjax.physics.config import SimConfig, float64
    from afcjax.physics.params import GaitParams, RobotParams
    from afcjax.sim.batch import simulate
    from afcjax.sim.types import WalkParams

    if args.cycles < 1 or args.cycles > 10000:
        raise ParameterError(f"--cycles must be in [1, 10000]; got {args.cycles}")
    max_time = _max_time(args)
    with float64() if args.float64 else contextlib.nullcontext():
        cfg = SimConfig(dt=args.dt, contact_model=args.contact_model, contact_onset=args.contact_onset)
        terrain, policy, policy_params = _walk_terrain_and_policy(args)
        gait = GaitParams(
            step_length=args.step_length, final_com_x=args.final_com_x, com_height=args.com_height,
            clearance=args.clearance, initial_speed=args.initial_speed,
        )
        params = WalkParams(RobotParams(), terrain, gait, policy_params).validate()
        _check_potholes_reached(args, params.robot, gait)
        every = max(1, int(round(TRAJECTORY_SAMPLE_S / args.dt))) if trajectory else 0
        result = simulate(params, policy, cfg=cfg, max_cycles=args.cycles, max_time=max_time, trajectory_every=every,
                          progress=ChunkProgress("chunks of the walk"))
    return params, result, cfg


def _outcome(result) -> dict:
    code = int(result.status)
    return {
        "status": st.name(code),
        "message": st.message(code),
        "cycles": int(result.cycles),
        "fall_cycle": None if code == st.COMPLETED else int(result.cycles) + 1,
        "time_s": float(result.time),
        "max_penetration_m": float(result.max_penetration),
    }


def _outcome_line(summary: dict) -> str:
    fell = "" if summary["fall_cycle"] is None else f" in cycle {summary['fall_cycle']}"
    return (f"status: {summary['status']}{fell} ({summary['message']}), cycles completed: {summary['cycles']}, "
            f"time: {summary['time_s']:.3f} s, max penetration: {summary['max_penetration_m'] * 1e3:.2f} mm")


def _cmd_walk(args) -> int:
    if args.plot is not None and not args.plot.lower().endswith(".png"):  # "" is an error, not "no plot"
        raise ParameterError(f"--plot must name a .png file; got {args.plot!r}")
    if args.plot:
        check_writable("--plot", args.plot)
    if args.animate is not None:
        if not args.animate.lower().endswith((".gif", ".mp4")):
            raise ParameterError(f"--animate must name a .gif or .mp4 file; got {args.animate!r}")
        check_writable("--animate", args.animate)
    params, result, _ = simulate_walk(args, trajectory=bool(args.plot or args.animate))
    rows = cycle_rows(result, has_desired_speed=args.controller != "fixed")
    summary = _outcome(result)
    if args.json:  # the results first: a failing plot must not lose them
        print(json.dumps({"summary": summary, "units": CYCLE_UNITS, "cycles": rows}, indent=1), flush=True)
    else:
        print(cycle_table(rows))
        print(_outcome_line(summary), flush=True)
    if args.plot:
        from afcjax.io.plotting import plot_walk

        plot_walk(result, params, args.plot, title=_walk_title(args))
    if args.animate:
        from afcjax.io.animation import animate_walk

        frames = animate_walk(result, params, args.animate, title=_walk_title(args))
        print(f"wrote {args.animate}: {frames} frames at 25 frames/s (real time)", file=sys.stderr)
    return 0


def _cmd_export_mjcf(args) -> int:
    if not args.out.lower().endswith(".xml"):
        raise ParameterError(f"--out must name a .xml file; got {args.out!r}")
    every = round(args.key_every / TRAJECTORY_SAMPLE_S)
    if not 1 <= every <= 1000 or abs(every * TRAJECTORY_SAMPLE_S - args.key_every) > 1e-9:
        raise ParameterError(f"--key-every must be a multiple of {TRAJECTORY_SAMPLE_S} s in [0.01, 10]; "
                             f"got {args.key_every}")
    check_writable("--out", args.out)
    from afcjax.cli import stdout_to_stderr

    try:
        with stdout_to_stderr():  # MJX prints "Failed to import warp" on stdout
            from afcjax.mjx.export import write_walk_mjcf
    except ImportError as exc:
        raise ParameterError(f"export-mjcf needs MuJoCo ({exc}); pip install 'afcjax[mjx]'") from None
    params, result, cfg = simulate_walk(args, trajectory=True)
    keys = write_walk_mjcf(args.out, params, result, dt=cfg.dt, sample_every=every)
    print(_outcome_line(_outcome(result)))
    print(f"wrote {args.out}: the robot and ground for dt = {cfg.dt:g} s and {keys} keyframes, one per "
          f"{every * TRAJECTORY_SAMPLE_S:g} s of the walk; view it with\n"
          f"    python -m mujoco.viewer --mjcf={args.out}\n"
          "and step through the walk with the Simulation panel's Key slider and 'Load key' (MuJoCo run from a "
          "key falls: the gait controller is not in the file)")
    return 0


def _walk_title(args) -> str:
    """The settings of an ``afcjax walk`` for its figure's title."""
    flat = args.terrain == "flat"
    ground = f"k = {args.stiffness:g} N/m, c = {args.damping:g} N*s/m" if flat else f"terrain {args.terrain}"
    holes = ", ".join(f"{a:g} m @ step {b:g}" if kind == "step" else f"{b:g} m from x = {a:g} m"
                      for kind, a, b in args.pothole)
    ctrl = "fixed gait" if args.controller == "fixed" else f"AFC ({args.preset}) u_fd = {args.u_fd:g} m/s"
    if args.strategy:
        ctrl += f", strategy {args.strategy} ({args.preset})"
    holes = f", pothole {holes}" if holes else ""
    return f"{ground}{holes}; {ctrl}; L_S = {args.step_length:g} m, x_fc = {args.final_com_x:g} m; dt = {args.dt:g} s"
