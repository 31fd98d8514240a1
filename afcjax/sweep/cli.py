"""``afcjax sweep`` and ``afcjax map``: argument definitions and handlers (registered by ``afcjax.cli``).

Spec and input errors raise ``ParameterError`` before any work; ``afcjax.cli``
turns them into exit code 2. A sweep stopped while it runs (a full disk or
another OSError, Ctrl-C, a planning process that died, a Ray task that failed)
ends in one line on stderr that names what happened, what the folder keeps and
the command that continues it (``_run_reported``): exit code 1, or 130 for Ctrl-C.
"""
from __future__ import annotations

import argparse
import os
import shlex
import sys
from concurrent.futures.process import BrokenProcessPool
from typing import Any, Callable

from afcjax.io.terminal import os_error_text, say
from afcjax.sim import status
from afcjax.validation import ParameterError, check_writable

EXIT_STOPPED = 1  # the sweep stopped on a failure of the system (its records so far kept)
EXIT_INTERRUPTED = 130  # Ctrl-C, as shells report a process ended by SIGINT (128 + 2)


def add_parsers(sub) -> None:
    """Add the ``sweep`` and ``map`` subcommands to an argparse subparsers object."""
    p = sub.add_parser(
        "sweep",
        help="run a TOML sweep spec (grids, Monte Carlo) into a Parquet dataset",
        description="Run every walk of a sweep spec (sweeps/*.toml, docs/sweeps.md) in fixed-size jitted "
        "chunks and write one Parquet row per walk under OUT/results plus OUT/manifest.json.",
        epilog=status.help_text(),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("spec", metavar="SPEC.toml", nargs="?", help="sweep spec file")
    p.add_argument("--out", metavar="DIR", help="output folder (manifest.json, results/): a path or a filesystem "
                   "URI (s3://, gs://, hdfs://, an fsspec one; docs/scale-out.md); required with SPEC")
    p.add_argument("--resume", action="store_true", help="continue an interrupted sweep in DIR (same spec)")
    p.add_argument("--verify", metavar="DIR", default=None,
                   help="check a sweep folder instead of running one: manifest, every chunk's SHA-256, duplicate "
                   "rows, stray files; exit status 0 = intact, 1 = damaged (no SPEC)")
    p.add_argument("--repair", action="store_true",
                   help="with --verify: delete chunk files the manifest does not list, then recompute missing or "
                   "damaged chunks and finish the sweep from the spec stored in its manifest")
    p.add_argument("--chunk-size", type=int, default=None, metavar="N",
                   help="walks per compiled call (default: the walks in equal chunks of at most 256)")
    p.add_argument("--max-walks", type=int, default=None, metavar="N", help="run only the first N walks")
    p.add_argument("--jobs", type=int, default=1, metavar="N",
                   help="processes that build the walks before the run (default 1; planning works on arrays, "
                   "1e6 random terrains in about 10 s, so more help only builders without a column form that "
                   "take milliseconds a terrain, such as terrain files)")
    p.add_argument("--step-progress", action="store_true",
                   help="also show the blocks of steps done inside the running chunk (the walk then carries host "
                   "callbacks: about 25 %% slower on 2 CPU cores; the rows do not change)")
    r = p.add_argument_group("engine (docs/scale-out.md)")
    r.add_argument("--engine", choices=("local", "ray"), default="local",
                   help="where the chunks run: local (this process, its devices; default) or ray (one Ray task per "
                   "chunk; pip install 'afcjax[ray]'); this process writes every result either way")
    r.add_argument("--address", default=None, metavar="ADDR",
                   help="with --engine ray: the Ray cluster to use (host:port of its head, or auto: the one started "
                   "on this machine or RAY_ADDRESS); default: a Ray instance on this machine for this run")
    r.add_argument("--cpus-per-task", type=int, default=None, metavar="N",
                   help="with --engine ray: CPUs per task, split into N XLA CPU devices in the worker (default 1; "
                   "rows equal `afcjax --cpu-devices N sweep`)")
    r.add_argument("--gpus-per-task", type=int, default=None, metavar="N",
                   help="with --engine ray: GPUs per task, the task's JAX devices (default 0: CPU only)")
    p.set_defaults(func=_cmd_sweep)

    m = sub.add_parser(
        "map",
        help="stability maps (heatmaps per cell) and a summary table from a sweep folder",
        description="Aggregate a sweep's rows over two axes (and an optional facet) into a heatmap PNG "
        "with annotated cells and a summary table (Markdown on stdout, CSV next to the PNG).",
        epilog=_alias_help(),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    m.add_argument("dir", metavar="DIR", help="sweep output folder")
    m.add_argument("--x", required=True, help="column on the x axis (a path, or an alias such as k, c, x_fc)")
    m.add_argument("--y", required=True, help="column on the y axis")
    m.add_argument("--facet", default=None, help="one panel per value of this column (e.g. strategy)")
    m.add_argument("--metric", default="success",
                   help="'success' (probability with Wilson interval) or a numeric column (mean), default success")
    m.add_argument("--bins", type=int, default=6, help="bins per continuous axis (random draws), default 6")
    m.add_argument("--ci", action="store_true", help="annotate cells with the 95%% Wilson interval")
    m.add_argument("--out", required=True, metavar="FILE.png", help="figure to write")
    m.add_argument("--table", default=None, metavar="FILE.csv|FILE.md",
                   help="summary table file (default: FILE.csv next to the PNG)")
    m.set_defaults(func=_cmd_map)


def _alias_help() -> str:
    """The short names --x / --y / --facet / --metric accept, for ``map --help``."""
    from afcjax.sweep.map_aliases import ALIASES

    lines = ["axis aliases (the first of the columns that the sweep has):"]
    lines += [f"  {alias:<10} {', '.join(columns)}" for alias, columns in ALIASES.items()]
    return "\n".join(lines)


def _engine(args):
    """The engine the options ask for; ``ParameterError`` for options of another engine, out-of-range values or
    Ray not installed."""
    from afcjax.sweep import run as sweep_run

    ray_options = {"--address": args.address, "--cpus-per-task": args.cpus_per_task,
                   "--gpus-per-task": args.gpus_per_task}
    if args.engine != "ray":
        given = [name for name, value in ray_options.items() if value is not None]
        if given:
            raise ParameterError(f"{given[0]} goes with --engine ray")
        return sweep_run.LocalEngine(step_progress=args.step_progress)
    if args.step_progress:
        raise ParameterError("--step-progress goes with --engine local (a Ray task reports when its chunk is done)")
    if args.verify is not None and not args.repair:
        raise ParameterError("--engine ray goes with a run: SPEC --out DIR, or --verify DIR --repair")
    if args.address is not None and not args.address.strip():
        raise ParameterError("--address must name a Ray cluster (host:port or auto); got an empty string")
    try:
        from afcjax.sweep.ray_engine import RayEngine
    except ImportError as exc:
        raise ParameterError(f"--engine ray needs Ray, which cannot be imported here ({exc}); install it with "
                             "pip install 'afcjax[ray]'") from None
    return RayEngine(args.address, 1 if args.cpus_per_task is None else args.cpus_per_task,
                     0 if args.gpus_per_task is None else args.gpus_per_task)


def _cmd_sweep(args) -> int:
    from afcjax.sweep import run as sweep_run
    from afcjax.sweep import spec as sweep_spec
    from afcjax.sweep.folder import folder

    if args.verify is not None:
        if args.spec is not None or args.out is not None or args.resume:
            raise ParameterError("--verify DIR checks an existing sweep: give no SPEC, --out or --resume")
        for option, value in (("--chunk-size", args.chunk_size), ("--max-walks", args.max_walks)):
            if value is not None:
                raise ParameterError(f"{option} goes with a run (SPEC --out DIR): --verify --repair keeps the "
                                     f"sweep's own (its manifest's metadata)")
        return _verify(args.verify, args.repair, args.jobs, _engine(args))
    if args.repair:
        raise ParameterError("--repair goes with --verify DIR")
    if args.spec is None or args.out is None:
        raise ParameterError("a sweep needs SPEC.toml and --out DIR (or --verify DIR to check one)")
    if not args.out.strip():
        raise ParameterError("--out must name a folder; got an empty name")
    if args.chunk_size is not None and args.chunk_size < 1:
        raise ParameterError(f"--chunk-size must be >= 1; got {args.chunk_size}")
    if args.max_walks is not None and args.max_walks < 1:
        raise ParameterError(f"--max-walks must be >= 1; got {args.max_walks}")
    if args.jobs < 1:
        raise ParameterError(f"--jobs must be >= 1; got {args.jobs}")
    engine = _engine(args)
    out = folder(args.out)  # a URI's filesystem is opened here: an unknown scheme is an error before any work
    if out.local:
        check_writable("--out", out.root, folder=True)
    spec = sweep_spec.load(args.spec)
    manifest = _run_reported(args.out, f"afcjax sweep {shlex.quote(args.spec)} --out {shlex.quote(args.out)} --resume",
                             lambda: sweep_run.run_sweep(spec, args.out, chunk_size=args.chunk_size,
                                                         max_walks=args.max_walks, resume=args.resume,
                                                         jobs=args.jobs, engine=engine))
    if isinstance(manifest, int):
        return manifest
    meta, session = manifest["metadata"], manifest["sessions"][-1]
    if session["chunks_todo"] == 0:
        say(f"{spec.name}: already complete, {meta['n_walks']} walks in {meta['n_chunks']} chunks; results in "
              f"{out.where('results')}")
        return 0
    say(
        f"{spec.name}: {meta['n_walks']} walks in {meta['n_chunks']} chunks of {meta['chunk_size']} "
        f"({meta['n_programs']} program(s)) {_where(session)}; "
        f"this session {session['wall_s']:.1f} s, {session['walks_per_s']:.2f} walks/s; "
        f"results in {out.where('results')}"
    )
    return 0


def _run_reported(out_dir: str, again: str, run: Callable[[], dict[str, Any]]) -> dict[str, Any] | int:
    """``run()`` (a sweep into ``out_dir``): its manifest, or, if it stops on a failure of the system or Ctrl-C,
    the exit code after one line on stderr that names what happened, what ``out_dir`` keeps and ``again``,
    the command that continues it. The sweep leaves no temporary, and its manifest lists only whole chunks."""
    from afcjax.sweep.run import TaskFailed

    try:
        return run()
    except KeyboardInterrupt:
        what, code = "interrupted (Ctrl-C)", EXIT_INTERRUPTED
    except BrokenProcessPool:
        what, code = "a planning process (--jobs) died (killed, or out of memory?)", EXIT_STOPPED
    except TaskFailed as exc:
        what, code = str(exc), EXIT_STOPPED
    except OSError as exc:
        what, code = os_error_text(exc), EXIT_STOPPED
    say(f"afcjax sweep: error: {what}; {_kept(out_dir, again)}", stream=sys.stderr)
    return code


def _kept(out_dir: str, again: str) -> str:
    """What a stopped sweep left in ``out_dir`` and how to continue it."""
    from afcjax.sweep import store
    from afcjax.sweep.folder import folder

    try:
        manifest = store.read_manifest(out_dir) if folder(out_dir).exists() else None
    except (OSError, ParameterError):
        manifest = None
    if manifest is None:
        return "no chunk was recorded and nothing is kept: run the same command again"
    return (f"{len(manifest['completed'])} of {manifest['metadata']['n_chunks']} chunk(s) are recorded in "
            f"{folder(out_dir).where(store.MANIFEST)!r} and kept: `{again}` continues")


def _where(session: dict) -> str:
    """Where a session's chunks ran, for the summary line."""
    engine = session["engine"]
    if engine["name"] == "ray":
        return (f"on Ray: {len(engine['workers'])} worker process(es), {engine['cpus_per_task']} CPU(s) and "
                f"{engine['gpus_per_task']} GPU(s) per task")
    return f"on {session['device']['count']} {session['device']['platform']} device(s)"


def _verify(out_dir: str, repair: bool, jobs: int, engine) -> int:
    """``afcjax sweep --verify DIR [--repair]``: print the folder's health; 0 if intact (after the repair)."""
    from afcjax.sweep import run as sweep_run
    from afcjax.sweep import spec as sweep_spec
    from afcjax.sweep import store
    from afcjax.sweep.folder import folder

    if not folder(out_dir).exists():
        raise ParameterError(f"--verify: {out_dir!r} is not a folder")
    health = store.verify(out_dir)
    say(*health.lines())
    if not repair:
        return 0 if health.intact else 1
    if health.manifest != "ok":
        raise ParameterError(f"cannot repair {out_dir!r} without a readable manifest.json: rerun its spec into a new "
                             "--out")
    manifest = store.read_manifest(out_dir)
    if "spec_folder" not in manifest:  # written with sorted keys, which can reorder a group's axes (walk order)
        raise ParameterError(f"{out_dir!r} was written before --repair existed and its stored spec may list axes "
                             "out of order; repair it with `afcjax sweep SPEC --out DIR --resume`")
    if not health.spec_intact:
        raise ParameterError(f"cannot repair {out_dir!r}: the spec its manifest stores is not the one its spec_hash "
                             "was computed from (edited since the sweep ran?); rerun the spec into a new --out")
    if health.files_changed:
        raise ParameterError(f"cannot repair {out_dir!r}: the file {health.files_changed[0]!r} that its spec names "
                             "changed since the sweep began, so recomputed chunks would run on other ground: restore "
                             "it, or rerun the spec into a new --out")
    others = [name for name in health.strays if not store.is_chunk_name(name)]
    if others:
        raise ParameterError(f"cannot repair {out_dir!r}: results/ holds {len(others)} file(s) that no sweep wrote "
                             f"({store.describe_files(others)}), which pyarrow.parquet.read_table would read as rows; "
                             "move them away and repair again")
    spec = sweep_spec.parse(manifest["spec"], folder=manifest["spec_folder"])
    removed = store.remove_chunk_copies(out_dir)
    if removed:
        say(f"deleted {len(removed)} chunk file(s) the manifest does not list")
    if health.damaged or not health.complete:
        stopped = _run_reported(out_dir, f"afcjax sweep --verify {shlex.quote(out_dir)} --repair",
                                lambda: sweep_run.run_sweep(spec, out_dir, resume=True, jobs=jobs, engine=engine))
        if isinstance(stopped, int):
            return stopped
    health = store.verify(out_dir)
    say("after the repair:", *health.lines())
    return 0 if health.intact else 1


def _cmd_map(args) -> int:
    from afcjax.sweep import maps

    if not args.out.lower().endswith(".png"):
        raise ParameterError(f"--out must name a .png file; got {args.out!r}")
    if args.bins < 1:
        raise ParameterError(f"--bins must be >= 1; got {args.bins}")
    table_path = args.table or os.path.splitext(args.out)[0] + ".csv"
    if not table_path.lower().endswith((".csv", ".md")):
        raise ParameterError(f"--table must name a .csv or .md file; got {table_path!r}")
    check_writable("--out", args.out)
    check_writable("--table", table_path)
    summary = maps.stability_map(
        args.dir, x=args.x, y=args.y, facet=args.facet, metric=args.metric, bins=args.bins,
        out=args.out, annotate_ci=args.ci,
    )
    maps.write_table(summary, table_path)
    say(*maps.markdown(summary).split("\n"))
    say(f"map: {args.out}; table: {table_path}")
    return 0
