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
# # 4. Stability of the fixed gait by Floquet analysis (beyond the paper)
#
# For each Table 3 x 4 ground: the period-1 fixed point r* of the stride-to-stride map at touchdown
# (`afcjax.tune.floquet`: 11 reduced state variables; Newton on P(r) - r with `jax.jacfwd`, sharp
# contact, float64), its Floquet multipliers (the eigenvalues of dP/dr at r*) and a map of the largest
# |multiplier|. Checked in simulation: a walk started at r* plus a perturbation of 1e-6 along the
# eigenvector of the largest multiplier, stride by stride, against the linearisation J^n delta; its
# distance from r* shrinks where the largest |multiplier| is below 1 and grows where it is above.
#
# Run: `AFCJAX_NOTEBOOK_SIZE=smoke|full python analysis/notebooks/04_floquet_stability.py`.

# %%
import jax
import jax.numpy as jnp
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import afcjax
from _size import FIGURES, SIZE, pick
from afcjax.physics import kinematics as kin
from afcjax.tune import floquet

K_GRID = pick((3e4, 48e4), (3e4, 6e4, 12e4, 24e4, 48e4))  # N/m, Table 3
C_GRID = pick((200.0, 51200.0), (200.0, 800.0, 3200.0, 12800.0, 51200.0))  # N*s/m, Table 4
WARM_CYCLES, NEWTON, STRIDES = 12, pick(6, 8), pick(4, 20)
PERTURBATION = 1e-6  # size of the perturbation of r* (the state's own units: m, rad, m/s, rad/s)
print(f"size {SIZE}: {len(K_GRID)} x {len(C_GRID)} grounds; Newton from the touchdown after {WARM_CYCLES} cycles")

# %%
with afcjax.float64():
    sim = afcjax.SimConfig()
    grounds = [(k, c) for k in K_GRID for c in C_GRID]
    batch = afcjax.stack([afcjax.WalkParams(afcjax.RobotParams(), afcjax.flat_ground(k, c), afcjax.GaitParams())
                          for k, c in grounds])
    warm = afcjax.simulate_batch(batch, afcjax.FixedGait(), sim, max_cycles=WARM_CYCLES, max_time=0.6 * WARM_CYCLES + 1)
    r0 = jax.vmap(lambda q, qd: floquet.reduce(q, qd, kin.LEG_A))(warm.q, warm.qd)  # an even touchdown: leg A stands
    stride = afcjax.RunConfig(sim=sim, max_cycles=1, max_time=0.8)  # s: a stride takes 0.2-0.4 s; under vmap every walk runs it all
    fixed = jax.jit(jax.vmap(lambda p, r: floquet.fixed_point(p, stride, r, NEWTON)))(batch, r0)
    jac = np.asarray(fixed.jacobian)
    eigenvalues, vectors = np.linalg.eig(jac)
    top = np.argmax(np.abs(eigenvalues), axis=1)
    direction = np.real(vectors[np.arange(len(grounds)), :, top])
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    start = fixed.state + PERTURBATION * jnp.asarray(direction)
    paths = jax.jit(jax.vmap(lambda p, r: floquet.iterate(p, stride, r, STRIDES)))(batch, start)
distance = np.linalg.norm(np.asarray(paths) - np.asarray(fixed.state)[:, None, :], axis=2)
linear = np.stack([np.linalg.norm(np.einsum("bij,bj->bi", np.linalg.matrix_power(jac, n), PERTURBATION * direction), axis=1)
                   for n in range(STRIDES + 1)], axis=1)  # |J^n delta|
largest = np.asarray(fixed.largest)
ok = np.asarray(fixed.ok) & (np.asarray(fixed.residual) < 1e-8)
growth = (distance[:, -1] / distance[:, 0]) ** (1.0 / STRIDES)  # mean change per stride, simulated
match = np.max(np.abs(distance / linear - 1), axis=1)  # simulated vs linearised distance, worst stride
for (k, c), lam, g, m, good, res in zip(grounds, largest, growth, match, ok, np.asarray(fixed.residual)):
    print(f"k {k:8.0f} N/m  c {c:7.0f} N*s/m: largest |multiplier| {lam:.3f}, perturbed walk x{g:.3f} per stride, "
          f"simulated vs J^n delta within {100 * m:.2g} %, Newton residual {res:.1e}"
          f"{'' if good else ' (no fixed point found)'}")
agree = np.sum(ok & ((largest < 1) == (growth < 1)))
print(f"fixed points found on {np.sum(ok)}/{len(grounds)} grounds; the perturbed walk shrinks where the largest "
      f"|multiplier| < 1 and grows where > 1 on {agree}/{np.sum(ok)}")

# %%
shape = (len(K_GRID), len(C_GRID))
fig, axes = plt.subplots(1, 2, figsize=(12, 4.4))
grid = np.where(ok, largest, np.nan).reshape(shape)
image = axes[0].imshow(grid, origin="lower", cmap="RdYlGn_r", vmin=0.5, vmax=1.5)
for i in range(shape[0]):
    for j in range(shape[1]):
        axes[0].text(j, i, "n/a" if np.isnan(grid[i, j]) else f"{grid[i, j]:.3f}", ha="center", va="center", fontsize=8)
axes[0].set_xticks(range(len(C_GRID)), [f"{c:g}" for c in C_GRID])
axes[0].set_yticks(range(len(K_GRID)), [f"{k:.3g}" for k in K_GRID])
axes[0].set_xlabel("ground damping c (N*s/m, log-spaced)")
axes[0].set_ylabel("ground stiffness k (N/m, log-spaced)")
axes[0].set_title("largest |Floquet multiplier| of the period-1 gait (< 1: stable)")
fig.colorbar(image, ax=axes[0], shrink=0.8)
for i, (k, c) in enumerate(grounds):
    if ok[i]:
        colour = "tab:green" if largest[i] < 1 else "tab:red"
        axes[1].semilogy(distance[i], color=colour, alpha=0.7)
        axes[1].semilogy(linear[i], color=colour, ls=":", alpha=0.7)
axes[1].set_xlabel("stride after the perturbation")
axes[1].set_ylabel("|r - r*| (mixed units, log)")
axes[1].set_title(f"walks {PERTURBATION:g} off r* along the top eigenvector\n(green: largest |mult.| < 1, red: > 1; dotted: J^n delta)")
axes[1].grid(alpha=0.3)
fig.suptitle(f"Fixed gait (L_S = 0.18 m, x_fc = 0.10 m) on Table 3 x 4, sharp contact, float64\n"
             f"damped Newton ({NEWTON} iterations) from the touchdown after {WARM_CYCLES} cycles; n/a: no fixed point found")
fig.tight_layout()
fig.savefig(FIGURES / "notebook4-floquet.png", dpi=120)
