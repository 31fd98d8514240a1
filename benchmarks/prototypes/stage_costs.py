"""What the stages of one walk iteration cost in the split-array layout (``afcjax.unroll``), 1024 walks.

    python benchmarks/prototypes/stage_costs.py physics|control|step|next [--batch 1024] [--steps 2000]

Each times a ``lax.scan`` of ``--steps`` iterations over the walk carry, split as ``walk_batch``'s chunk loop
splits it, float32, polynomial sine and cosine, every CPU core a device (as ``simulate_batch``):
``physics``: ``stages._physics`` with zero torques; ``control``: the same with the gait torques
(``stages._control``); ``step``: ``stages.step_and_detect`` (torques, physics, touchdown detection);
``next``: that plus the ordinary-step carry update (``no_touchdown``, ``status_of``, ``next_carry``), which
is the walk loop without its touchdown branch and per-walk hold (benchmarks/RESULTS.md, session 18).
"""
from afcjax.sim.batch import use_cpu_cores

use_cpu_cores(None)  # before the first JAX computation

import argparse  # noqa: E402

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

import afcjax  # noqa: E402
from afcjax import unroll  # noqa: E402
from afcjax.physics import kinematics as kin  # noqa: E402
from afcjax.physics import trig  # noqa: E402
from afcjax.sim import stages  # noqa: E402
from afcjax.sim.batch import over_local_devices  # noqa: E402
from benchmarks.throughput import _params, best_seconds  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("stages", choices=("physics", "control", "step", "next"))
    ap.add_argument("--batch", type=int, default=1024)
    ap.add_argument("--steps", type=int, default=2000)
    args = ap.parse_args()
    _, params = _params(args.batch)
    run = afcjax.RunConfig(sim=afcjax.SimConfig(dt=1e-4), max_cycles=1000, max_time=args.steps * 1e-4)
    no = jnp.asarray(False)

    def iteration(p, c):
        if args.stages in ("physics", "control"):
            tau = stages._control(p, c) if args.stages == "control" else jnp.zeros(3, c.q.dtype)
            new = stages._physics(p, run, c, tau, kin.foot_positions(p.robot, c.q))
            return c._replace(q=new.q, qd=new.qd)
        tau, new, _ = stages.step_and_detect(p, run, c)
        if args.stages == "step":
            return c._replace(q=new.q, qd=new.qd)
        event = stages.no_touchdown(run, c, new)
        return stages.next_carry(run, c, new, tau, no, event, stages.status_of(p, run, c, event, no))

    def batch(p):
        with trig.polynomial(True):
            c = jax.vmap(unroll.split_small)(jax.vmap(lambda pp: stages.init_carry(pp, run))(p))
            step = jax.vmap(unroll.unrolled(iteration))
            c = jax.lax.scan(lambda cc, _: (step(p, cc), None), c, None, length=args.steps)[0]
            return jax.vmap(unroll.join)(c).q

    rate = args.batch * args.steps / best_seconds(jax.jit(over_local_devices(batch)), params, repeats=2)
    print(f"{args.stages}: {rate:.3g} walk-steps/s")


if __name__ == "__main__":
    main()
