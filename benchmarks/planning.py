"""How fast ``afcjax sweep`` plans: ``make_plan`` of the first N walks of a spec, timed, in walks/s.

    python benchmarks/planning.py [--walks N ...] [--spec SPEC] [--chunk-size C] [--jobs J]

Default: the Monte Carlo random terrains (sweeps/montecarlo-terrains.toml: one random ground per seed, the
strategy controller), 1e5 walks, chunks of 256 (the sweep's default for large specs). Planning is what the
sweep does before its first simulation: every walk built and validated, grouped and chunked; nothing is
simulated, so it runs on the CPU (JAX_PLATFORMS=cpu is set unless given). A progress line per planning span
(``PLAN_SPAN`` walks) on stderr; one result line per N on stdout (issue 39: 1e6 walks in <= 30 s on the 2-core
CPU). A warm-up plan of 100 walks first (JAX's first calls) is not timed.
"""
from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import time

os.environ.setdefault("JAX_PLATFORMS", "cpu")

import jax  # noqa: E402
import numpy as np  # noqa: E402

from afcjax.io.progress import Progress  # noqa: E402
from afcjax.sweep.plan import make_plan  # noqa: E402
from afcjax.sweep.run import precision  # noqa: E402
from afcjax.sweep.spec import load  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _revision() -> str:
    out = subprocess.run(["git", "-C", ROOT, "describe", "--always", "--dirty"], capture_output=True, text=True)
    return out.stdout.strip() or "unknown"


def _cpu() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            name = next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        name = platform.processor() or "unknown CPU"
    return f"{name}, {os.cpu_count()} cores"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--walks", type=int, nargs="+", default=[100_000], help="walks to plan, one run each")
    ap.add_argument("--spec", default=os.path.join(ROOT, "sweeps", "montecarlo-terrains.toml"))
    ap.add_argument("--chunk-size", type=int, default=256)
    ap.add_argument("--jobs", type=int, default=1, help="planning processes (make_plan's jobs)")
    args = ap.parse_args()
    spec = load(args.spec)
    print(f"# {os.path.relpath(args.spec, ROOT)} at {_revision()}; {_cpu()}; jax {jax.__version__}, numpy "
          f"{np.__version__}; chunk {args.chunk_size}, jobs {args.jobs}", flush=True)
    with precision(spec):
        make_plan(spec, args.chunk_size, 100)  # warm-up: JAX's first calls in the checks
        for n in args.walks:
            bar = Progress(min(n, spec.n_walks), label="walks planned", stream=sys.stderr)
            t0 = time.perf_counter()
            plan = make_plan(spec, args.chunk_size, n, args.jobs, progress=bar.update)
            seconds = time.perf_counter() - t0
            bar.close()
            print(f"{plan.n_walks} walks planned in {seconds:.2f} s: {plan.n_walks / seconds:,.0f} walks/s "
                  f"({len(plan.chunks)} chunks, {plan.n_groups} program(s))", flush=True)
            del plan


if __name__ == "__main__":
    main()
