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
# # 4. Stability by Floquet analysis (beyond the paper): the AFC closed loop and the fixed gait
#
# For each Table 3 x 4 ground: the period-1 fixed point r* of the stride-to-stride map at touchdown
# (`afcjax.tune.floquet`; Newton on P(r) - r with `jax.jacfwd`, sharp contact, float64), its Floquet
# multipliers (the eigenvalues of dP/dr at r*) and a map of the largest |multiplier|, for two controllers:
#
# - the AFC (u_fd = 0.6 m/s): the map of the closed loop, 11 reduced robot states plus the AFC's memory
#   (the commanded x_fc and the relaxation's last x_fc, `floquet.AFC_MEMORY`), 13 in all;
# - the fixed gait (L_S = 0.18 m, x_fc = 0.10 m, no feedback): 11 states.
#
# Newton starts from the touchdown reached after a warm-up walk. Checked in simulation: a walk started
# at r* plus 1e-6 along the eigenvector of the largest multiplier, stride by stride, against the
# linearisation J^n delta (over the strides where |J^n delta| stays within 1e-9 to 1e-4: the linear regime,
# above the rounding of r*); its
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
C_GRID = pick((200.0,), (200.0, 800.0, 3200.0, 12800.0, 51200.0))  # N*s/m, Table 4
# smoke: 2 grounds and 5 Newton iterations (each a stride walk with 11-13 forward tangents per ground) keep the
# CI run to a few minutes and still converge on the fixed gait's grounds (full size: docs/tuning.md)
WARM_CYCLES, NEWTON, STRIDES = pick(12, 30), pick(5, 12), pick(4, 40)
PERTURBATION = 1e-6  # size of the perturbation of r* (the state's own units: m, rad, m/s, rad/s)
CONVERGED = 1e-8  # Newton residual |P(r*) - r*| (inf-norm) below which r* counts as a fixed point
LINEAR = (1e-9, 1e-4)  # |J^n delta| over which the perturbed walk is compared with the linearisation (mixed
# units): above, a growing walk leaves the linear regime; below, a shrinking one reaches the rounding of r*
CONTROLLERS = {  # name: (policy, policy parameters, memory paths)
    "AFC closed loop (u_fd = 0.6 m/s)": (afcjax.AFC(), afcjax.AFCParams(), floquet.AFC_MEMORY),
    "fixed gait (L_S = 0.18 m, x_fc = 0.10 m)": (afcjax.FixedGait(), None, ()),
}
print(f"size {SIZE}: {len(K_GRID)} x {len(C_GRID)} grounds; Newton ({NEWTON} iterations) from the touchdown "
      f"after {WARM_CYCLES} cycles")


# %%
def analyse(policy, policy_params, memory):
    """Fixed points, multipliers and the perturbed walks of one controller on every ground."""
    sim = afcjax.SimConfig()
    batch = afcjax.stack([afcjax.WalkParams(afcjax.RobotParams(), afcjax.flat_ground(k, c), afcjax.GaitParams(),
                                            policy_params) for k, c in grounds])
    warm = afcjax.simulate_batch(batch, policy, sim, max_cycles=WARM_CYCLES, max_time=0.6 * WARM_CYCLES + 1)
    assert WARM_CYCLES % 2 == 0, "an even touchdown: leg A stands, as floquet.expand expects"
    robot = jax.vmap(lambda q, qd: floquet.reduce(q, qd, kin.LEG_A))(warm.q, warm.qd)
    held = jax.vmap(lambda c, s: floquet.memory_of(memory, c, s))(warm.command, warm.policy_state)
    r0 = jnp.concatenate([robot, held.astype(robot.dtype)], axis=1)
    stride = afcjax.RunConfig(policy=policy, sim=sim, max_cycles=1, max_time=0.8)  # s: a stride takes 0.2-0.4 s
    fixed = jax.jit(jax.vmap(lambda p, r: floquet.fixed_point(p, stride, r, NEWTON, memory=memory)))(batch, r0)
    jac = np.asarray(fixed.jacobian)
    eigenvalues, vectors = np.linalg.eig(jac)
    top = np.argmax(np.abs(eigenvalues), axis=1)
    direction = np.real(vectors[np.arange(len(grounds)), :, top])
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    start = fixed.state + PERTURBATION * jnp.asarray(direction)
    paths = jax.jit(jax.vmap(lambda p, r: floquet.iterate(p, stride, r, STRIDES, memory=memory)))(batch, start)
    distance = np.linalg.norm(np.asarray(paths) - np.asarray(fixed.state)[:, None, :], axis=2)
    linear = np.stack([np.linalg.norm(np.einsum("bij,bj->bi", np.linalg.matrix_power(jac, n), PERTURBATION * direction),
                                      axis=1) for n in range(STRIDES + 1)], axis=1)  # |J^n delta|
    residual = np.asarray(fixed.residual)
    # strides 0..n of each walk while |J^n delta| stays within LINEAR
    n = np.maximum(np.sum(np.cumprod((linear >= LINEAR[0]) & (linear <= LINEAR[1]), axis=1), axis=1) - 1, 1)
    within = np.arange(STRIDES + 1)[None, :] <= n[:, None]
    return dict(largest=np.asarray(fixed.largest), residual=residual, distance=distance, linear=linear, strides=n,
                ok=np.asarray(fixed.ok) & (residual < CONVERGED), speed=np.asarray(fixed.state)[:, 5],
                growth=np.array([np.exp(np.polyfit(np.arange(m + 1), np.log(d[:m + 1]), 1)[0])  # per stride,
                                 for d, m in zip(distance, n)]),  # the slope of log |r - r*| over the linear regime
                match=np.max(np.where(within, np.abs(distance / linear - 1), 0.0), axis=1))  # worst stride there


grounds = [(k, c) for k in K_GRID for c in C_GRID]
with afcjax.float64():
    results = {name: analyse(*spec) for name, spec in CONTROLLERS.items()}
for name, res in results.items():
    print(f"\n{name}")
    for i, (k, c) in enumerate(grounds):
        found = (f"largest |multiplier| {res['largest'][i]:.3f}, hip speed at touchdown {res['speed'][i]:.3f} m/s, "
                 f"perturbed walk x{res['growth'][i]:.3f} per stride and within {100 * res['match'][i]:.2g} % of "
                 f"J^n delta over strides 0-{res['strides'][i]}" if res["ok"][i] else "no fixed point found")
        print(f"  k {k:8.0f} N/m  c {c:7.0f} N*s/m: Newton residual {res['residual'][i]:.1e}, {found}")
    ok, largest, growth = res["ok"], res["largest"], res["growth"]
    print(f"  fixed points on {np.sum(ok)}/{len(grounds)} grounds ({np.sum(ok & (largest < 1))} stable); the perturbed "
          f"walk shrinks where the largest |multiplier| < 1 and grows where > 1 on "
          f"{np.sum(ok & ((largest < 1) == (growth < 1)))}/{np.sum(ok)}")

# %%
shape = (len(K_GRID), len(C_GRID))
fig, axes = plt.subplots(1, 3, figsize=(18, 5.6))
for ax, (name, res) in zip(axes[:2], results.items()):
    grid = np.where(res["ok"], res["largest"], np.nan).reshape(shape)
    image = ax.imshow(grid, origin="lower", cmap="RdYlGn_r", vmin=0.5, vmax=1.5)
    for i in range(shape[0]):
        for j in range(shape[1]):
            ax.text(j, i, "none" if np.isnan(grid[i, j]) else f"{grid[i, j]:.3f}", ha="center", va="center", fontsize=8)
    ax.set_xticks(range(len(C_GRID)), [f"{c:g}" for c in C_GRID])
    ax.set_yticks(range(len(K_GRID)), [f"{k:.3g}" for k in K_GRID])
    ax.set_xlabel("ground damping c (N*s/m, log-spaced)")
    ax.set_ylabel("ground stiffness k (N/m, log-spaced)")
    ax.set_title(f"{name}\nlargest |Floquet multiplier| (< 1: stable)\nnone: no period-1 fixed point found", fontsize=10)
    fig.colorbar(image, ax=ax, shrink=0.8, label="largest |multiplier| (colours clipped to 0.5-1.5)")
for (name, res), style in zip(results.items(), ("-", "--")):
    for i in np.flatnonzero(res["ok"]):
        colour = "tab:green" if res["largest"][i] < 1 else "tab:red"
        axes[2].semilogy(res["distance"][i], color=colour, ls=style, alpha=0.7)
        axes[2].semilogy(np.where(res["linear"][i] <= 1e-2, res["linear"][i], np.nan), color=colour, ls=":", alpha=0.5)
axes[2].set_xlabel("stride after the perturbation")
axes[2].set_ylabel("|r - r*| (mixed units: m, rad, m/s, rad/s; log)")
axes[2].set_title(f"walks {PERTURBATION:g} off r* along the top eigenvector (every fixed point found)\n"
                  "solid: AFC, dashed: fixed gait, dotted: J^n delta (up to 1e-2)\n"
                  "green: largest |multiplier| < 1, red: > 1", fontsize=10)
axes[2].grid(alpha=0.3)
fig.suptitle(f"Floquet analysis of the stride map at touchdown on Table 3 x 4 grounds (sharp contact, float64): damped "
             f"Newton ({NEWTON} iterations, residual < {CONVERGED:g}) from the touchdown after {WARM_CYCLES} cycles")
fig.tight_layout()
fig.savefig(FIGURES / "notebook4-floquet.png", dpi=120)
