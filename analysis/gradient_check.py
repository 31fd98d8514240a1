"""Is a whole walk smooth in its parameters, and is its gradient right? (docs/model.md section 8)

    python -m analysis.gradient_check [--policy fixed|afc]

Objective: mean end-of-cycle CoM speed u_f over ten cycles on k = 48e4 N/m, c = 100 N*s/m (the Fig. 5
ground), smooth contact, float64; the fixed gait, or the AFC at u_fd = 0.6 m/s. Prints (1) the worst
local slope against the mean slope over 40 steps of 1e-7 m in x_fc and of 1e-4 in log k (a jump shows
as one local slope far from the rest) and (2) ``jax.grad`` against central differences of several steps.
"""
from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp
import numpy as np

import afcjax

X_FC, K, C = 0.10, 48e4, 100.0
STEPS = (3e-4, 1e-4, 3e-5, 1e-5, 3e-6, 1e-6)


def objective(policy: str):
    afc = policy == "afc"
    run = afcjax.RunConfig(policy=afcjax.AFC() if afc else afcjax.FixedGait(),
                           sim=afcjax.SimConfig(contact_model="smooth"), max_cycles=10, max_time=6.0 if afc else 4.0)
    base = afcjax.WalkParams(afcjax.RobotParams(), afcjax.flat_ground(K, C), afcjax.GaitParams(),
                             afcjax.AFCParams(desired_speed=0.6) if afc else ())

    def f(final_com_x, log_k):
        params = base.replace(gait=base.gait.replace(final_com_x=final_com_x),
                              terrain=base.terrain.replace(unit_stiffness=jnp.exp(log_k)[None]))
        result = afcjax.walk(params, run)
        return jnp.mean(result.records.u_f), result.cycles

    return f


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policy", choices=("fixed", "afc"), default="fixed")
    args = parser.parse_args(argv)
    t0 = time.time()
    with afcjax.float64():
        f = objective(args.policy)
        sweep = jax.jit(jax.vmap(f))
        offsets = np.arange(-20, 21)
        for name, xs, ks, step in (("x_fc", X_FC + 1e-7 * offsets, np.full(41, np.log(K)), 1e-7),
                                   ("log k", np.full(41, X_FC), np.log(K) + 1e-4 * offsets, 1e-4)):
            values, cycles = map(np.asarray, sweep(jnp.asarray(xs), jnp.asarray(ks)))
            local = np.diff(values) / step
            mean = (values[-1] - values[0]) / (step * 40)
            print(f"{name:5s} steps of {step:g}: cycles {sorted(set(cycles.tolist()))}, mean slope {mean:.5g}, "
                  f"worst |local / mean - 1| = {np.max(np.abs(local / mean - 1)):.3g}  ({time.time() - t0:.0f} s)",
                  flush=True)
        x0, k0 = jnp.float64(X_FC), jnp.log(jnp.float64(K))
        grad = jax.jit(jax.grad(lambda a, b: f(a, b)[0], argnums=(0, 1)))(x0, k0)
        h = jnp.asarray(STEPS)
        n, ones = len(STEPS), jnp.ones(len(STEPS))
        values = np.asarray(jax.jit(jax.vmap(lambda a, b: f(a, b)[0]))(
            jnp.concatenate([x0 + h, x0 - h, x0 * ones, x0 * ones]),
            jnp.concatenate([k0 * ones, k0 * ones, k0 + h, k0 - h])))
    print(f"jax.grad: d/dx_fc {float(grad[0]):.6g} m/s per m, d/dlog k {float(grad[1]):.6g} m/s  ({time.time() - t0:.0f} s)")
    for i, step in enumerate(STEPS):
        fd_x = (values[i] - values[n + i]) / (2 * step)
        fd_k = (values[2 * n + i] - values[3 * n + i]) / (2 * step)
        print(f"central difference, step {step:g}: x_fc {fd_x:.6g} ({100 * (float(grad[0]) / fd_x - 1):+.2f} %), "
              f"log k {fd_k:.6g} ({100 * (float(grad[1]) / fd_k - 1):+.3f} %)")


if __name__ == "__main__":
    main()
