"""What one reverse-mode gradient of a whole-walk loss costs against its forward pass (issue 15).

    python benchmarks/gradient_cost.py [--batch 64] [--cycles 10] [--float64] [--repeats 2] [--json OUT.json]

The loss is ``afcjax.tune.problems.GaitTuning``: the AFC on a batch of grounds from Tables 3 and 4
(smooth contact), speed-tracking error plus 0.01 x cost of transport, as a function of the eight knobs
of ``GAIT_AND_AFC``. Times are wall seconds of the compiled programs (compile excluded, best of
``--repeats``); memory is XLA's own account of each compiled program (``memory_analysis``: arguments,
outputs and the temporaries at their peak) and the process's peak resident set.
"""
from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import resource
import time

import jax
import jax.numpy as jnp

import afcjax
from afcjax.tune.problems import GaitTuning, table34_grounds
from throughput import best_seconds  # same folder: run as python benchmarks/gradient_cost.py


def _bytes(compiled) -> dict:
    m = compiled.memory_analysis()
    if m is None:
        return {}
    return {"argument_MiB": m.argument_size_in_bytes / 2**20, "output_MiB": m.output_size_in_bytes / 2**20,
            "temp_MiB": m.temp_size_in_bytes / 2**20}


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batch", type=int, default=64)
    parser.add_argument("--cycles", type=int, default=10)
    parser.add_argument("--float64", action="store_true")
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--json")
    args = parser.parse_args(argv)
    with afcjax.float64() if args.float64 else contextlib.nullcontext():
        k, c = table34_grounds(args.batch, seed=0)
        problem = GaitTuning(tuple(k), tuple(c), cycles=args.cycles)
        base = problem.base()
        z = jnp.asarray(problem.space.encode(base))
        forward = jax.jit(lambda zz, b: problem.loss(zz, b)[0])
        gradient = jax.jit(jax.value_and_grad(lambda zz, b: problem.loss(zz, b)[0]))
        rows = {}
        for name, fn in (("forward", forward), ("gradient", gradient)):
            t0 = time.perf_counter()
            compiled = fn.lower(z, base).compile()
            compile_s = time.perf_counter() - t0
            seconds = best_seconds(compiled, z, base, repeats=args.repeats)
            rows[name] = {"seconds": seconds, "compile_s": compile_s, **_bytes(compiled)}
            print(f"{name:9s} {seconds:8.2f} s  (compile {compile_s:.0f} s)  "
                  + "  ".join(f"{key} {val:.1f}" for key, val in _bytes(compiled).items()), flush=True)
    ratio = rows["gradient"]["seconds"] / rows["forward"]["seconds"]
    peak_rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**10
    print(f"gradient / forward = {ratio:.2f}; steps per evaluation {problem.steps_per_evaluation:.3g}; "
          f"process peak RSS {peak_rss:.0f} MiB; device {jax.devices()[0].device_kind}")
    result = {"batch": args.batch, "cycles": args.cycles, "precision": "float64" if args.float64 else "float32",
              "ratio": ratio, "peak_rss_MiB": peak_rss, "device": jax.devices()[0].device_kind,
              "machine": platform.processor() or platform.machine(), "cpus": os.cpu_count(), **rows}
    if args.json:
        with open(args.json, "a") as f:
            f.write(json.dumps(result) + "\n")
    return result


if __name__ == "__main__":
    main()
