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
# # 1. Tuning the gait and the AFC with gradients through whole walks
#
# Eight continuous knobs of the low-level gait and of the AFC (`afcjax.tune.problems.GAIT_AND_AFC`:
# CoM height, swing clearance, virtual-leg stiffness and damping, the AFC's relaxation, its x_fc
# bounds, and the step length L_S, which sets the step timing) are tuned for speed tracking at u_fd = 0.6 m/s
# plus 0.01 x cost of transport, over a batch of grounds drawn log-uniformly from Tables 3 and 4's
# ranges. Gradients run through whole walks (smooth contact model, every touchdown located on a
# C^1 dense output, `afcjax.sim.events`). A gradient-free baseline, CMA-ES (`cma`), gets the same
# budget in forward walk-steps. Train and held-out grounds are disjoint draws; the held-out ones are
# also walked with the sharp contact model, to see whether what was tuned on the smooth model holds.
#
# Run: `AFCJAX_NOTEBOOK_SIZE=smoke|full python analysis/notebooks/01_gait_afc_tuning.py` (or open it
# with jupytext). Full size writes `docs/figures/notebook1-*.png`.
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

from _size import FIGURES, SIZE, pick
from afcjax.tune import optimize
from afcjax.tune.problems import GaitTuning, table34_grounds

N_TRAIN, N_HELD = pick(2, 64), pick(2, 64)
CYCLES = pick(3, 8)
ITERATIONS = pick(2, 16)
POPSIZE = pick(4, 8)
MODE = "forward"  # jax.jacfwd: 8 tangents cost less than reverse mode on the CPU (benchmarks/gradient_cost.py)
print(f"size {SIZE}: {N_TRAIN} train / {N_HELD} held-out grounds, {CYCLES} cycles, {ITERATIONS} gradient steps")

train = GaitTuning(*map(tuple, table34_grounds(N_TRAIN, seed=0)), cycles=CYCLES, skip=min(2, CYCLES - 1),
                   max_time=0.45 * CYCLES)
held = train.with_grounds(*table34_grounds(N_HELD, seed=1))
held_sharp = GaitTuning(held.stiffness, held.damping, cycles=CYCLES, skip=train.skip, max_time=train.max_time,
                        smooth=False)
base_train, base_held = train.base(), held.base()
z0 = jnp.asarray(train.space.encode(base_train))

# %% [markdown]
# ## Cost of one gradient against one forward pass
# The budget of both optimisers is counted in forward walk-steps; a gradient step is charged the
# measured gradient / forward time ratio.

# %%
loss_train = jax.jit(lambda z: train.loss(z, base_train)[0])
grad_train = jax.jit(optimize.value_and_gradient(lambda z: train.loss(z, base_train)[0], MODE))
(t_forward, _), (t_gradient, _) = optimize.timed(loss_train, z0), optimize.timed(grad_train, z0)
ratio = t_gradient / t_forward
print(f"forward {t_forward:.2f} s, gradient ({MODE} mode) {t_gradient:.2f} s: ratio {ratio:.1f}")

# %% [markdown]
# ## Gradient descent (Adam) and CMA-ES at the same budget

# %%
adam, cmaes = optimize.at_equal_budget(grad_train, lambda z: train.loss(z, base_train)[0], z0, optimizer=optax.adam(0.15),
                                       iterations=ITERATIONS, gradient_cost=ratio,
                                       steps_per_evaluation=train.steps_per_evaluation, popsize=POPSIZE,
                                       report=lambda line: print(line, flush=True))

# %%
fig, axes = plt.subplots(1, 2, figsize=(11, 4))
for trace, label in ((adam, f"Adam on {MODE}-mode gradients"), (cmaes, f"CMA-ES, population {POPSIZE}")):
    axes[0].plot(np.asarray(trace.budget) / 1e6, trace.best, marker="o", ms=3, label=label)
    axes[1].plot(trace.seconds, trace.best, marker="o", ms=3, label=label)
axes[0].set_xlabel("budget spent (millions of forward walk-steps; a gradient counts ratio x forward)")
axes[1].set_xlabel(f"wall time (s, {jax.devices()[0].device_kind})")
for ax in axes:
    ax.set_ylabel("best training loss so far")
    ax.grid(alpha=0.3)
    ax.legend()
fig.suptitle(f"Gait + AFC tuning, {N_TRAIN} Table 3x4 grounds, u_fd = 0.6 m/s, {CYCLES} cycles, smooth contact\n"
             f"loss = tracking error (cycles {train.skip + 1}-{CYCLES}) + {train.cot_weight:g} CoT; gradient/forward cost ratio {ratio:.1f}")
fig.tight_layout()
fig.savefig(FIGURES / "notebook1-gradient-vs-cmaes.png", dpi=120)

# %% [markdown]
# ## Before and after on the held-out grounds (smooth and sharp contact)

# %%
evaluate = {"smooth": jax.jit(lambda z: held.terms(z, base_held)),
            "sharp": jax.jit(lambda z: held_sharp.terms(z, base_held))}


def summary(contact, z):
    terms = evaluate[contact](jnp.asarray(z))
    return {"tracking": float(np.mean(terms["tracking"])), "cot": float(np.mean(terms["cot"])),
            "completed": int(np.sum(np.asarray(terms["status"]) == 1)), "walks": len(held.stiffness)}


rows = [{"parameters": name, "contact": contact, **summary(contact, z)}
        for name, z in (("defaults", z0), ("Adam", adam.best_z), ("CMA-ES", cmaes.best_z))
        for contact in ("smooth", "sharp")]
for r in rows:
    print(f"{r['parameters']:9s} {r['contact']:6s} tracking {r['tracking']:.4f}  CoT {r['cot']:.3f}  "
          f"loss {r['tracking'] + train.cot_weight * r['cot']:.4f}  completed {r['completed']}/{r['walks']}")
for name in ("Adam", "CMA-ES"):
    before, after = (next(r for r in rows if r["parameters"] == n and r["contact"] == "sharp")["tracking"]
                     for n in ("defaults", name))
    print(f"{name}: held-out tracking error with sharp contact {before:.4f} -> {after:.4f} "
          f"(divided by {before / after:.2f})")
print("Adam's best:", {k: round(v, 4) for k, v in train.space.values(adam.best_z).items()})
print("CMA-ES's best:", {k: round(v, 4) for k, v in train.space.values(cmaes.best_z).items()})
