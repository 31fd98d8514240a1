"""Prototype for issue 16 item 2 (structure of arrays): the physics step with its state carried unrolled.

Not part of the package: it measures what ``unrolled_physics.diff`` (next to this file) would give and
why the package does not have it yet (benchmarks/RESULTS.md, session 16). With the diff applied
(``git apply benchmarks/prototypes/unrolled_physics.diff``), every vector and matrix inside the step
is a Python list of per-instance scalars, so under ``vmap`` each is its own batch-wide array. Then

    python benchmarks/prototypes/unrolled_carry.py --batch 1024 --steps 2000

times the physics loop of ``benchmarks/throughput.py`` (PD hold on flat ground, k from 3e4 to 6e5
N/m, c = 100 N*s/m, dt = 1e-4 s, float32, the batch split over every CPU core, polynomial sine and
cosine) two ways, best of ``--repeats`` after a warm-up:

- ``array carry``: ``integrator.step`` as it is called today, (q, qd) carried as (6,) arrays, so the
  unrolled next state is stacked inside the loop;
- ``unrolled carry``: the same prepare and the same arithmetic, the next state returned as twelve
  separate scalars and carried so; the controller and ``prepare`` stack the carried values (a stack of
  loop inputs, which costs a copy).

Without the diff only the array-carry rate is printed (the package's step). Undo the diff with
``git checkout afcjax/physics``.
"""
from __future__ import annotations

import argparse
import pathlib
import sys

import afcjax

if __name__ == "__main__":
    afcjax.use_cpu_cores()

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

from afcjax.physics import contact, dynamics as dyn, integrator, trig  # noqa: E402
from afcjax.physics.linalg import arrow_solve  # noqa: E402
from afcjax.sim.batch import over_local_devices  # noqa: E402
from afcjax.sim.initial import initial_state  # noqa: E402
from afcjax.sim.walk import vector_trig  # noqa: E402

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))
from throughput import _params, best_seconds  # noqa: E402  (the physics benchmark's batch and timer)


def _finish_unrolled(model, pre, tau):
    """``integrator.finish`` of the diff without the final stacks: (q, qd) as two 6-tuples."""
    from afcjax.physics.linalg import dot, matvec  # ``dot`` exists with the diff applied

    dt = model.cfg.dt
    accel = [f + d for f, d in zip(pre.free_accel, arrow_solve(pre.factor, dyn.generalized_actuation(tau)))]
    v_free = [pre.qd[i] + dt * accel[i] for i in range(6)]
    impulse = contact.contact_impulses(model.cfg, model.terrain, pre.delassus, matvec(pre.jac, v_free), pre.ground)
    qd_next = [v_free[i] + dot([col[i] for col in pre.minv_jt], impulse) for i in range(6)]
    q_next = [pre.q[i] + dt * qd_next[i] for i in range(6)]
    return tuple(q_next), tuple(qd_next)


def rate(batch: int, n_steps: int, repeats: int, unrolled: bool) -> float:
    base, params = _params(batch)
    cfg = afcjax.SimConfig(dt=1e-4)
    q0, _ = initial_state(base, afcjax.FixedGait().init(base)[0])
    qd0 = jnp.zeros(6).at[0].set(0.1)
    joints = lambda x: jnp.stack([x[4] - x[2], x[3], x[5]])

    def one(p):
        model = integrator.Model(p.robot, p.terrain, cfg)

        def body(carry, _):
            q, qd = carry
            tau = -200.0 * (joints(q) - joints(q0)) - 10.0 * joints(qd)
            if not unrolled:
                s = integrator.step(model, integrator.State.of(q, qd), integrator.Control(tau, jnp.zeros(2)))
                return (s.q, s.qd), None
            pre = integrator.prepare(model, integrator.State(jnp.stack(q), jnp.stack(qd), None), jnp.zeros(2))
            return _finish_unrolled(model, pre, tau), None

        init = (tuple(q0), tuple(qd0)) if unrolled else (q0, qd0)
        return jax.lax.scan(body, init, None, length=n_steps)[0]

    def batch_fn(p):
        with trig.polynomial(vector_trig(p)):
            return jax.vmap(one)(p)

    return batch * n_steps / best_seconds(jax.jit(over_local_devices(batch_fn)), params, repeats=repeats)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--batch", type=int, default=1024)
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    base, _ = _params(1)
    pre = integrator.prepare(integrator.Model(base.robot, base.terrain, afcjax.SimConfig()),
                             integrator.State.of(jnp.zeros(6), jnp.zeros(6)), jnp.zeros(2))
    diff_applied = isinstance(pre.free_accel, list)
    print(f"# {len(jax.local_devices())} CPU devices, batch {args.batch}, {args.steps} steps, "
          f"unrolled_physics.diff {'applied' if diff_applied else 'not applied'}")
    print(f"array carry:    {rate(args.batch, args.steps, args.repeats, unrolled=False):.3e} steps/s")
    if diff_applied:
        print(f"unrolled carry: {rate(args.batch, args.steps, args.repeats, unrolled=True):.3e} steps/s")


if __name__ == "__main__":
    main()
