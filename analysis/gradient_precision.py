"""Are the tuning notebooks' gradients above rounding? The same gradient in float32 and in float64.

    python -m analysis.gradient_precision --problem gait       # notebook 1: 64 grounds, 8 cycles (~3 min)
    python -m analysis.gradient_precision --problem strategy   # notebook 2: 16 series, 45 cycles (~10 min)

At the notebooks' starting point (the defaults, z0) and their full sizes, the forward-mode gradient
(``jax.jacfwd``, as the notebooks take it) of every walk's share of the loss, loss = sum over walks of
the shares: GaitTuning (tracking_i + cot_weight cot_i) / B, StrategyTuning (1 - margin_i / u_fd) / B.
Prints per knob the gradient of the loss in float32 and in float64 and their relative difference, and
how many walks' gradients differ between the precisions by more than 10 % of the float64 walk gradient's
norm. float64 is the reference: its gradient agrees with central differences (tests/test_gradients.py).
Results: docs/tuning.md, "Rounding and the gradient".
"""
from __future__ import annotations

import argparse
import contextlib
import time

import jax
import numpy as np

import afcjax
from afcjax.tune.problems import GaitTuning, StrategyTuning, table34_grounds

RELATIVE = 0.1  # a walk's gradient "differs" when |g32 - g64| > RELATIVE |g64| (norms over the knobs)


def problem(name: str, walks: int | None):
    """The notebook's training problem at full size (``walks`` overrides its batch size)."""
    if name == "gait":  # analysis/notebooks/01_gait_afc_tuning.py
        return GaitTuning(*map(tuple, table34_grounds(walks or 64, seed=0)), cycles=8, skip=2, max_time=0.45 * 8)
    return StrategyTuning(tuple(range(1000, 1000 + (walks or 16))))  # 02_pothole_strategy_tuning.py


def shares(prob, z, base):
    """(B,) each walk's share of ``prob.loss(z)``."""
    terms = prob.terms(z, base)
    if isinstance(prob, GaitTuning):
        return (terms["tracking"] + prob.cot_weight * terms["cot"]) / terms["tracking"].shape[0]
    return (1.0 - terms["margin"] / prob.desired_speed) / terms["margin"].shape[0]


def walk_gradients(prob, x64: bool) -> tuple[np.ndarray, float]:
    """((B, knobs) jacobian of the shares at z0 as float64 NumPy, seconds) in the chosen precision."""
    with afcjax.float64() if x64 else contextlib.nullcontext():
        base = prob.base()
        z0 = jax.numpy.asarray(prob.space.encode(base))
        t0 = time.perf_counter()
        jac = jax.block_until_ready(jax.jit(jax.jacfwd(lambda z: shares(prob, z, base)))(z0))
        return np.asarray(jac, np.float64), time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--problem", choices=("gait", "strategy"), default="gait")
    ap.add_argument("--walks", type=int, default=None, help="batch size (default: the notebook's)")
    args = ap.parse_args()
    prob = problem(args.problem, args.walks)
    (j32, s32), (j64, s64) = walk_gradients(prob, False), walk_gradients(prob, True)
    names = list(prob.space.values(np.zeros(j64.shape[1])).keys())
    g32, g64 = j32.sum(0), j64.sum(0)
    print(f"{type(prob).__name__}, {j64.shape[0]} walks; jacfwd float32 {s32:.0f} s, float64 {s64:.0f} s "
          "(compilation included)\n")
    print("| knob | d loss / dz, float32 | float64 | relative difference |\n|---|---:|---:|---:|")
    for name, a, b in zip(names, g32, g64):
        rel = abs(a - b) / abs(b) if b != 0 else (0.0 if a == 0 else np.inf)
        print(f"| {name} | {a:.4g} | {b:.4g} | {rel:.2g} |")
    norms = np.linalg.norm(j64, axis=1)
    differ = np.linalg.norm(j32 - j64, axis=1) > RELATIVE * np.maximum(norms, 1e-300)
    worst = int(np.argmax(np.linalg.norm(j32 - j64, axis=1)))
    print(f"\nwalks whose gradient differs by more than {RELATIVE:.0%}: {int(differ.sum())} of {differ.size}; "
          f"gradient norm of the walks' shares (float64): median {np.median(norms):.3g}, max {norms.max():.3g}; "
          f"largest difference: walk {worst}, float32 {np.round(j32[worst], 4).tolist()} vs float64 "
          f"{np.round(j64[worst], 4).tolist()}")
    cosine = float(g32 @ g64 / (np.linalg.norm(g32) * np.linalg.norm(g64)))
    print(f"cosine between the float32 and float64 loss gradients: {cosine:.3f}")


if __name__ == "__main__":
    main()
