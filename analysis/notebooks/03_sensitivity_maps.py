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
# and the difference check shows where that matters: each derivative is checked against central
# differences of two steps, 1e-4 and 1e-6, which tells a derivative that is wrong from a walk that is not
# smooth on the 1e-4 scale. (b) The Fig. 5 walk's outcome margin and its derivative with respect to the
# pothole width, over the same grid and along the Fig. 5 widths.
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
STEPS = (1e-4, 1e-6)  # central-difference steps (in log k, log c; in m for the width)


def verdict(slope, fd):
    """Per walk, autodiff (B,) against the central differences fd (B, 2) of steps STEPS: 'agrees' (within
    2 % of the 1e-4 difference), 'local' (within 2 % of the 1e-6 difference only: the outcome is not smooth
    on the 1e-4 scale there, and autodiff is the derivative of the branch it is on) or 'differs'."""
    close = lambda ref: np.abs(slope - ref) <= 0.02 * np.maximum(np.abs(ref), 1e-9)
    return np.where(close(fd[:, 0]), "agrees", np.where(close(fd[:, 1]), "local", "differs"))


def colour_limit(grid, tags):
    """Symmetric colour range of a derivative map: its largest |value| over the cells whose derivative is not
    'differs' (those are printed in their cells but would set the range alone and wash out the rest)."""
    trusted = np.where(tags.reshape(grid.shape) != "differs", np.abs(grid), np.nan)
    return np.nanmax(trusted) if np.isfinite(trusted).any() else np.nanmax(np.abs(grid))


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
    fd = np.asarray(central_differences(steady_speed, batch, directions, STEPS))  # (B, D, steps)
    walked = np.asarray(afcjax.simulate_batch(batch, run.policy, run.sim, max_cycles=CYCLES,
                                              max_time=run.max_time).status) == afcjax.status.COMPLETED
tags = np.stack([verdict(ad[:, d], fd[:, d]) for d in range(len(directions))], axis=1)  # (B, 2)
cell = np.where((tags == "agrees").all(axis=1), "agrees", np.where((tags == "differs").any(axis=1), "differs", "local"))
print(f"{walked.sum()}/{len(grounds)} walks complete {CYCLES} cycles; autodiff vs the central difference (step "
      f"{STEPS[0]:g} in log) within 2 % in both directions on {np.sum((cell == 'agrees') & walked)}/{walked.sum()}; "
      f"within 2 % of the {STEPS[1]:g} difference only on {np.sum((cell == 'local') & walked)}; differs from both on "
      f"{np.sum((cell == 'differs') & walked)}")
for (k, c), w, a, f, t in zip(grounds, walked, ad, fd, tags):
    print(f"k {k:8.0f} c {c:7.0f}: {'walks' if w else 'falls'}, d/dlog k {a[0]:+.4f} (differences {f[0, 0]:+.4f}, "
          f"{f[0, 1]:+.4f}: {t[0]}), d/dlog c {a[1]:+.4f} ({f[1, 0]:+.4f}, {f[1, 1]:+.4f}: {t[1]})")

# %%
shape = (len(K_GRID), len(C_GRID))
MARK = {"agrees": "", "local": "~", "differs": "*"}
fig, axes = plt.subplots(1, 3, figsize=(16, 5.2))
panels = [(values, "steady u_f (m/s)"), (ad[:, 0], "d u_f / d log k (m/s)"), (ad[:, 1], "d u_f / d log c (m/s)")]
for ax, (data, title) in zip(axes, panels):
    grid = np.where(walked, data, np.nan).reshape(shape)  # a walk that fell has no steady speed
    limit = colour_limit(grid, cell) if "d u_f" in title else None
    image = ax.imshow(grid, origin="lower", cmap="RdBu_r" if limit else "viridis",
                      vmin=-limit if limit else None, vmax=limit)
    ax.set_xticks(range(len(C_GRID)), [f"{c:g}" for c in C_GRID])
    ax.set_yticks(range(len(K_GRID)), [f"{k:.3g}" for k in K_GRID])
    ax.set_xlabel("ground damping c (N*s/m, log-spaced)")
    ax.set_ylabel("ground stiffness k (N/m, log-spaced)")
    ax.set_title(title)
    for i in range(shape[0]):
        for j in range(shape[1]):
            mark = "fell" if np.isnan(grid[i, j]) else f"{grid[i, j]:.3g}" + MARK[cell[i * shape[1] + j]]
            ax.text(j, i, mark, ha="center", va="center", fontsize=7)
    fig.colorbar(image, ax=ax, shrink=0.8)
fig.suptitle(f"Fixed gait on Table 3 x 4: steady speed (mean u_f, cycles 3-{CYCLES}) and its sensitivities by "
             f"forward-mode autodiff (sharp contact, float64)\nno mark: central difference (step {STEPS[0]:g} in log) within "
             f"2 % in both directions ({np.sum((cell == 'agrees') & walked)} of {walked.sum()} cells); ~: within 2 % of the "
             f"{STEPS[1]:g} difference only (not smooth on the {STEPS[0]:g} scale);\n*: differs from both "
             f"(colours span the cells without *)")
fig.tight_layout()
fig.savefig(FIGURES / "notebook3-ground-sensitivity.png", dpi=120)

# %% [markdown]
# ## (b) The Fig. 5 walk's outcome margin and its derivative with respect to the pothole width
#
# The margin is the soft minimum of u_f over the walk (`objectives.soft_min_speed`, T = 0.05 m/s;
# near 0 when the walk stalls), with the robust strategy (both substrategies) and smooth contact.
# Its width derivative (the pothole's far edge moves) by forward-mode autodiff is checked against
# central differences of two steps, 1e-4 m and 1e-6 m. Where autodiff matches only the 1e-6 m one, the
# margin is not smooth on the 1e-4 m scale there: a touchdown jumps (on the Fig. 5 ground at W = 0.22 m,
# swept in 1e-5 m steps, the margin drops by 6.4e-3 m/s between two neighbouring widths, where the
# touchdown that ends cycle 11 comes 29 ms earlier: an event that appears or moves discontinuously, the
# hybrid walk's own discontinuity), and autodiff gives the derivative of the branch it is on. Over the
# Table 3 x 4 grid at W = 0.22 m (the pothole placed as in Fig. 5), then along the Fig. 5 widths on its ground.

# %%
WIDTHS = pick((0.22,), reproduce.FIG5_WIDTHS)  # m
GRID_WIDTH = 0.22  # m
FIG5_CYCLES = pick(8, reproduce.FIG5_CYCLES)


def width_check(cases, run):
    """margin (B,), d margin / dW by autodiff (B,), central differences (B, 2) at STEPS, statuses (B,)."""
    def margin(params):
        return objectives.soft_min_speed(afcjax.walk(params, run), temperature=0.05)

    widen = [Direction("terrain.pothole_end")]  # moves the far edge: the width grows by delta (m)
    values, slopes = map(np.asarray, derivatives(margin, cases, widen))
    fd = np.asarray(central_differences(margin, cases, widen, STEPS))[:, 0]  # (B, steps)
    status = np.asarray(afcjax.simulate_batch(cases, run.policy, run.sim, max_cycles=run.max_cycles,
                                              max_time=run.max_time).status)
    return values, slopes[:, 0], fd, status


with afcjax.float64():
    fig5_run = afcjax.RunConfig(policy=PotholeStrategy(), sim=afcjax.SimConfig(contact_model="smooth"),
                                max_cycles=FIG5_CYCLES, max_time=0.6 * FIG5_CYCLES + 2.0)
    fig5_case = next(p for label, p in reproduce.fig5_cases((GRID_WIDTH,)) if label["variant"] == "both")
    grid_cases = [fig5_case.replace(terrain=fig5_case.terrain.replace(
        unit_stiffness=np.full_like(np.asarray(fig5_case.terrain.unit_stiffness), k),
        unit_damping=np.full_like(np.asarray(fig5_case.terrain.unit_damping), c))) for k, c in grounds]
    width_cases = [p for label, p in reproduce.fig5_cases(WIDTHS) if label["variant"] == "both"]
    # one batch, so one compiled program for both: the grid's walks first, then the widths'
    checked = width_check(afcjax.stack(grid_cases + width_cases), fig5_run)
    g_values, g_slope, g_fd, g_status = (a[:len(grid_cases)] for a in checked)
    w_values, w_slope, w_fd, w_status = (a[len(grid_cases):] for a in checked)
g_verdict, w_verdict = verdict(g_slope, g_fd), verdict(w_slope, w_fd)
completed = afcjax.status.COMPLETED
for (k, c), v, a, f, s, tag in zip(grounds, g_values, g_slope, g_fd, g_status, g_verdict):
    print(f"W = {GRID_WIDTH} m, k {k:8.0f} c {c:7.0f}: {afcjax.status.name(int(s))}, margin {v:.4f} m/s, d/dW autodiff "
          f"{a:+.4f}, differences {f[0]:+.4f} (1e-4 m) {f[1]:+.4f} (1e-6 m) (m/s per m): {tag}")
for w, v, a, f, s, tag in zip(WIDTHS, w_values, w_slope, w_fd, w_status, w_verdict):
    print(f"Fig. 5 ground, W = {w:.2f} m: {afcjax.status.name(int(s))}, margin {v:.4f} m/s, d/dW autodiff {a:+.4f}, "
          f"differences {f[0]:+.4f} (1e-4 m) {f[1]:+.4f} (1e-6 m): {tag}")
for where, tags in (("grid", g_verdict), ("widths", w_verdict)):
    print(f"{where}: " + ", ".join(f"{np.sum(tags == t)} {t}" for t in ("agrees", "local", "differs")))

# %%
fig, axes = plt.subplots(1, 3, figsize=(17, 5.2))
for ax, data, title in ((axes[0], g_values, "margin (m/s)"), (axes[1], g_slope, "d margin / d W by autodiff (m/s per m)")):
    grid = np.where(g_status == completed, data, np.nan).reshape(shape)
    limit = colour_limit(grid, g_verdict) if "d margin" in title else None
    image = ax.imshow(grid, origin="lower", cmap="RdBu_r" if limit else "viridis", vmin=-limit if limit else None,
                      vmax=limit)
    for i in range(shape[0]):
        for j in range(shape[1]):
            n = i * shape[1] + j
            text = "fell" if np.isnan(grid[i, j]) else f"{grid[i, j]:.3g}" + MARK[g_verdict[n]]
            ax.text(j, i, text, ha="center", va="center", fontsize=7)
    ax.set_xticks(range(len(C_GRID)), [f"{c:g}" for c in C_GRID])
    ax.set_yticks(range(len(K_GRID)), [f"{k:.3g}" for k in K_GRID])
    ax.set_xlabel("ground damping c (N*s/m, log-spaced)")
    ax.set_ylabel("ground stiffness k (N/m, log-spaced)")
    ax.set_title(f"{title}, W = {GRID_WIDTH} m", fontsize=10)
    fig.colorbar(image, ax=ax, shrink=0.8)
axes[2].plot(WIDTHS, w_slope, "o-", label="forward-mode autodiff")
for h, style in zip(STEPS, ("x--", "+:")):
    axes[2].plot(WIDTHS, w_fd[:, STEPS.index(h)], style, label=f"central difference, step {h:g} m")
for w, a, tag in zip(WIDTHS, w_slope, w_verdict):
    if tag != "agrees":
        axes[2].annotate(MARK[tag], (w, a), textcoords="offset points", xytext=(4, 4), color="tab:red")
axes[2].set_xlabel("pothole width W (m)")
axes[2].set_ylabel("d margin / d W (m/s per m)")
axes[2].set_yscale("symlog", linthresh=1.0)
axes[2].set_title("Fig. 5 ground (k = 48e4 N/m, c = 100 N*s/m): the widths of Fig. 5", fontsize=10)
axes[2].legend(fontsize=8)
axes[2].grid(alpha=0.3)
fig.suptitle(f"Fig. 5 walk (pothole at span step {FIG5_STEP}, robust strategy, u_fd = {reproduce.pothole_speed('robust')} m/s, "
             f"{FIG5_CYCLES} cycles, smooth contact, float64): margin = soft-min of u_f (T = 0.05 m/s) and its width "
             f"derivative\nno mark: autodiff within 2 % of the 1e-4 m difference; ~: within 2 % of the 1e-6 m difference only "
             f"(a touchdown jumps within 1e-4 m); *: differs from both (colours span the cells without *)")
fig.tight_layout()
fig.savefig(FIGURES / "notebook3-fig5-width-sensitivity.png", dpi=120)
