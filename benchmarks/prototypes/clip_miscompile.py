"""A five-step reproducer of the wrong forward-mode derivative that ``clip_per_component.diff`` gives.

    python benchmarks/prototypes/clip_miscompile.py [--steps 5]                # the package: right
    git apply benchmarks/prototypes/clip_per_component.diff
    python benchmarks/prototypes/clip_miscompile.py                            # wrong (default XLA flags)
    XLA_FLAGS=--xla_backend_optimization_level=0 python benchmarks/prototypes/clip_miscompile.py   # right
    git checkout afcjax

No walk bookkeeping: ``--steps`` iterations of the gait's joint torques (``gait.joint_torques``, fixed
cycle constants of the first cycle) and one ``integrator.step`` each, float64, smooth contact, flat ground
(k = 3e4 N/m, c = 200 N*s/m). Prints d(hip x velocity after the last step) / d(x_fc) by ``jax.jit(jax.jacfwd)``
and by a central difference (step 1e-6 m). Session 17 (jax/jaxlib 0.10.2, 2-core AMD EPYC), 5 steps:

- package: 3.0124513e-6 under every flag; central difference 3.0124236e-6;
- with the diff: -5.4389007e-5 with the default flags, 3.0124513e-6 with LLVM's optimizations off
  (``--xla_backend_optimization_level=0``), the same jaxpr.

The diff only clips each torque at its own limit before stacking instead of clipping the stacked vector, so
the program's values and derivative rules are unchanged: this looks like an XLA:CPU miscompilation
(benchmarks/RESULTS.md, sessions 15-17). The torques' own Jacobian is right with the diff; it takes the
loop to go wrong (2 steps are enough; 1 step gives 0 either way).
"""
from __future__ import annotations

import argparse

import jax
import jax.numpy as jnp

import afcjax
from afcjax.control import gait as gaitlib
from afcjax.physics import integrator
from afcjax.sim.stages import init_carry


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=5)
    args = ap.parse_args()
    with afcjax.float64():
        params = afcjax.WalkParams(afcjax.RobotParams(), afcjax.flat_ground(3e4, 200.0), afcjax.GaitParams())
        start = init_carry(params, afcjax.RunConfig(afcjax.FixedGait(), max_cycles=2))
        model = integrator.Model(params.robot, params.terrain, afcjax.SimConfig(contact_model="smooth"))

        def hip_speed(final_com_x):
            phase = start.phase._replace(final_com_x=final_com_x)

            def body(state, _):
                q, qd = state
                tau = gaitlib.joint_torques(params.robot, params.gait, phase, q, qd)
                feet = afcjax.foot_positions(params.robot, q)
                new = integrator.step(model, integrator.State.of(q, qd), integrator.Control(tau, feet[:, 0]))
                return (new.q, new.qd), None

            return jax.lax.scan(body, (start.q, start.qd), None, length=args.steps)[0][1][0]

        x_fc, h = jnp.float64(0.10), 1e-6
        slope = jax.jit(jax.jacfwd(lambda d: hip_speed(x_fc + d[0])))(jnp.zeros(1))[0]
        speed = jax.jit(hip_speed)
        central = (speed(x_fc + h) - speed(x_fc - h)) / (2 * h)
        print(f"{args.steps} steps: jacfwd {float(slope):.7e}, central difference {float(central):.7e} (m/s per m)")


if __name__ == "__main__":
    main()
