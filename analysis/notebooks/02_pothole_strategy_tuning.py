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
# # 2. Tuning the pothole strategy against a smooth surrogate of success
#
# Eight continuous parameters of the robust pothole strategy (`afcjax.tune.problems.POTHOLE_STRATEGY`:
# where the span step lands past the far edge, the CoM fraction over the span, the adjustment cycle's x_fc
# bound, the span's and the other cycles' x_fc bounds, the AFC relaxation, and the look-ahead's
# energy-loss weight and crossing speed) are tuned on random pothole series from the generator
# (`afcjax.paper.generator.MONTE_CARLO`, the Monte Carlo study's distribution) at u_fd = 0.6 m/s, the
# speed where the robust preset completes the fewest series (docs/pothole-presets.md). Success is a
# step function of the parameters, so the loss is a smooth surrogate: the mean of 1 - margin / u_fd, the
# margin being the soft minimum of u_f over the walk (T = 0.05 m/s; near 0 when the walk stalls or falls).
# Adam on forward-mode gradients through whole 45-cycle walks (smooth contact) against CMA-ES at the
# same budget in forward walk-steps; then the success rate on fresh seeds before and after, with 95 %
# Wilson intervals, with the sharp contact model that the Monte Carlo study uses (so what was tuned on the
# smooth model must transfer).
#
# Run: `AFCJAX_NOTEBOOK_SIZE=smoke|full python analysis/notebooks/02_pothole_strategy_tuning.py`.
#
# **Caveat (session 12, docs/tuning.md "Rounding and the gradient").** At full size this notebook's float32
# gradient is rounding: `python -m analysis.gradient_precision` finds it pointing opposite to the float64 one.
# The float64 gradient is right but grows 3-10x per cycle on damped ground (the AFC's orbit is unstable
# there), so it predicts the loss only within ~1e-6 of z. Read the Adam trace with that in mind.

# %%
import jax
import jax.numpy as jnp
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import optax

import afcjax
from _size import FIGURES, SIZE, pick
from afcjax.sweep.stats import wilson_interval
from afcjax.tune import optimize
from afcjax.tune.problems import StrategyTuning

N_TRAIN, N_FRESH = pick(1, 16), pick(2, 100)
CYCLES = pick(6, StrategyTuning(()).cycles)  # smoke: the first pothole's span step is 5 or later
CONTACTS = ("sharp",)  # the fresh series' contact model (the Monte Carlo study's); add "smooth" for the training model
ITERATIONS = pick(1, 2)
POPSIZE = pick(4, 8)
TRAIN_SEED0, FRESH_SEED0 = 1000, 5000  # disjoint from each other and from the Monte Carlo study's seeds (20261214 on)
MODE = "forward"  # jax.jacfwd: 8 tangents cost less than reverse mode on the CPU (benchmarks/gradient_cost.py)
print(f"size {SIZE}: {N_TRAIN} training series, {N_FRESH} fresh series, {CYCLES} cycles, {ITERATIONS} gradient steps")

train = StrategyTuning(tuple(range(TRAIN_SEED0, TRAIN_SEED0 + N_TRAIN)), cycles=CYCLES)
base_train = train.base()
z0 = jnp.asarray(train.space.encode(base_train))

# %% [markdown]
# ## Cost of one gradient against one forward pass

# %%
loss_train = jax.jit(lambda z: train.loss(z, base_train)[0])
grad_train = jax.jit(optimize.value_and_gradient(lambda z: train.loss(z, base_train)[0], MODE))
(t_forward, loss0), (t_gradient, (_, g0)) = optimize.timed(loss_train, z0), optimize.timed(grad_train, z0)
ratio = t_gradient / t_forward
print(f"loss at the robust preset {float(loss0):.4f}; forward {t_forward:.2f} s, gradient ({MODE} mode) "
      f"{t_gradient:.2f} s: ratio {ratio:.1f}")
print("gradient at the preset (d loss / dz):", {k.split(".")[-1]: round(float(v), 5)
                                               for k, v in zip(train.space.names, np.asarray(g0))})

# %% [markdown]
# ## Adam and CMA-ES at the same budget

# %%
adam, cmaes = optimize.at_equal_budget(grad_train, lambda z: train.loss(z, base_train)[0], z0, optimizer=optax.adam(0.15),
                                       iterations=ITERATIONS, gradient_cost=ratio,
                                       steps_per_evaluation=train.steps_per_evaluation, popsize=POPSIZE,
                                       report=lambda line: print(line, flush=True))

# %% [markdown]
# ## Success on fresh series before and after (sharp contact, as the Monte Carlo study)

# %%
fresh_seeds = range(FRESH_SEED0, FRESH_SEED0 + N_FRESH)
candidates_z = {"robust preset": z0, "Adam": adam.best_z, "CMA-ES": cmaes.best_z}
rows = []
for contact in CONTACTS:
    fresh = StrategyTuning(tuple(fresh_seeds), cycles=CYCLES, smooth=contact == "smooth")
    base_fresh = fresh.base()
    evaluate = jax.jit(lambda z: fresh.terms(z, base_fresh))
    for name, z in candidates_z.items():
        terms = evaluate(jnp.asarray(z))
        done = int(np.sum(np.asarray(terms["status"]) == afcjax.status.COMPLETED))
        lo, hi = wilson_interval(done, N_FRESH)
        rows.append(dict(parameters=name, contact=contact, completed=done, lo=float(lo),
                         hi=float(hi), margin=float(np.mean(terms["margin"])), loss=float(terms["loss"])))
for r in rows:
    print(f"{r['parameters']:16s} {r['contact']:6s}: completed {r['completed']}/{N_FRESH} = "
          f"{100 * r['completed'] / N_FRESH:.1f} % (95 % Wilson {100 * r['lo']:.1f}-{100 * r['hi']:.1f} %), "
          f"mean margin {r['margin']:.4f} m/s, surrogate loss {r['loss']:.4f}")
for name in ("Adam", "CMA-ES"):
    print(f"{name}'s parameters:", {k.split(".")[-1]: round(v, 4) for k, v in train.space.values(candidates_z[name]).items()})

# %%
fig, axes = plt.subplots(1, 2, figsize=(13, 4.6))
for trace, label in ((adam, f"Adam on {MODE}-mode gradients"), (cmaes, f"CMA-ES, population {POPSIZE}")):
    axes[0].plot(np.asarray(trace.budget) / 1e6, trace.best, marker="o", ms=3, label=label)
axes[0].set_xlabel("budget spent (millions of forward walk-steps; a gradient counts ratio x forward)")
axes[0].set_ylabel("best training loss so far (mean 1 - margin / u_fd)")
axes[0].set_title(f"training: {N_TRAIN} series, smooth contact; gradient / forward cost {ratio:.1f}", fontsize=10)
axes[0].grid(alpha=0.3)
axes[0].legend()
names = list(candidates_z)
for offset, contact, colour in zip((-0.15, 0.15), CONTACTS, ("tab:blue", "tab:orange")):
    sel = [next(r for r in rows if r["parameters"] == n and r["contact"] == contact) for n in names]
    rate = np.array([100 * r["completed"] / N_FRESH for r in sel])
    err = np.array([[rate[i] - 100 * r["lo"], 100 * r["hi"] - rate[i]] for i, r in enumerate(sel)]).T
    axes[1].errorbar(np.arange(len(names)) + offset, rate, yerr=err, fmt="o", capsize=4, color=colour,
                     label=f"{contact} contact")
    for i, r in enumerate(sel):
        axes[1].annotate(f"{r['completed']}/{N_FRESH}", (i + offset, rate[i]), textcoords="offset points",
                         xytext=(6, -3), fontsize=8)
axes[1].set_xticks(range(len(names)), names)
axes[1].set_ylabel("series completed (%), 95 % Wilson interval")
axes[1].set_title(f"{N_FRESH} fresh series (seeds {FRESH_SEED0}-{FRESH_SEED0 + N_FRESH - 1})", fontsize=10)
axes[1].grid(alpha=0.3)
axes[1].legend()
fig.suptitle(f"Pothole strategy tuning at u_fd = {train.desired_speed} m/s on random series "
             f"(generator.MONTE_CARLO, {CYCLES} cycles): 8 knobs, surrogate = soft-min of u_f (T = {train.temperature} m/s)")
fig.tight_layout()
fig.savefig(FIGURES / "notebook2-pothole-strategy.png", dpi=120)
