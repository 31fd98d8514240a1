"""The fused kernels (``afcjax.fused``) compiled for the device, against the reference step and walks.

    python benchmarks/prototypes/fused_on_gpu.py [--n 1000] [--steps 1 10 100] [--skip-physics] [--bits 32 64]

tests/test_fused.py checks the kernels interpreted on the CPU and their lowering to Triton; this compiles
and runs them (Triton on a GPU):
- the physics step on ``tests/test_unroll.py``'s 1,000 random states, both contact models, float32 and
  float64: the largest difference from ``jax.vmap`` of the step in a ``fori_loop`` relative to each
  quantity's scale, after each number of steps;
- Fig. 5's batch (paper and improved presets, every variant and width, 14 cycles) walked with
  ``RunConfig.fused_kernels`` and without, float32 and float64: statuses and cycles that differ, and the
  largest difference of the final state (benchmarks/RESULTS.md, session 19).
Off the GPU the kernels are interpreted (slow, but the same check).
"""
import argparse
import os
import sys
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
    ap.add_argument("--bits", type=int, nargs="+", choices=(32, 64), default=[32, 64], help="float precisions")
    args = ap.parse_args()
    print(f"# {jax.devices()[0]} jax {jax.__version__}", flush=True)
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
    fig5_walks(args.bits)


def fig5_walks(bits) -> None:
    import afcjax
    from afcjax.control.strategy import PotholeStrategy
    from afcjax.paper import reproduce

    for x64 in (b == 64 for b in bits):
        jax.config.update("jax_enable_x64", x64)
        params = afcjax.stack([p for preset in ("paper", "improved") for _, p in reproduce.fig5_cases(preset=preset)])
        runs = {}
        for fused in (False, True):
            runs[fused] = afcjax.simulate_batch(params, PotholeStrategy(), max_cycles=14, max_time=10.0,
                                                fused_kernels=fused)
        ref, got = runs[False], runs[True]
        status, cycles = np.asarray(ref.status), np.asarray(ref.cycles)
        differ = np.flatnonzero((status != np.asarray(got.status)) | (cycles != np.asarray(got.cycles)))
        dq = np.nanmax(np.abs(np.asarray(got.q) - np.asarray(ref.q)))
        print(f"float{64 if x64 else 32} Fig. 5, {status.size} walks: statuses {np.bincount(status).tolist()}, "
              f"walks whose status or cycles differ: {differ.tolist()}, max |q fused - q| {dq:.2e}", flush=True)


if __name__ == "__main__":
    main()
