"""Command-line interface: ``afcjax <command> ...`` (``afcjax --help``).

Exit codes: 0 success, 2 bad input (nothing is written), 1 other failure.
"""
from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys
from typing import Sequence

from afcjax.control.afc import AFCParams
from afcjax.control.strategy import VARIANTS
from afcjax.io.cycle_table import CYCLE_UNITS, cycle_rows, cycle_table
from afcjax.physics.config import CONTACT_MODELS, CONTACT_ONSETS
from afcjax.sim import status as st
from afcjax.sim.batch import use_cpu_cores
from afcjax.sweep import cli as sweep_cli
from afcjax.validation import ParameterError, check_writable

EXIT_BAD_INPUT = 2


class _Parser(argparse.ArgumentParser):
    """ArgumentParser whose errors name the option and exit with code 2; options must be spelled out
    (no abbreviations: a typo such as ``--stiffnes`` is an error, not ``--stiffness``)."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("allow_abbrev", False)
        super().__init__(*args, **kwargs)

    def error(self, message: str):  # pragma: no cover - argparse calls sys.exit
        self.print_usage(sys.stderr)
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message}\n")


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


# the Fig. 5 variants with option-style names (step-length)
STRATEGIES = {name.replace(" ", "-"): flags for name, flags in VARIANTS.items()}


def _add_walk(sub) -> None:
    p = sub.add_parser(
        "walk",
        help="simulate one walk and print a per-cycle table",
        description="Simulate one walk of the UABOT biped and print one row per walking cycle.",
        epilog=st.help_text(),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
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
    c.add_argument("--afc-mode", choices=("closed", "exact", "paper"), default="closed",
                   help="AFC eqs. 2-3: exact roots from closed forms (default), the same by Newton iterations, or "
                   "the paper's first-order steps")
    c.add_argument("--relaxation", type=float, default=float(AFCParams().relaxation),
                   help=f"AFC x_fc update relaxation alpha in (0, 1], default {float(AFCParams().relaxation):g}")
    c.add_argument("--strategy", choices=tuple(STRATEGIES), default=None,
                   help="pothole strategy over the controller: eq. 5 step length, eq. 6 desired velocity (AFC "
                   "only), both, or none (span steps only); needs potholes given as W@P or a --terrain preset")
    c.add_argument("--preset", choices=("improved", "paper"), default="improved",
                   help="with --strategy: the improved pothole controller (default) or the paper-faithful reading "
                   "(docs/potholes.md section 2); the walk keeps --step-length as the plan step L_Sd at every "
                   "u_fd (afcjax reproduce scales it with the improved preset)")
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
    s.add_argument("--dt", type=float, default=1e-4, help="time step (s), default 1e-4")
    s.add_argument("--contact-model", choices=CONTACT_MODELS, default="sharp",
                   help="sharp: Kelvin-Voigt with exact switches (the physics, default); smooth: softened switches "
                        "for gradients (docs/model.md section 3)")
    s.add_argument("--contact-onset", choices=CONTACT_ONSETS, default="crossing",
                   help="crossing: a foot reaching the ground within a step is in contact after the crossing "
                        "(default); step_start: only in steps that begin in penetration, MuJoCo's rule "
                        "(docs/model.md section 4)")
    s.add_argument("--float64", action="store_true", help="simulate in float64")
    o = p.add_argument_group("output")
    o.add_argument("--json", action="store_true", help="print JSON instead of a table")
    o.add_argument("--plot", metavar="FILE.png", help="write CoM velocity per cycle and stick figures")
    o.add_argument("--animate", metavar="FILE.gif|FILE.mp4", help="write an animation of the walk (MP4 needs ffmpeg)")
    p.set_defaults(func=_cmd_walk)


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
    from afcjax.control.strategy import PotholeStrategy, preset_params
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
    afc = AFCParams(desired_speed=args.u_fd, relaxation=args.relaxation)
    if args.strategy is not None:
        base = "afc" if args.controller == "afc" else "fixed"
        return terrain, PotholeStrategy(base, AFC(mode=args.afc_mode)), preset_params(
            args.preset, afc, step_length_control=step_on, velocity_control=velocity_on)
    if args.controller == "afc":
        return terrain, AFC(mode=args.afc_mode), afc
    return terrain, FixedGait(), ()


def _cmd_walk(args) -> int:
    import contextlib

    from afcjax.physics.config import SimConfig, float64
    from afcjax.physics.params import GaitParams, RobotParams
    from afcjax.io.progress import ChunkProgress
    from afcjax.sim.batch import simulate
    from afcjax.sim.types import WalkParams

    if args.cycles < 1 or args.cycles > 10000:
        raise ParameterError(f"--cycles must be in [1, 10000]; got {args.cycles}")
    if args.plot and not args.plot.lower().endswith(".png"):
        raise ParameterError(f"--plot must name a .png file; got {args.plot!r}")
    if args.plot:
        check_writable("--plot", args.plot)
    if args.animate:
        if not args.animate.lower().endswith((".gif", ".mp4")):
            raise ParameterError(f"--animate must name a .gif or .mp4 file; got {args.animate!r}")
        check_writable("--animate", args.animate)
    max_time = args.max_time if args.max_time is not None else 0.5 * args.cycles + 2.0
    if not 0 < max_time <= 3600:
        raise ParameterError(f"--max-time must be in (0, 3600] s; got {max_time}")
    ctx = float64() if args.float64 else contextlib.nullcontext()
    with ctx:
        cfg = SimConfig(dt=args.dt, contact_model=args.contact_model, contact_onset=args.contact_onset)
        terrain, policy, policy_params = _walk_terrain_and_policy(args)
        gait = GaitParams(
            step_length=args.step_length, final_com_x=args.final_com_x, com_height=args.com_height,
            clearance=args.clearance, initial_speed=args.initial_speed,
        )
        params = WalkParams(RobotParams(), terrain, gait, policy_params).validate()
        every = max(1, int(round(0.01 / args.dt))) if args.plot or args.animate else 0
        result = simulate(params, policy, cfg=cfg, max_cycles=args.cycles, max_time=max_time, trajectory_every=every,
                          progress=ChunkProgress("chunks of the walk"))
        rows = cycle_rows(result, has_desired_speed=args.controller != "fixed")
        code = int(result.status)
        summary = {
            "status": st.name(code),
            "message": st.message(code),
            "cycles": int(result.cycles),
            "fall_cycle": None if code == st.COMPLETED else int(result.cycles) + 1,
            "time_s": float(result.time),
            "max_penetration_m": float(result.max_penetration),
        }
        if args.json:  # the results first: a failing plot must not lose them
            print(json.dumps({"summary": summary, "units": CYCLE_UNITS, "cycles": rows}, indent=1), flush=True)
        else:
            print(cycle_table(rows))
            fell = "" if summary["fall_cycle"] is None else f" in cycle {summary['fall_cycle']}"
            print(f"status: {summary['status']}{fell} ({summary['message']}), cycles completed: {summary['cycles']}, "
                  f"time: {summary['time_s']:.3f} s, max penetration: {summary['max_penetration_m'] * 1e3:.2f} mm",
                  flush=True)
        if args.plot:
            from afcjax.io.plotting import plot_walk

            plot_walk(result, params, args.plot, title=_walk_title(args))
        if args.animate:
            from afcjax.io.animation import animate_walk

            frames = animate_walk(result, params, args.animate, title=_walk_title(args))
            print(f"wrote {args.animate}: {frames} frames at 25 frames/s (real time)", file=sys.stderr)
    return 0


def _walk_title(args) -> str:
    """The settings of an ``afcjax walk`` for its figure's title."""
    flat = args.terrain == "flat"
    ground = f"k = {args.stiffness:g} N/m, c = {args.damping:g} N*s/m" if flat else f"terrain {args.terrain}"
    holes = ", ".join(f"{a:g} m @ step {b:g}" if kind == "step" else f"{b:g} m from x = {a:g} m"
                      for kind, a, b in args.pothole)
    ctrl = "fixed gait" if args.controller == "fixed" else f"AFC u_fd = {args.u_fd:g} m/s"
    if args.strategy:
        ctrl += f", strategy {args.strategy} ({args.preset})"
    holes = f", pothole {holes}" if holes else ""
    return f"{ground}{holes}; {ctrl}; L_S = {args.step_length:g} m, x_fc = {args.final_com_x:g} m; dt = {args.dt:g} s"


def _add_mjx_check(sub) -> None:
    p = sub.add_parser(
        "mjx-check",
        help="cross-check dynamics and contact against MuJoCo / MJX (needs afcjax[mjx])",
        description="Compare mass matrix, bias forces, contact forces, drop tests on the Table 3 x 4 grounds "
        "and an open-loop walking replay against MuJoCo and MJX; print each quantity, its error and tolerance.",
    )
    p.add_argument("--json", action="store_true", help="print JSON rows instead of a table")
    p.add_argument("--quick", action="store_true", help="the small CI version (fewer states and grounds)")
    p.set_defaults(func=_cmd_mjx_check)


@contextlib.contextmanager
def stdout_to_stderr():
    """Send everything written to stdout inside the block, by Python or by C code on file descriptor 1, to
    stderr: machine-readable output stays clean whatever a dependency prints (MJX's "Failed to import warp")."""
    sys.stdout.flush()
    saved = os.dup(1)
    os.dup2(2, 1)
    try:
        with contextlib.redirect_stdout(sys.stderr):
            yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)


def _cmd_mjx_check(args) -> int:
    with stdout_to_stderr():
        try:
            from afcjax import mjx as mjx_checks
        except ImportError as exc:
            print(f"afcjax mjx-check: MuJoCo is not installed ({exc}); pip install 'afcjax[mjx]'", file=sys.stderr)
            return 1
        rows = mjx_checks.run_checks(quick=args.quick)
    print(mjx_checks.format_json(rows) if args.json else mjx_checks.format_table(rows))
    return 0 if all(r["passed"] for r in rows) else 1


def _add_reproduce(sub) -> None:
    p = sub.add_parser(
        "reproduce",
        help="reproduce a paper experiment (fig5, fig6, kappa, experiment): data, figures, summary",
        description="Run one of the paper's pothole experiments in one batched call and write CSV data, PNG "
        "figures and a markdown summary into --out (docs/potholes.md describes the set-ups).",
    )
    p.add_argument("target", choices=("fig5", "fig6", "kappa", "experiment"),
                   help="fig5: widths 0.19-0.27 m x four strategy variants; fig6: Tables 5+6+7 and 5+8+9 with and "
                   "without the controller; kappa: the physical-experiment case (kappa = 0.32) on Table 2 materials; experiment: "
                   "that pothole on a mixed pavement of both materials, three runs, Figs. 8-10's quantities")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder (created)")
    p.add_argument("--u-fd", type=float, default=None, help="AFC nominal desired velocity (m/s), default 0.45")
    p.add_argument("--preset", choices=("improved", "paper"), default="improved",
                   help="pothole controller: improved (default; lambda held through special cycles, footholds "
                   "realigned, over-the-foot floor on x_fc, slow-down to the crossing speed, braking and eq. 6 "
                   "bounded, no give-up) or paper (the paper-faithful reading); docs/potholes.md section 2")
    p.add_argument("--damping-unit", choices=("printed", "slip"), default="printed",
                   help="fig6: Tables 6 and 8 damping in 1e5 N*s/m as printed, or 1e3 (unit slip)")
    p.set_defaults(func=_cmd_reproduce)


def _cmd_reproduce(args) -> int:
    from afcjax.paper import reproduce

    afc = reproduce.POTHOLE_AFC if args.u_fd is None else AFCParams(desired_speed=args.u_fd)
    afc.validate()
    check_writable("--out", args.out, folder=True)
    if args.target == "fig5":
        walks = reproduce.reproduce_fig5(args.out, afc=afc, preset=args.preset)
    elif args.target == "fig6":
        walks = reproduce.reproduce_fig6(args.out, afc=afc, damping_unit=args.damping_unit, preset=args.preset)
    elif args.target == "kappa":
        walks = reproduce.reproduce_kappa(args.out, afc=afc, preset=args.preset)
    else:
        walks = reproduce.reproduce_experiment(args.out, afc=afc, preset=args.preset)
    with open(f"{args.out}/{args.target}.md") as fh:
        print(fh.read())
    print(f"{int(walks.completed.sum())}/{len(walks)} walks completed; files in {args.out}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="afcjax",
        description="afcjax: differentiable batch simulator of the UABOT planar biped on compliant, "
        "discontinuous ground.",
    )
    parser.add_argument("--cpu-devices", type=int, default=None, metavar="N", help="split the CPU into N XLA devices "
                        "so that batches use N cores (default: every core; 1 = one, as plain JAX). No effect on a GPU")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    _add_walk(sub)
    _add_mjx_check(sub)
    _add_reproduce(sub)
    sweep_cli.add_parsers(sub)  # sweep, map
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        use_cpu_cores(args.cpu_devices)
        return args.func(args)
    except ParameterError as exc:
        print(f"afcjax {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
