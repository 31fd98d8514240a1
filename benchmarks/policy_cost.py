"""Cost of the high-level policies: AFC update and pothole-strategy update against one integration step.

    python benchmarks/policy_cost.py [--batches 1 1024] [--cycles 10] [--json OUT.json]

Two measurements per batch size, compile excluded, best of ``--repeats``:

1. per call, jitted and vmapped over the batch: one ``afcjax.step`` (physics with the
   gait's joint torques), one ``AFC.update`` and one ``PotholeStrategy.update`` on a real
   cycle record (the paper's claim: the strategy adds no computational cost over the AFC);
2. whole walks (``simulate_batch``, ``--cycles`` cycles, no potholes) with the fixed gait,
   the AFC and the strategy: the end-to-end price of the policy inside the walking loop,
   where the update sits in a ``lax.cond`` (executed as a select under ``vmap``).
"""
from __future__ import annotations

import argparse
import json
import platform

import jax
import jax.numpy as jnp

import afcjax
from afcjax.control import gait as gaitlib
from afcjax.control.strategy import PotholeStrategy, StrategyParams
from afcjax.physics import integrator
from afcjax.sim.stages import init_carry
from throughput import best_seconds  # same folder: run as python benchmarks/policy_cost.py


def _walk_params(policy_params):
    return afcjax.WalkParams(afcjax.RobotParams(), afcjax.flat_ground(48e4, 100.0), afcjax.GaitParams(), policy_params)


def per_call_seconds(batch: int, repeats: int, inner: int = 200) -> dict:
    """Seconds per instance and call of a physics step, an AFC update and a strategy update."""
    afc_params = _walk_params(afcjax.AFCParams())
    strategy_params = _walk_params(StrategyParams())
    record = afcjax.simulate(afc_params, afcjax.AFC(), max_cycles=3, max_time=3.0).records
    record = jax.tree.map(lambda x: x[1], record)  # one finished cycle
    cfg = afcjax.SimConfig()

    def repeat(fn):
        """``inner`` dependent calls fn(state, params) in a scan, so dispatch does not dominate."""
        return lambda state, p: jax.lax.scan(lambda c, _: (fn(c, p), None), state, None, length=inner)[0]

    carry = init_carry(afc_params, afcjax.RunConfig(afcjax.AFC(), max_cycles=3))

    def step(state, p):
        q, qd = state
        tau = gaitlib.joint_torques(p.robot, p.gait, carry.phase, q, qd)
        q1, qd1, _ = integrator.step(integrator.Model(p.robot, p.terrain, cfg), integrator.State.of(q, qd),
                                      integrator.Control(tau, jnp.zeros(2)))
        return (q1, qd1)

    def policy_update(policy):
        """Carry (policy state, u_f): each call's record depends on the last command, so XLA cannot
        hoist the update out of the loop."""
        def update(carry, p):
            state, u_f = carry
            command, state = policy.update(p, state, record._replace(u_f=u_f))
            return state, u_f + 1e-9 * (command.final_com_x - p.gait.final_com_x)
        return update

    out = {}
    state0 = (carry.q, carry.qd)
    cases = {
        "step": (step, state0, afc_params),
        "afc_update": (policy_update(afcjax.AFC()), (afcjax.AFC().init(afc_params)[1], record.u_f), afc_params),
        "afc_update_newton": (policy_update(afcjax.AFC(mode="exact")), (afcjax.AFC().init(afc_params)[1], record.u_f),
                              afc_params),
        "strategy_update": (policy_update(PotholeStrategy()), (PotholeStrategy().init(strategy_params)[1], record.u_f),
                            strategy_params),
    }
    for name, (fn, state, params) in cases.items():
        batched = jax.jit(jax.vmap(repeat(fn)))
        states, ps = afcjax.broadcast(state, batch), afcjax.broadcast(params, batch)
        out[name] = best_seconds(batched, states, ps, repeats=repeats) / (batch * inner)
    return out


def walk_seconds(batch: int, cycles: int, repeats: int) -> dict:
    """Seconds per walk of ``cycles`` cycles with each policy (no potholes)."""
    cases = {
        "fixed": (afcjax.FixedGait(), _walk_params(())),
        "afc": (afcjax.AFC(), _walk_params(afcjax.AFCParams())),
        "afc_newton": (afcjax.AFC(mode="exact"), _walk_params(afcjax.AFCParams())),
        "strategy": (PotholeStrategy(), _walk_params(StrategyParams())),
    }
    out = {}
    for name, (policy, params) in cases.items():
        batched = afcjax.broadcast(params, batch)
        fn = lambda p, policy=policy: afcjax.simulate_batch(p, policy, max_cycles=cycles, max_time=0.5 * cycles,
                                                           validate=False)
        out[name] = best_seconds(fn, batched, repeats=repeats) / batch
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--batches", type=int, nargs="+", default=[1, 1024])
    ap.add_argument("--cycles", type=int, default=10)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json", help="append results to this JSON-lines file")
    args = ap.parse_args()
    device = jax.devices()[0]
    info = {"device": f"{device.platform}:{getattr(device, 'device_kind', '')}",
            "cpu": platform.processor() or platform.machine(), "jax": jax.__version__}
    print(f"# {info}")
    rows = []
    for b in args.batches:
        calls = per_call_seconds(b, args.repeats)
        walks = walk_seconds(b, args.cycles, args.repeats)
        row = {"batch": b, **{f"{k}_s": v for k, v in calls.items()}, **{f"walk_{k}_s": v for k, v in walks.items()}}
        rows.append(row)
        print(f"batch {b}: per instance-call: step {calls['step'] * 1e6:.3g} us, AFC update "
              f"{calls['afc_update'] * 1e6:.3g} us (= {calls['afc_update'] / calls['step']:.3g} steps), strategy "
              f"update {calls['strategy_update'] * 1e6:.3g} us (= {calls['strategy_update'] / calls['step']:.3g} steps); AFC with "
              f"Newton solves {calls['afc_update_newton'] * 1e6:.3g} us")
        print(f"batch {b}: per walk of {args.cycles} cycles: fixed {walks['fixed'] * 1e3:.3g} ms, AFC "
              f"{walks['afc'] * 1e3:.3g} ms ({walks['afc'] / walks['fixed']:.3g} x), strategy "
              f"{walks['strategy'] * 1e3:.3g} ms ({walks['strategy'] / walks['afc']:.3g} x AFC); AFC with Newton solves "
              f"{walks['afc_newton'] * 1e3:.3g} ms", flush=True)
    if args.json:
        with open(args.json, "a") as fh:
            fh.write(json.dumps({**info, "rows": rows}) + "\n")


if __name__ == "__main__":
    main()
