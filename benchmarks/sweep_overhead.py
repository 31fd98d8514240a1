"""What ``afcjax sweep`` costs beyond its simulations: end-to-end walks/s against ``simulate_batch`` alone.

    python benchmarks/sweep_overhead.py SPEC [--max-walks N] [--chunk-size C] [--cpu-devices D]

Plans SPEC as the sweep does, then, with the compiled program warm (one chunk run first, untimed):
- ``direct``: ``simulate_batch`` on every chunk's padded batch, results fetched to the host (the
  simulations alone, which is all a user of the batch API would pay);
- ``sweep``: ``run_sweep`` of the same walks into a fresh folder, end to end (planning, padding, the
  simulations, outcome rows, Parquet chunks and manifest writes), with its stages timed.
Prints walks/s of both and their ratio (issue 16: the sweep should reach >= 90 % of direct).
"""
from __future__ import annotations

import argparse
import os
import tempfile
import time

import afcjax

if __name__ == "__main__":  # before the first JAX computation
    _devices = argparse.ArgumentParser(add_help=False)
    _devices.add_argument("--cpu-devices", type=int, default=None)
    afcjax.use_cpu_cores(_devices.parse_known_args()[0].cpu_devices)

import jax  # noqa: E402
import numpy as np  # noqa: E402

from afcjax.physics.config import SimConfig  # noqa: E402
from afcjax.sweep import run as sweep_run  # noqa: E402
from afcjax.sweep.plan import compiled_size, default_chunk_size, make_plan  # noqa: E402
from afcjax.sweep.spec import load as load_spec  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("spec")
    ap.add_argument("--max-walks", type=int, default=None)
    ap.add_argument("--chunk-size", type=int, default=None)
    ap.add_argument("--cpu-devices", type=int, default=None, help="XLA CPU devices (default: every core)")
    args = ap.parse_args()
    spec = load_spec(args.spec)
    n = spec.n_walks if args.max_walks is None else min(spec.n_walks, args.max_walks)
    chunk_size = args.chunk_size or default_chunk_size(n)
    t0 = time.perf_counter()
    plan = make_plan(spec, chunk_size, args.max_walks, 1)
    plan_s = time.perf_counter() - t0
    cfg = SimConfig(dt=spec.dt, contact_model=spec.contact_model, contact_onset=spec.contact_onset)
    n_dev = len(jax.local_devices())

    def direct(chunk):
        host = plan.batches[chunk.index]
        pad = compiled_size(plan.chunk_size, n_dev) - len(chunk.walks)
        batch = jax.tree.map(lambda x: np.concatenate([x, np.repeat(x[-1:], pad, axis=0)]), host)
        result = afcjax.simulate_batch(batch, plan.policies[chunk.group], cfg, max_cycles=spec.max_cycles,
                                       max_time=spec.max_time, validate=False)
        return jax.device_get(result)

    print(f"# {jax.devices()[0].platform} x {n_dev}, jax {jax.__version__}; {plan.n_walks} walks, "
          f"{len(plan.chunks)} chunks of {plan.chunk_size} (compiled {compiled_size(plan.chunk_size, n_dev)}), "
          f"{plan.n_groups} program(s); planned in {plan_s:.2f} s", flush=True)
    seen = set()
    for chunk in plan.chunks:  # compile every program once, untimed
        if chunk.group not in seen:
            direct(chunk)
            seen.add(chunk.group)
    t0 = time.perf_counter()
    for chunk in plan.chunks:
        direct(chunk)
    direct_s = time.perf_counter() - t0
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "sweep")
        t0 = time.perf_counter()
        manifest = sweep_run.run_sweep(spec, out, chunk_size=chunk_size, max_walks=args.max_walks,
                                       progress=open(os.devnull, "w"))
        sweep_s = time.perf_counter() - t0
    session = manifest["sessions"][-1]
    print(f"direct (simulate_batch of every chunk): {direct_s:8.2f} s  {plan.n_walks / direct_s:9.1f} walks/s")
    print(f"sweep end to end:                       {sweep_s:8.2f} s  {plan.n_walks / sweep_s:9.1f} walks/s "
          f"(of which planning {session['plan_s']:.2f} s, the chunk loop {session['wall_s']:.2f} s)")
    print(f"sweep / direct: {direct_s / sweep_s:.3f}")


if __name__ == "__main__":
    main()
