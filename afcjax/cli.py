"""Command-line interface: ``afcjax <command> ...`` (``afcjax --help``).

Exit codes: 0 success, 2 bad input (nothing is written), 1 other failure, 130 interrupted (Ctrl-C). A failure
of the system (a full disk or another OSError, a worker process that died) and Ctrl-C end every command in one
line on stderr, not a traceback; files are written whole or not at all (``afcjax.io.files``), so none is left
half-written.
"""
from __future__ import annotations

import argparse
import contextlib
import os
import sys
from concurrent.futures.process import BrokenProcessPool
from typing import Sequence

from afcjax import walk_cli
from afcjax.control.afc import AFCParams
from afcjax.control.presets import AFC_PRESETS, POTHOLE_SPEEDS
from afcjax.io.terminal import os_error_text, say
from afcjax.sim.batch import use_cpu_cores
from afcjax.sweep import cli as sweep_cli
from afcjax.validation import ParameterError, check_writable

EXIT_BAD_INPUT = 2
EXIT_FAILED = 1


class _Parser(argparse.ArgumentParser):
    """ArgumentParser whose errors name the option and exit with code 2; options must be spelled out
    (no abbreviations: a typo such as ``--stiffnes`` is an error, not ``--stiffness``)."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("allow_abbrev", False)
        super().__init__(*args, **kwargs)

    def error(self, message: str):  # pragma: no cover - argparse calls sys.exit
        self.print_usage(sys.stderr)
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message}\n")


def _add_mjx_check(sub) -> None:
    p = sub.add_parser(
        "mjx-check",
        help="cross-check dynamics and contact against MuJoCo / MJX (needs afcjax[mjx])",
        description="Compare mass matrix, bias forces, contact forces, drop tests on the Table 3 x 4 grounds "
        "and an open-loop walking replay against MuJoCo and MJX; print each quantity, its error and tolerance.",
    )
    p.add_argument("--json", action="store_true", help="print JSON rows instead of a table")
    p.add_argument("--quick", action="store_true", help="the CI size: the same rows from fewer states, grounds and steps")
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
        help="reproduce a paper experiment (fig5, fig6, kappa, experiment) or check every claim (claims): data, "
        "figures, summary",
        description="Run one of the paper's pothole experiments in one batched call and write CSV data, PNG "
        "figures and a markdown summary into --out (docs/potholes.md describes the set-ups).",
    )
    p.add_argument("target", choices=("fig5", "fig6", "kappa", "experiment", "claims"),
                   help="fig5: widths 0.19-0.27 m x four strategy variants; fig6: Tables 5+6+7 and 5+8+9 with and "
                   "without the controller; kappa: the physical-experiment case (kappa = 0.32) on Table 2 materials; experiment: "
                   "that pothole on a mixed pavement of both materials, three runs, Figs. 8-10's quantities; claims: "
                   "all four for every preset at its own u_fd, and a table of the paper's claims against them "
                   "(docs/paper-claims.md; about 15 minutes on 2 cores)")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder (created)")
    p.add_argument("--u-fd", type=float, default=None, help="AFC nominal desired velocity (m/s), default the "
                   "preset's: " + ", ".join(f"{k} {v:g}" for k, v in POTHOLE_SPEEDS.items()))
    p.add_argument("--preset", choices=AFC_PRESETS, default=None,
                   help="the controller (afcjax.control.presets): robust (default; the robust AFC and strategy: lambda "
                   "held through special cycles, footholds realigned, over-the-foot floor on x_fc, slow-down to the "
                   "crossing speed, braking and eq. 6 bounded, no give-up), calibrated (the strategy as printed over "
                   "the AFC on the calibrated rod) or literal (the strategy as printed over the printed AFC); "
                   "docs/potholes.md section 2, docs/paper-claims.md. claims runs all three")
    p.add_argument("--cage", action="store_true",
                   help="experiment: the robot in the paper's 5.8 kg guide cage (horizontal inertia at the hip, no "
                   "weight; files experiment_cage*)")
    p.add_argument("--damping-unit", choices=("printed", "slip"), default="printed",
                   help="fig6: Tables 6 and 8 damping in 1e5 N*s/m as printed, or 1e3 (unit slip)")
    p.set_defaults(func=_cmd_reproduce)


def _cmd_reproduce(args) -> int:
    from afcjax.paper import reproduce

    if args.cage and args.target != "experiment":
        raise ParameterError(f"--cage is an option of reproduce experiment, not of reproduce {args.target}")
    if args.target == "claims":
        if args.preset is not None or args.u_fd is not None:
            raise ParameterError("reproduce claims runs every preset at its own u_fd: leave out --preset and --u-fd")
        from afcjax.paper import claims

        check_writable("--out", args.out, folder=True)
        table = claims.write_claims(args.out)
        with open(f"{args.out}/claims.md") as fh:
            print(fh.read())
        print(f"{int((table.verdict != 'no').sum())}/{len(table)} claim checks hold; files in {args.out}")
        return 0
    preset = args.preset or "robust"
    AFCParams(desired_speed=reproduce.pothole_speed(preset, args.u_fd)).validate()
    check_writable("--out", args.out, folder=True)
    chosen = dict(preset=preset, u_fd=args.u_fd)
    if args.target == "fig5":
        walks = reproduce.reproduce_fig5(args.out, **chosen)
    elif args.target == "fig6":
        walks = reproduce.reproduce_fig6(args.out, damping_unit=args.damping_unit, **chosen)
    elif args.target == "kappa":
        walks = reproduce.reproduce_kappa(args.out, **chosen)
    else:
        walks = reproduce.reproduce_experiment(args.out, cage=args.cage, **chosen)
    name = "experiment_cage" if args.target == "experiment" and args.cage else args.target
    with open(f"{args.out}/{name}.md") as fh:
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
    walk_cli.add_parsers(sub)  # walk, export-mjcf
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
        say(f"afcjax {args.command}: error: {exc}", stream=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        say(f"afcjax {args.command}: interrupted (Ctrl-C); every file it wrote is whole, the one it was writing "
            "is not left behind", stream=sys.stderr)
        return sweep_cli.EXIT_INTERRUPTED
    except BrokenProcessPool:
        say(f"afcjax {args.command}: error: a worker process died (killed, or out of memory?); nothing it was "
            "computing was written: run the same command again", stream=sys.stderr)
        return EXIT_FAILED
    except OSError as exc:
        say(f"afcjax {args.command}: error: {os_error_text(exc)}; the file being written is not left behind",
            stream=sys.stderr)
        return EXIT_FAILED


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
