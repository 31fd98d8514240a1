"""The fused kernels (``afcjax.fused``) compiled for the device, against the reference step and walks.

    python benchmarks/prototypes/fused_on_gpu.py [--n 1000] [--steps 1 10 100] [--skip-physics] [--skip-walks]
                                                 [--bits 32 64] [--walks 36] [--cycles 14] [--json OUT.json]

tests/test_fused.py checks the kernels interpreted on the CPU and their lowering to Triton; this compiles
and runs them (Triton on a GPU):
- the physics step on ``tests/test_unroll.py``'s 1,000 random states, both contact models, float32 and
  float64: the largest difference from ``jax.vmap`` of the step in a ``fori_loop`` relative to each
  quantity's scale, after each number of steps;
- Fig. 5's batch (literal and robust presets, every variant and width, 14 cycles; one batch per preset) walked with
  ``RunConfig.fused_kernels`` and without, float32 and float64: statuses and cycles that differ, and the
  largest difference of the final state (benchmarks/RESULTS.md, the fused path checked on the CPU); ``--walks`` and ``--cycles``
  take the first walks of the batch and fewer cycles (a quick check).
Off the GPU the kernels are interpreted (slow, but the same check). Exits with status 1 if a walk's status
or cycle count differs; ``--json`` appends one line per check (benchmarks/device_gpu.sh).
"""
import argparse
import json
import os
import sys
import time
import types

import jax
import numpy as np

try:  # the tests' helpers import pytest; the GPU image may not have it
    __import__("pytest")
except ImportError:
    _identity = lambda *a, **k: (lambda f: f)
    sys.modules["pytest"] = types.SimpleNamespace(mark=types.SimpleNamespace(parametrize=_identity))
sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "tests"))
from test_fused import _loop, _physics  # noqa: E402

from afcjax.fused import fused_scan  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=1000)
    ap.add_argument("--steps", type=int, nargs="+", default=[1, 10, 100])
    ap.add_argument("--skip-physics", action="store_true", help="only the walks")
    ap.add_argument("--skip-walks", action="store_true", help="only the physics")
    ap.add_argument("--bits", type=int, nargs="+", choices=(32, 64), default=[32, 64], help="float precisions")
    ap.add_argument("--walks", type=int, default=None, help="the first N of each preset's 36 Fig. 5 walks (default: all)")
    ap.add_argument("--cycles", type=int, default=14, help="gait cycles per walk")
    ap.add_argument("--json", help="append each check's result to this JSON-lines file")
    args = ap.parse_args()
    device = jax.devices()[0]
    print(f"# {device} jax {jax.__version__}", flush=True)

    def record(row: dict) -> None:
        if args.json:
            with open(args.json, "a") as fh:
                fh.write(json.dumps({"device": str(device), "jax": jax.__version__, **row}) + "\n")

    for x64 in ([] if args.skip_physics else [b == 64 for b in args.bits]):
        jax.config.update("jax_enable_x64", x64)
        for smooth in (False, True):
            step, params, carry = _physics(args.n, smooth)
            for n_steps in args.steps:
                got = jax.jit(lambda p, c: fused_scan(step, p, c, n_steps))(params, carry)
                ref = _loop(step, n_steps)(params, carry)
                errs = [float(np.max(np.abs(np.asarray(b) - np.asarray(a))) / np.max(np.abs(np.asarray(a))))
                        for a, b in zip(ref, got)]
                print(f"float{64 if x64 else 32} {'smooth' if smooth else 'sharp'} steps={n_steps}: "
                      f"max |fused - ref| / scale: q {errs[0]:.2e}, qd {errs[1]:.2e}", flush=True)
                record({"check": "physics", "bits": 64 if x64 else 32, "smooth": smooth, "steps": n_steps,
                        "q": errs[0], "qd": errs[1]})
    if not args.skip_walks:
        sys.exit(1 if fig5_walks(args.bits, args.walks, args.cycles, record) else 0)


def fig5_walks(bits, n_walks: int | None, cycles: int, record) -> int:
    """Fig. 5's walks with and without ``fused_kernels`` at each precision; the number of walks whose status
    or cycle count differs, over all precisions."""
    import afcjax
    from afcjax.paper import reproduce

    total = 0
    for x64, preset in ((b == 64, preset) for b in bits for preset in ("literal", "robust")):
        jax.config.update("jax_enable_x64", x64)
        params = afcjax.stack([p for _, p in reproduce.fig5_cases(preset=preset)][:n_walks])
        runs, seconds = {}, {}
        for fused in (False, True):
            t0 = time.perf_counter()
            runs[fused] = jax.block_until_ready(afcjax.simulate_batch(
                params, reproduce.controller(preset), max_cycles=cycles, max_time=10.0, fused_kernels=fused))
            seconds[fused] = time.perf_counter() - t0
        ref, got = runs[False], runs[True]
        status, cycles_done = np.asarray(ref.status), np.asarray(ref.cycles)
        differ = np.flatnonzero((status != np.asarray(got.status)) | (cycles_done != np.asarray(got.cycles)))
        dq = float(np.nanmax(np.abs(np.asarray(got.q) - np.asarray(ref.q))))
        print(f"float{64 if x64 else 32} Fig. 5, preset {preset}, {status.size} walks, {cycles} cycles: statuses "
              f"{np.bincount(status).tolist()}, walks whose status or cycles differ: {differ.tolist()}, "
              f"max |q fused - q| {dq:.2e} (XLA {seconds[False]:.0f} s, fused {seconds[True]:.0f} s, "
              f"compile included)", flush=True)
        record({"check": "fig5", "preset": preset, "bits": 64 if x64 else 32, "walks": int(status.size), "cycles": cycles,
                "statuses": np.bincount(status).tolist(), "differ": differ.tolist(), "max_dq": dq,
                "seconds_xla": seconds[False], "seconds_fused": seconds[True]})
        total += differ.size
    return total


if __name__ == "__main__":
    main()
