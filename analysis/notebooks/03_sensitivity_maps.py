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
# # 3. Sensitivity maps by autodiff, checked against finite differences
#
# (a) The fixed gait's steady speed (mean u_f over cycles 3-10) on each Table 3 x 4 ground, and its
# derivatives with respect to log k and log c (forward-mode autodiff through whole walks, float64),
# each checked against a central difference of the same perturbation (step 1e-4 in log), drawn as
# heatmaps. Sharp contact: with the smooth model the fixed gait, which speeds up to ~1 m/s, sinks a
# foot 2 cm on the most damped grounds in cycle 7-8 (a defect of the smooth model's single stick
# solve, docs/tuning.md); the sharp walk's derivatives exist except where a contact switch moves,
# and the difference check shows where that matters. (b) The Fig. 5 walk's outcome margin, the soft minimum of u_f over the
# walk (`afcjax.tune.objectives.soft_min_speed`, T = 0.05 m/s: near 0 when the walk stalls), and its
# derivative with respect to the pothole width.
#
# Run: `AFCJAX_NOTEBOOK_SIZE=smoke|full python analysis/notebooks/03_sensitivity_maps.py`.

# %%
import jax.numpy as jnp
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import afcjax
from _size import FIGURES, SIZE, pick
from afcjax.control.strategy import PotholeStrategy
from afcjax.paper import reproduce
from afcjax.paper.scenario import FIG5_STEP
from afcjax.tune import objectives
from afcjax.tune.sensitivity import Direction, central_differences, derivatives

K_GRID = pick((3e4, 48e4), (3e4, 6e4, 12e4, 24e4, 48e4))  # N/m, Table 3
C_GRID = pick((200.0, 51200.0), (200.0, 800.0, 3200.0, 12800.0, 51200.0))  # N*s/m, Table 4
CYCLES = pick(4, 10)
STEP = 1e-4
print(f"size {SIZE}: {len(K_GRID)} x {len(C_GRID)} grounds, {CYCLES} cycles")

# %%
with afcjax.float64():
    run = afcjax.RunConfig(max_cycles=CYCLES, max_time=0.4 * CYCLES + 0.5)
    grounds = [(k, c) for k in K_GRID for c in C_GRID]
    batch = afcjax.stack([afcjax.WalkParams(afcjax.RobotParams(), afcjax.flat_ground(k, c), afcjax.GaitParams())
                          for k, c in grounds])

    def steady_speed(params):
        return jnp.mean(afcjax.walk(params, run).records.u_f[2:])

    directions = [Direction("terrain.unit_stiffness", log=True), Direction("terrain.unit_damping", log=True)]
    values, ad = map(np.asarray, derivatives(steady_speed, batch, directions))
    fd = np.asarray(central_differences(steady_speed, batch, directions, STEP))
    walked = np.asarray(afcjax.simulate_batch(batch, run.policy, run.sim, max_cycles=CYCLES,
                                              max_time=run.max_time).status) == afcjax.status.COMPLETED
rel = np.abs(ad - fd) / np.maximum(np.abs(fd), 1e-12)
within = rel.max(axis=1) < 0.02
print(f"{walked.sum()}/{len(grounds)} walks complete {CYCLES} cycles; autodiff vs central difference (step {STEP:g} in "
      f"log) within 2 % on {np.sum(within & walked)}/{walked.sum()} of them")
for (k, c), w, r, a, f in zip(grounds, walked, rel.max(axis=1), ad, fd):
    print(f"k {k:8.0f} c {c:7.0f}: {'walks' if w else 'falls'}, d/dlog k {a[0]:+.4f} (difference {f[0]:+.4f}), "
          f"d/dlog c {a[1]:+.4f} ({f[1]:+.4f}), worst {100 * r:.2g} %")

# %%
shape = (len(K_GRID), len(C_GRID))
fig, axes = plt.subplots(1, 3, figsize=(16, 5.2))
panels = [(values, "steady u_f (m/s)"), (ad[:, 0], "d u_f / d log k (m/s)"), (ad[:, 1], "d u_f / d log c (m/s)")]
for ax, (data, title) in zip(axes, panels):
    grid = np.where(walked, data, np.nan).reshape(shape)  # a walk that fell has no steady speed
    limit = np.nanmax(np.abs(grid)) if "d u_f" in title else None
    image = ax.imshow(grid, origin="lower", cmap="RdBu_r" if limit else "viridis",
                      vmin=-limit if limit else None, vmax=limit)
    ax.set_xticks(range(len(C_GRID)), [f"{c:g}" for c in C_GRID])
    ax.set_yticks(range(len(K_GRID)), [f"{k:.3g}" for k in K_GRID])
    ax.set_xlabel("ground damping c (N*s/m, log-spaced)")
    ax.set_ylabel("ground stiffness k (N/m, log-spaced)")
    ax.set_title(title)
    for i in range(shape[0]):
        for j in range(shape[1]):
            mark = "fell" if np.isnan(grid[i, j]) else f"{grid[i, j]:.3g}" + ("" if within[i * shape[1] + j] else "*")
            ax.text(j, i, mark, ha="center", va="center", fontsize=7)
    fig.colorbar(image, ax=ax, shrink=0.8)
fig.suptitle(f"Fixed gait on Table 3 x 4: steady speed (mean u_f, cycles 3-{CYCLES}) and its sensitivities by "
             f"forward-mode autodiff (sharp contact, float64)\ncentral differences (step {STEP:g} in log) agree within "
             f"2 % on {np.sum(within & walked)} of {walked.sum()} walking cells; * = they differ by more")
fig.tight_layout()
fig.savefig(FIGURES / "notebook3-ground-sensitivity.png", dpi=120)

# %% [markdown]
# ## (b) Fig. 5: the outcome margin against the pothole width

# %%
WIDTHS = pick((0.22,), reproduce.FIG5_WIDTHS)  # m
FIG5_CYCLES = pick(8, reproduce.FIG5_CYCLES)
WIDTH_STEP = 1e-4  # m
with afcjax.float64():
    cases = afcjax.stack([p for label, p in reproduce.fig5_cases(WIDTHS) if label["variant"] == "both"])
    for contact in ("sharp", "smooth"):
        fig5_run = afcjax.RunConfig(policy=PotholeStrategy(), sim=afcjax.SimConfig(contact_model=contact),
                                    max_cycles=FIG5_CYCLES, max_time=0.6 * FIG5_CYCLES + 2.0)
        result = afcjax.simulate_batch(cases, fig5_run.policy, fig5_run.sim, max_cycles=FIG5_CYCLES,
                                       max_time=fig5_run.max_time)
        print(f"{contact:6s} contact: statuses {[afcjax.status.name(int(s)) for s in result.status]}")

    def margin(params):
        return objectives.soft_min_speed(afcjax.walk(params, fig5_run), temperature=0.05)

    widen = [Direction("terrain.pothole_end")]  # moves the far edge: the width grows by delta (m)
    m_values, m_ad = map(np.asarray, derivatives(margin, cases, widen))
    m_fd = np.asarray(central_differences(margin, cases, widen, WIDTH_STEP))
m_rel = np.abs(m_ad[:, 0] - m_fd[:, 0]) / np.maximum(np.abs(m_fd[:, 0]), 1e-12)
for w, v, a, f, r in zip(WIDTHS, m_values, m_ad[:, 0], m_fd[:, 0], m_rel):
    print(f"W = {w:.2f} m: margin {v:.4f} m/s, d/dW autodiff {a:+.4f}, central difference {f:+.4f} (1/s), "
          f"differ {100 * r:.2g} %")

# %%
fig, axes = plt.subplots(1, 2, figsize=(11, 4))
axes[0].plot(WIDTHS, m_values, "o-")
axes[0].set_ylabel("margin: soft-min of u_f over the walk (m/s)")
axes[1].plot(WIDTHS, m_ad[:, 0], "o-", label="forward-mode autodiff")
axes[1].plot(WIDTHS, m_fd[:, 0], "x--", label=f"central difference, step {WIDTH_STEP:g} m")
axes[1].set_ylabel("d margin / d width (m/s per m)")
axes[1].legend()
for ax in axes:
    ax.set_xlabel("pothole width W (m)")
    ax.grid(alpha=0.3)
fig.suptitle(f"Fig. 5 (k = 48e4 N/m, c = 100 N*s/m, pothole at span step {FIG5_STEP}), improved strategy "
             f"(both substrategies), u_fd = {reproduce.POTHOLE_SPEED} m/s,\n{FIG5_CYCLES} cycles, smooth contact, "
             "float64; soft-min temperature 0.05 m/s")
fig.tight_layout()
fig.savefig(FIGURES / "notebook3-fig5-width-sensitivity.png", dpi=120)
