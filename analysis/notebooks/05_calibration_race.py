# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 5. The rod-model calibration raced: exact-Jacobian LM, finite-difference LM and CMA-ES
#
# Issue 38, task 1. The calibration of the rod model (`afcjax.control.calibrate`, docs/calibration.md) is a
# least-squares fit of (c_K, c_W, kappa) and one lambda per ground to cycles of the full robot. Here three
# optimizers minimise the same loss, 0.5 * sum(residuals^2) of `calibrate.calibration_problem`, from the same
# start (the lossless linear inverted pendulum, every lambda 0), each for at most the same wall-clock
# (`afcjax.tune.calibration_race.race`): Levenberg-Marquardt with the exact Jacobian by autodiff (the fit
# itself, stepped and timed), the same solver given the exact Jacobian as a dense matrix, the same solver with
# a central-difference Jacobian, and CMA-ES. The curves leave compilation out: each jitted function is compiled
# and run once before its clock starts (the compile seconds are printed). The machine is shared, so the race
# runs several times and the times reported are medians.
#
# Data: `ProbingAFC` walks (x_fc moved by +-0.01 m every cycle) collected once by `analysis.calibration.probe_cycles`
# and shared by the three; full size: the calibration's own training set (docs/calibration.md: the 27 printed
# grounds and 27 random ones at u_fd = 0.3-0.8 m/s, 30 cycles, seed 1), so the exact-Jacobian LM here is that fit.
#
# Run: `AFCJAX_NOTEBOOK_SIZE=smoke|full python analysis/notebooks/05_calibration_race.py`, or
# `jupytext --execute analysis/notebooks/05_calibration_race.py`.

# %%
import os
import sys
import time

import afcjax

afcjax.use_cpu_cores()  # before the first JAX computation: the data's walks use every core

import jax
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from _size import FIGURES, ROOT, SIZE, pick
from afcjax.control import calibrate
from afcjax.tune import calibration_race

sys.path.insert(0, str(ROOT))  # analysis/ (the calibration script's data collection)
from analysis.afc_grounds import grounds
from analysis.calibration import TRAIN_SPEEDS, probe_cycles, random_grounds

PRINTED = [(k, c) for _, k, c in grounds()]
GROUNDS = pick(PRINTED[:2], PRINTED + random_grounds(27, 1))  # (k N/m, c N*s/m)
SPEEDS = pick((0.6,), TRAIN_SPEEDS)  # u_fd, m/s
CYCLES = pick(8, 30)  # cycles per walk
SECONDS = pick(1.0, 30.0)  # wall-clock allowed to each method (s)
REPEATS = pick(1, 3)  # races, one after another: the machine is shared, so the times are medians over these
SIGMA0 = 0.3  # CMA-ES's initial step in z (the constants move by up to ~0.6 from the start, the lambdas by ~0.05)
REACHED = 1e-9  # a method reaches a loss L once its best loss is <= L (1 + REACHED): float64 rounding of the sum
print(f"size {SIZE}: {len(GROUNDS)} grounds x {len(SPEEDS)} speeds x {CYCLES} cycles, {SECONDS:g} s per method, "
      f"{REPEATS} races")

# %%
t0 = time.perf_counter()
data = probe_cycles(GROUNDS, SPEEDS, 1, 0.01, CYCLES)
collect_seconds = time.perf_counter() - t0
print(f"{len(data)} cycles from {len(GROUNDS) * len(SPEEDS)} walks in {collect_seconds:.1f} s (compile included)")

# %%
results, loads = [], []
t0 = time.perf_counter()
for _ in range(REPEATS):
    results.append(calibration_race.race(data, seconds=SECONDS, sigma0=SIGMA0))
    loads.append(os.getloadavg()[0])  # 1-minute load average after the race (2 cores: above 2, others were running)
race_seconds = time.perf_counter() - t0
LABELS = {"lm_exact": "LM, exact Jacobian (autodiff, optimistix's operator): the fit",
          "lm_exact_dense": "LM, exact Jacobian as a dense matrix (jax.jacfwd)",
          "lm_finite_difference": f"LM, central-difference Jacobian (h = {calibration_race.FD_STEP:g})",
          "cma_es": "CMA-ES"}
COLOURS = dict(zip(calibration_race.METHODS, ("tab:blue", "tab:purple", "tab:orange", "tab:green")))
targets = [r.traces["cma_es"].best[-1] for r in results]  # CMA-ES's final loss in each race
first = {m: np.array([calibration_race.first_reach(r.traces[m], t * (1 + REACHED)) for r, t in zip(results, targets)])
         for m in calibration_race.METHODS}  # (race, (seconds, evaluations))
reach, evaluations = ({m: v[:, 0] for m, v in first.items()}, {m: v[:, 1] for m, v in first.items()})
median = {m: float(np.median(v)) for m, v in reach.items()}
cma_seconds = float(np.median([r.traces["cma_es"].seconds[-1] for r in results]))
print(f"start loss {results[0].start_loss:.6g}; {REPEATS} races in {race_seconds:.1f} s; load average after each "
      f"{np.round(loads, 1).tolist()}; device {jax.devices()[0].device_kind}")
for i, r in enumerate(results):
    for m, trace in r.traces.items():
        print(f"race {i} {m:21s} final loss {trace.best[-1]:.15g} after {trace.seconds[-1]:.3f} s, "
              f"{len(trace.loss) - 1} {'generations' if m == 'cma_es' else 'steps'}, {trace.budget[-1]:.0f} residual "
              f"evaluations; compile {r.compile_seconds[m]:.2f} s; reaches CMA-ES's final loss at {reach[m][i]:.4g} s "
              f"({evaluations[m][i]:.0f} evaluations)")
for m in calibration_race.METHODS[:-1]:
    print(f"{m}: median time to CMA-ES's final loss {median[m]:.3g} s = {median[m] / cma_seconds:.2e} of CMA-ES's "
          f"wall-clock (<= 1/3: {median[m] <= cma_seconds / 3}), {median[m] / median['cma_es']:.2e} of CMA-ES's own "
          f"median time to it ({median['cma_es']:.3g} s); residual evaluations to it {evaluations[m].tolist()} against "
          f"CMA-ES's {evaluations['cma_es'].tolist()}")
low = min(t.best[-1] for r in results for t in r.traces.values())  # the lowest final loss of all
for m in calibration_race.METHODS:
    at_min = np.array([calibration_race.first_reach(r.traces[m], low * (1 + REACHED)) for r in results])
    print(f"{m}: within {REACHED:g} of the lowest final loss {low:.15g} at {np.round(at_min[:, 0], 3).tolist()} s, "
          f"{at_min[:, 1].tolist()} evaluations")
print("constants (c_K, c_W, kappa):", {m: np.round(t.best_z[:3], 6).tolist() for m, t in results[0].traces.items()})

# %%
fig, axes = plt.subplots(1, 2, figsize=(15, 6.2))
for i, r in enumerate(results):
    for m, trace in r.traces.items():
        seconds, best = np.asarray(trace.seconds[1:]), np.asarray(trace.best[1:])  # from the first step (log time)
        style = dict(color=COLOURS[m], alpha=1.0 if i == 0 else 0.35, lw=1.6 if i == 0 else 0.8,
                     label=LABELS[m] if i == 0 else None)
        axes[0].loglog(seconds, best, marker="." if m != "cma_es" and i == 0 else None, **style)
        axes[1].loglog(np.asarray(trace.budget[1:]), np.maximum(best - low, 1e-16), **style)
for m in calibration_race.METHODS:
    if np.isfinite(median[m]):
        axes[0].axvline(median[m], color=COLOURS[m], ls=":", alpha=0.8)
        axes[0].annotate(f"{median[m]:.3g} s", (median[m], targets[0]), xytext=(3, 12), textcoords="offset points",
                         color=COLOURS[m], rotation=90, fontsize=8)
axes[0].axhline(targets[0], color="k", ls="--", lw=1, label=f"CMA-ES final loss {targets[0]:.6g}")
axes[0].set_ylabel("best loss so far, 0.5 sum(residuals^2) (dimensionless, log)")
axes[0].set_title(f"loss vs wall-clock; dotted: median first time within {REACHED:g} (relative) of CMA-ES's final loss",
                  fontsize=10)
axes[1].set_ylabel("best loss so far - lowest final loss (log, floor 1e-16)")
axes[1].set_title("excess over the lowest final loss, against the work done (independent of the load);\n"
                  "the two exact-Jacobian LMs take the same steps (blue under purple)", fontsize=10)
axes[0].set_xlabel("wall-clock since the method's start (s, log; compilation excluded)")
unknowns = len(results[0].traces["lm_exact"].best_z)
axes[1].set_xlabel(f"residual evaluations (log): an LM step 1 + n, with differences 1 + 2n (n = {unknowns}); "
                   "a candidate 1")
for ax in axes:
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
fig.suptitle(f"Rod-model calibration (c_K, c_W, kappa + one lambda per ground, ridge 1): {len(data)} cycles, "
             f"{len(GROUNDS)} grounds x {len(SPEEDS)} speeds x {CYCLES} cycles, float64, same start (loss "
             f"{results[0].start_loss:.3g});\nat most {SECONDS:g} s each; CMA-ES population {results[0].popsize}, "
             f"sigma0 {SIGMA0:g}; LM tolerances {calibrate.LM_TOLERANCES}; {REPEATS} races (bold: the first), methods "
             f"one after another on {os.cpu_count()} CPU cores (load average {min(loads):.1f}-{max(loads):.1f}), "
             f"jax {jax.__version__}", fontsize=10)
fig.tight_layout()
fig.savefig(FIGURES / "notebook5-calibration-race.png", dpi=120)
