"""``walk_batch`` (the loop's branches at the batch level) against ``vmap(walk)``, and batches split over
several CPU devices (``use_cpu_cores``)."""
import functools
import json
import os
import subprocess
import sys
import textwrap

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import afcjax
from afcjax.paper import reproduce
from afcjax.sim.batch import use_cpu_cores
from afcjax.sim.walk import walk, walk_batch

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _mixed_batch():
    """AFC walks that land at different times (three grounds, two speeds), and Fig. 5's pothole walks at two
    widths with the literal preset (its walks fall at different cycles), so that some
    steps book touchdowns for part of the batch only."""
    robot, gait = afcjax.RobotParams(), afcjax.GaitParams()
    afc = [afcjax.WalkParams(robot, afcjax.flat_ground(k, c), gait, afcjax.AFCParams(desired_speed=u))
           for k, c in ((48e4, 100.0), (3e4, 200.0), (12e4, 3200.0)) for u in (0.45, 0.6)]
    return afcjax.stack(afc), afcjax.stack([p for _, p in reproduce.fig5_cases((0.21, 0.27), preset="literal")])


@pytest.mark.parametrize("case", ["afc", "potholes"])
def test_a_batch_walks_each_walk_as_vmap_of_walk_does(x64, case):
    afc, holes = _mixed_batch()
    params, policy = (afc, afcjax.AFC()) if case == "afc" else (holes, reproduce.controller("literal"))
    run = afcjax.RunConfig(policy, max_cycles=14, max_time=10.0)
    ref = jax.jit(jax.vmap(functools.partial(walk, run=run)))(params)
    got = jax.jit(functools.partial(walk_batch, run=run))(params)
    np.testing.assert_array_equal(got.status, ref.status)
    np.testing.assert_array_equal(got.cycles, ref.cycles)
    if case == "potholes":  # walks end in different ways and cycles, so the batch has both branches in its steps
        assert len(set(np.asarray(ref.status).tolist())) >= 2 and len(set(np.asarray(ref.cycles).tolist())) >= 2, ref
    # Not bit for bit: XLA fuses the touchdown branch differently inside the batch-level cond
    # (float64: ~1e-14 relative, float32: ~1e-5 over 8-14 cycles; statuses and cycle counts identical).
    for path, a, b in zip(jax.tree_util.tree_leaves_with_path(ref), jax.tree.leaves(ref), jax.tree.leaves(got)):
        np.testing.assert_allclose(np.asarray(b), np.asarray(a), rtol=1e-9, atol=1e-12,
                                   err_msg=jax.tree_util.keystr(path[0]))


def test_use_cpu_cores_after_jax_started_names_the_count_in_force():
    jnp.zeros(1).block_until_ready()
    with pytest.raises(RuntimeError, match="already started with 1 CPU devices"):
        use_cpu_cores(3)
    assert use_cpu_cores(len(jax.devices("cpu"))) == len(jax.devices("cpu"))  # the count in force is fine
    assert use_cpu_cores() == len(jax.devices("cpu"))  # the default keeps it


def test_a_batch_split_over_two_cpu_devices_gives_the_same_walks():
    """Five walks (padded to six) on two CPU devices against one device, in a fresh process."""
    script = textwrap.dedent("""
        import json, sys, numpy as np, jax, afcjax
        from afcjax.sim.batch import use_cpu_cores
        use_cpu_cores(int(sys.argv[1]))
        jax.config.update("jax_enable_x64", True)
        from afcjax.paper import reproduce
        params = afcjax.stack([p for _, p in reproduce.fig5_cases((0.21, 0.27), preset="literal")][:5])
        r = afcjax.simulate_batch(params, reproduce.controller("literal"), max_cycles=14, max_time=10.0)
        print(json.dumps([len(jax.devices()), np.asarray(r.status).tolist(), np.asarray(r.records.u_f).tolist()]))
    """)
    outs = []
    for n in (1, 2):
        done = subprocess.run([sys.executable, "-c", script, str(n)], capture_output=True, text=True, cwd=ROOT,
                              timeout=600, env={**os.environ, "JAX_PLATFORMS": "cpu"})
        assert done.returncode == 0, done.stderr[-2000:]
        n_dev, status, uf = json.loads(done.stdout.strip().splitlines()[-1])
        assert n_dev == n
        outs.append((status, np.array(uf, dtype=float)))
    assert outs[0][0] == outs[1][0]
    np.testing.assert_allclose(outs[1][1], outs[0][1], rtol=1e-9, atol=1e-12)
