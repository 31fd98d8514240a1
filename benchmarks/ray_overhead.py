"""What Ray costs a sweep on one machine: ``afcjax sweep`` with the local engine against ``--engine ray``.

    python benchmarks/ray_overhead.py SPEC [--max-walks 128] [--chunk-size C] [--repeats 2] [--cpus N]
        [--niceness 15 0] [--json OUT.jsonl]

Each configuration runs the same walks into a fresh folder, in a subprocess, all sharing one persistent
compilation cache that a first, untimed local run fills; the configurations alternate, ``--repeats`` times:

- ``local``: ``afcjax sweep SPEC --out D`` (every core an XLA CPU device);
- ``ray, niceness N``: ``afcjax sweep SPEC --out D --engine ray --cpus-per-task CPUS`` on the local Ray
  instance the sweep starts, its raylet started with ``RAY_worker_niceness=N``. Ray starts worker
  processes at niceness 15 unless told otherwise (its ``worker_niceness`` setting); the sweep's
  ``RayEngine`` starts its own local instance at 0, so 15 is set here explicitly to measure Ray's default,
  which a cluster started by ``ray start`` keeps.

Prints each run's walks/s as the sweep reports it (its session: from after ``ray.init`` and before
planning to the last chunk written, so Ray's start is not in it) and the process's wall time (which has
it). Needs ``afcjax[ray]``.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import re
import subprocess
import sys
import tempfile
import time


def _sweep(spec: str, out: str, args, env: dict, extra=()) -> dict:
    chunk = ("--chunk-size", str(args.chunk_size)) if args.chunk_size else ()  # else the sweep's default
    cmd = [sys.executable, "-m", "afcjax.cli", "sweep", spec, "--out", out, *chunk, "--max-walks", str(args.max_walks),
           *extra]
    t0 = time.perf_counter()
    done = subprocess.run(cmd, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if done.returncode:
        raise SystemExit(f"{' '.join(cmd)} failed ({done.returncode}):\n{done.stderr[-3000:]}")
    rate = re.search(r"this session ([\d.]+) s, ([\d.]+) walks/s", done.stdout)
    return {"session_s": float(rate.group(1)), "walks_per_s": float(rate.group(2)), "process_s": wall}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("spec")
    ap.add_argument("--max-walks", type=int, default=128)
    ap.add_argument("--chunk-size", type=int, default=None, help="walks per chunk (default: the sweep's own)")
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--cpus", type=int, default=os.cpu_count(), help="CPUs of the one Ray task (default: all)")
    ap.add_argument("--niceness", type=int, nargs="+", default=[15, 0], help="Ray worker niceness values to run")
    ap.add_argument("--json", default=None, help="append one JSON line per run")
    args = ap.parse_args()
    root = tempfile.mkdtemp(prefix="ray-overhead-")
    env = dict(os.environ, JAX_COMPILATION_CACHE_DIR=os.path.join(root, "jax-cache"),
               JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS="0")
    configs = [("local", env, ())] + [
        (f"ray, niceness {n}", dict(env, RAY_worker_niceness=str(n)),
         ("--engine", "ray", "--cpus-per-task", str(args.cpus))) for n in args.niceness]
    print(f"# {platform.processor() or platform.machine()}, {os.cpu_count()} cores; {args.max_walks} walks of "
          f"{args.spec} in chunks of {args.chunk_size or 'the default size'}; warming the cache ...", flush=True)
    _sweep(args.spec, os.path.join(root, "warm"), args, env)
    print("| run | configuration | walks/s | sweep session (s) | process (s) |\n| --- | --- | ---: | ---: | ---: |")
    for repeat in range(args.repeats):
        for i, (name, run_env, extra) in enumerate(configs):
            row = _sweep(args.spec, os.path.join(root, f"run-{repeat}-{i}"), args, run_env, extra)
            print(f"| {repeat + 1} | {name} | {row['walks_per_s']:.2f} | {row['session_s']:.1f} | "
                  f"{row['process_s']:.1f} |", flush=True)
            if args.json:
                with open(args.json, "a") as f:
                    f.write(json.dumps({"repeat": repeat, "config": name, **row, "cores": os.cpu_count(),
                                        "spec": args.spec, "walks": args.max_walks,
                                        "chunk_size": args.chunk_size}) + "\n")


if __name__ == "__main__":
    main()
