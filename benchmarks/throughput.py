"""Integration steps per second: afcjax's step and walking loop, and MuJoCo MJX, same batch and dt.

    python benchmarks/throughput.py --batches single 1 64 1024 16384 [--mjx] [--mujoco] [--vmap-walk] [--fused]
                                    [--cpu-devices N] [--steps 2000] [--json OUT.json]

On the CPU the batch is split over ``--cpu-devices`` XLA devices (default: every core,
``afcjax.sim.batch.use_cpu_cores``), as ``simulate_batch`` and the command-line tools do; the
``single`` row is one walk on one device.

Three rates per batch size (instance-steps per second, compile excluded, best of ``--repeats``).
A batch of N is ``jax.vmap`` over N instances (N = 1 included); ``single`` is one simulation without
``vmap`` (``jax.jit`` of the one-instance function, ``afcjax.simulate`` for the walk, MJX likewise),
which is what one walk costs a user: under ``vmap`` every ``lax.cond`` runs both branches, and MJX
loses ~2.7x at batch 1 to that (3.3e3 vs 8.9e3 steps/s on the 2-core CPU).
- ``physics``: one ``afcjax.step`` per instance per step (closed-form mass matrix and bias forces,
  implicit 3-pass contact solve, joint PD torques holding a posture on compliant ground), no walking
  logic; laid out and with sine and cosine as ``walk_batch`` would trace them for the batch
  (``afcjax.sim.walk.vector_batch``: from 128 float32 walks per CPU device the state carried as its
  entries through ``afcjax.unroll.unrolled`` and the vectorising polynomials of ``afcjax.physics.trig``);
- ``walk``: the full walking loop (gait controller, events, records, status): ``afcjax.simulate_batch``
  (``walk_batch`` over the local devices);
- ``physics_fused`` and ``walk_fused`` (the two ``fused`` columns), if ``--fused``: the same steps with the
  state in registers over many steps of one Pallas kernel (``afcjax.fused``): the physics as one kernel of
  ``--steps`` steps, the walk with ``RunConfig.fused_kernels`` (the ordinary steps in kernels, touchdowns in
  XLA). Off a GPU the kernels are interpreted (``"fused": "interpreted"`` in the header and the JSON): a
  check that the rows run, not a speed;
- ``walk_vmap``: the same walks as ``jax.vmap(walk)`` on one device, if ``--vmap-walk`` (the loop before
  session 11: its touchdown bookkeeping runs in every step under ``vmap``);
- ``mjx``: ``mujoco.mjx.step`` on the equivalent MJCF biped (``afcjax.mjx.bench``), if ``--mjx``;
- ``mujoco``: plain MuJoCo (C, float64) with ``mujoco.rollout`` over ``--threads`` (default: every core),
  one model per world, the posture hold as position servos in C, if ``--mujoco``: the engine a CPU user
  would pick. The table's ratios are physics / mujoco and walk / mujoco of the same run.
Results are printed as a table with the device and appended as JSON if ``--json`` is given.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import time

import functools

import afcjax
from afcjax.sim.batch import over_local_devices, use_cpu_cores

if __name__ == "__main__":  # before the first JAX computation
    _devices = argparse.ArgumentParser(add_help=False)
    _devices.add_argument("--cpu-devices", type=int, default=None)
    use_cpu_cores(_devices.parse_known_args()[0].cpu_devices)

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

from afcjax import unroll  # noqa: E402
from afcjax.fused import fused_scan  # noqa: E402
from afcjax.physics import integrator, trig  # noqa: E402
from afcjax.sim.initial import initial_state  # noqa: E402
from afcjax.sim.walk import vector_batch, walk  # noqa: E402


def best_seconds(fn, *args, repeats: int) -> float:
    jax.block_until_ready(fn(*args))  # compile and warm up
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        best = min(best, time.perf_counter() - t0)
    return best


def _params(batch: int):
    base = afcjax.WalkParams(afcjax.RobotParams(), afcjax.flat_ground(48e4, 100.0), afcjax.GaitParams())
    params = afcjax.broadcast(base, batch)
    k = jnp.linspace(3e4, 6e5, batch)[:, None]
    return base, params.replace(terrain=params.terrain.replace(unit_stiffness=k))


SINGLE = "single"  # --batches token: one instance, no vmap


def _size(batch) -> int:
    return 1 if batch == SINGLE else int(batch)


def _posture_hold(base, dt: float):
    """The physics rows' step of one instance, ``step(p, (q, qd)) -> (q, qd)`` (joint PD torques holding the
    standing posture, one ``integrator.step``), and its start (standing, 0.1 m/s forward)."""
    cfg = afcjax.SimConfig(dt=dt)
    q0, _ = initial_state(base, afcjax.FixedGait().init(base)[0])
    joints = lambda x: jnp.stack([x[4] - x[2], x[3], x[5]])

    def step(p, state):
        q, qd = state
        tau = -200.0 * (joints(q) - joints(q0)) - 10.0 * joints(qd)
        q1, qd1, _ = integrator.step(integrator.Model(p.robot, p.terrain, cfg), integrator.State.of(q, qd),
                                      integrator.Control(tau, jnp.zeros(2)))
        return q1, qd1

    return step, (q0, jnp.zeros(6).at[0].set(0.1))


def physics_rate(batch, n_steps: int, repeats: int, dt: float = 1e-4) -> float:
    base, params = _params(_size(batch))
    hold, start0 = _posture_hold(base, dt)

    def one(p, unrolled: bool = False):
        step, start = (lambda q, qd: hold(p, (q, qd))), start0
        if unrolled:  # the state carried as its entries, as walk_batch's loop carries it (afcjax.unroll)
            step, start = unroll.unrolled(step), unroll.split_small(start)
        final = jax.lax.scan(lambda carry, _: (step(*carry), None), start, None, length=n_steps)[0]
        return unroll.join(final)

    if batch == SINGLE:
        return n_steps / best_seconds(jax.jit(one), base, repeats=repeats)

    def batch_of_walks(p):  # the layout and the sine and cosine ``walk_batch`` would trace for this batch
        vector = vector_batch(p)
        with trig.polynomial(vector):
            return jax.vmap(lambda pp: one(pp, vector))(p)

    return _size(batch) * n_steps / best_seconds(jax.jit(over_local_devices(batch_of_walks)), params,
                                                 repeats=repeats)


def fused_physics_rate(batch, n_steps: int, repeats: int, dt: float = 1e-4) -> float | None:
    """The physics row's steps as one Pallas kernel per block of instances, all ``n_steps`` in the kernel
    (``afcjax.fused.fused_scan``; interpreted off a GPU); None for ``single`` (the kernel runs batches)."""
    if batch == SINGLE:
        return None
    base, params = _params(_size(batch))
    hold, start = _posture_hold(base, dt)
    start = jax.tree.map(lambda x: jnp.broadcast_to(x, (_size(batch),) + x.shape), start)
    fn = jax.jit(lambda p, s: fused_scan(hold, p, s, n_steps))  # the gait leaves, unused, stay out of the kernel
    return _size(batch) * n_steps / best_seconds(fn, params, start, repeats=repeats)


def walk_rate(batch, n_steps: int, repeats: int, dt: float = 1e-4, fused: bool = False) -> float | None:
    """The walk row; with ``fused``, the ordinary steps in Pallas kernels (``RunConfig.fused_kernels``;
    interpreted off a GPU), None for ``single``."""
    if fused and batch == SINGLE:
        return None
    base, params = _params(_size(batch))
    options = dict(cfg=afcjax.SimConfig(dt=dt), max_cycles=1000, max_time=n_steps * dt, validate=False)
    if batch == SINGLE:
        fn = lambda p: afcjax.simulate(p, **options)
    else:
        fn = lambda p: afcjax.simulate_batch(p, fused_kernels=fused, **options)
    return _size(batch) * n_steps / best_seconds(fn, base if batch == SINGLE else params, repeats=repeats)


def walk_vmap_rate(batch, n_steps: int, repeats: int, dt: float = 1e-4) -> float:
    _, params = _params(_size(batch))
    run = afcjax.RunConfig(sim=afcjax.SimConfig(dt=dt), max_cycles=1000, max_time=n_steps * dt)
    fn = jax.jit(jax.vmap(functools.partial(walk, run=run)))  # one device: the default one
    return _size(batch) * n_steps / best_seconds(fn, params, repeats=repeats)


def mjx_rate(batch, n_steps: int, repeats: int, dt: float = 1e-4) -> float:
    from afcjax.mjx.bench import mjx_steps_per_second

    return mjx_steps_per_second(_size(batch), n_steps, dt=dt, repeats=repeats, vmap=batch != SINGLE)


def mujoco_rate(batch, n_steps: int, repeats: int, threads: int, dt: float = 1e-4) -> float:
    from afcjax.mjx.bench import mujoco_steps_per_second

    return mujoco_steps_per_second(_size(batch), n_steps, dt=dt, threads=1 if batch == SINGLE else threads,
                                   repeats=repeats)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    batch = lambda v: v if v == SINGLE else int(v)
    ap.add_argument("--batches", type=batch, nargs="+", default=[SINGLE, 64, 1024], help="sizes, or 'single' (no vmap)")
    ap.add_argument("--steps", type=int, default=2000, help="integration steps per timed call")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--mjx", action="store_true", help="also time MuJoCo MJX")
    ap.add_argument("--mujoco", action="store_true", help="also time plain MuJoCo (C) with mujoco.rollout")
    ap.add_argument("--threads", type=int, default=os.cpu_count(), help="mujoco.rollout threads (default: cores)")
    ap.add_argument("--skip-walk", action="store_true")
    ap.add_argument("--fused", action="store_true",
                    help="also time the physics and the walk with their steps in Pallas kernels (interpreted "
                         "off a GPU: a check, not a speed)")
    ap.add_argument("--vmap-walk", action="store_true", help="also time jax.vmap(walk) on one device (the old loop)")
    ap.add_argument("--cpu-devices", type=int, default=None, help="XLA CPU devices (default: every core)")
    ap.add_argument("--json", help="append results to this JSON-lines file")
    args = ap.parse_args()
    device = jax.devices()[0]
    info = {
        "device": f"{device.platform}:{getattr(device, 'device_kind', '')}",
        "cpu": platform.processor() or platform.machine(),
        "jax": jax.__version__,
        "x64": bool(jax.config.jax_enable_x64),
        "steps": args.steps,
        "devices": len(jax.local_devices()),
    }
    if args.fused:
        info["fused"] = "compiled" if jax.default_backend() == "gpu" else "interpreted"
    print(f"# {info}")
    print(f"{'batch':>7} {'physics steps/s':>16} {'fused':>10} {'walk steps/s':>14} {'fused':>10} {'walk_vmap':>10} "
          f"{'mjx steps/s':>13} "
          f"{'mujoco steps/s':>15} {'physics/mjx':>12} {'physics/mujoco':>15} {'walk/mujoco':>12}")
    rows = []
    fmt = lambda v: f"{v:.3g}" if v else "-"
    ratio = lambda a, b: f"{a / b:.3g}" if a and b else "-"
    for b in args.batches:
        row = {"batch": b, "physics": physics_rate(b, args.steps, args.repeats)}
        row["physics_fused"] = fused_physics_rate(b, args.steps, args.repeats) if args.fused else None
        row["walk"] = None if args.skip_walk else walk_rate(b, args.steps, args.repeats)
        row["walk_fused"] = walk_rate(b, args.steps, args.repeats, fused=True) if args.fused else None
        row["walk_vmap"] = walk_vmap_rate(b, args.steps, args.repeats) if args.vmap_walk and b != SINGLE else None
        row["mjx"] = mjx_rate(b, args.steps, args.repeats) if args.mjx else None
        row["mujoco"] = mujoco_rate(b, args.steps, args.repeats, args.threads) if args.mujoco else None
        row["mujoco_threads"] = (1 if b == SINGLE else args.threads) if args.mujoco else None
        print(f"{str(b):>7} {fmt(row['physics']):>16} {fmt(row['physics_fused']):>10} {fmt(row['walk']):>14} "
              f"{fmt(row['walk_fused']):>10} {fmt(row['walk_vmap']):>10} {fmt(row['mjx']):>13} "
              f"{fmt(row['mujoco']):>15} {ratio(row['physics'], row['mjx']):>12} "
              f"{ratio(row['physics'], row['mujoco']):>15} {ratio(row['walk'], row['mujoco']):>12}", flush=True)
        rows.append(row)
    if args.json:
        with open(args.json, "a") as fh:
            fh.write(json.dumps({**info, "rows": rows}) + "\n")


if __name__ == "__main__":
    main()
