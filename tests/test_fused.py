"""``afcjax.fused.fused_scan``: many steps in one Pallas kernel give the steps' values (interpreted on the
CPU: the physics on 1,000 random states, a generic step with tiles, integers and padding), the physics
kernel lowers to Triton for a GPU, and a step the kernel cannot hold is rejected with its operations named."""
import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from afcjax.fused import fused_scan
from test_unroll import _random_steps


def _loop(step, n_steps):
    """The reference: ``n_steps`` of ``step`` per instance, as a ``fori_loop`` under ``vmap``."""
    return jax.jit(jax.vmap(lambda p, c: jax.lax.fori_loop(0, n_steps, lambda _, cc: step(p, cc), c)))


def _physics(n: int, smooth: bool):
    """The physics step on ``_random_steps``' states as ``step(params, carry)``: ground and torques fixed,
    (q, qd) stepped."""
    step, (q, qd, tau, terrain) = _random_steps(n, smooth)
    return (lambda p, c: step(c[0], c[1], p[1], p[0])[:2]), (terrain, tau), (q, qd)


def test_the_physics_fused_is_the_physics_stepped_on_1000_random_states(x64):
    """The sharp contact model (the default); both models' operations are checked on split values in
    test_unroll, and the smooth one's in the kernel by benchmarks/prototypes/fused_on_gpu.py."""
    step, params, carry = _physics(1000, smooth=False)  # 1000: padded to 8 blocks of 128
    got = jax.jit(lambda p, c: fused_scan(step, p, c, 4))(params, carry)
    ref = _loop(step, 4)(params, carry)
    for name, a, b in zip(("q", "qd"), ref, got):
        scale = np.max(np.abs(np.asarray(a)))
        np.testing.assert_allclose(np.asarray(b), np.asarray(a), rtol=1e-11, atol=1e-12 * scale, err_msg=name)


def test_tiles_integers_and_padding_come_back_in_place(x64):
    """A step with a per-instance table of 32 entries (a tile, not split), an integer counter and a state
    of 1 and of 3 entries, on a batch of 5 (padded to one block of 8). It unstacks the state, as iterating
    over an array does from jax 0.11 on (the fused walk's failure on jax 0.11.2 before ``unstack`` had a
    rule)."""
    def step(p, c):
        x, v, n = c
        reversed_v = jnp.stack(jax.lax.unstack(v)[::-1])  # an operation of several results
        return x + p["gain"] * jnp.sum(p["table"] * v[0]), reversed_v * 0.5 + x, n + 1

    key = jax.random.split(jax.random.PRNGKey(3), 3)
    params = {"gain": jax.random.normal(key[0], (5,)), "table": jax.random.normal(key[1], (5, 32))}
    carry = (jax.random.normal(key[2], (5, 1)), jnp.ones((5, 3)), jnp.zeros(5, jnp.int32))
    got = fused_scan(step, params, carry, 7, block=8)
    ref = _loop(step, 7)(params, carry)
    for a, b in zip(ref, got):
        assert b.shape == a.shape and b.dtype == a.dtype
        np.testing.assert_allclose(np.asarray(b), np.asarray(a), rtol=1e-13)
    assert np.asarray(got[2]).tolist() == [7] * 5


def test_the_physics_kernel_lowers_to_triton_for_a_gpu():
    """Cross-platform lowering on the CPU (no GPU needed): every operation of the step has a Triton lowering
    rule, and the kernel is one Triton call. (Compiling its Triton IR to GPU code happens on a GPU only.) The
    target is an abstract H100: from jax 0.11 on, the Triton lowering asks the device for its compute
    capability, and there is none on the CPU."""
    from jax.sharding import AbstractDevice, AbstractMesh, AxisType

    step, params, carry = _physics(256, smooth=False)
    h100 = AbstractMesh((1,), ("batch",), axis_types=(AxisType.Auto,),
                        abstract_device=AbstractDevice(device_kind="NVIDIA H100", num_cores=None, platform="gpu"))
    with jax.sharding.use_abstract_mesh(h100):
        lowered = jax.jit(lambda p, c: fused_scan(step, p, c, 10, interpret=False)).trace(params, carry).lower(
            lowering_platforms=("cuda",))
    calls = re.findall(r"custom_call @([\w$.]+)", lowered.as_text())
    assert calls == ["__gpu$xla.gpu.triton"], calls


def test_a_step_the_kernel_cannot_hold_is_rejected_with_its_operations_named():
    def step(p, c):  # indexing into 20 split entries at run time needs them stacked
        return c + jnp.concatenate([c, c, c, c, c])[p]

    with pytest.raises(ValueError, match="dynamic_slice"):
        fused_scan(step, jnp.zeros(4, jnp.int32), jnp.ones((4, 4)), 2, block=4)
    with pytest.raises(ValueError, match="block: expected a power of two, got 96"):
        fused_scan(lambda p, c: c, jnp.zeros(4), jnp.ones(4), 2, block=96)


def test_walks_with_fused_kernels_are_the_walks(x64):
    """Fixed-gait walks with ``RunConfig.fused_kernels`` (interpreted) against the scan: one completes 3
    cycles, one steps into a pothole, one is on NaN ground; statuses and cycles identical, the rest to
    rounding. (All of Fig. 5's batch, 72 walks with the pothole strategy over 14 cycles, agreed the same
    way, statuses and cycles identical: benchmarks/prototypes/fused_on_gpu.py, RESULTS.md session 19.)"""
    import functools

    import afcjax
    from afcjax.sim import status as st
    from afcjax.sim import walk as walk_module

    walk = lambda k, pothole: afcjax.WalkParams(afcjax.RobotParams(), afcjax.ground([0.0], [k], [200.0], [pothole]),
                                                afcjax.GaitParams())
    nan = walk(48e4, (50.0, 0.3))
    nan = nan.replace(terrain=nan.terrain.replace(unit_stiffness=jnp.full_like(nan.terrain.unit_stiffness, jnp.nan)))
    params = afcjax.stack([walk(48e4, (50.0, 0.3)), walk(48e4, (0.25, 0.5)), nan])
    run = afcjax.RunConfig(max_cycles=3, max_time=3.0)
    simulate = lambda fused: jax.jit(functools.partial(
        walk_module._simulate, run=run, start=None, walks=walk_module.Walks(True, fused=fused)))(params)
    ref, got = simulate(False), simulate(True)
    assert np.asarray(ref.status).tolist() == [st.COMPLETED, st.FOOT_IN_POTHOLE, st.NONFINITE], ref.status
    np.testing.assert_array_equal(got.status, ref.status)
    np.testing.assert_array_equal(got.cycles, ref.cycles)
    # the kernel and XLA order some sums differently (rounding, ~1e-16), and contact amplifies it over the
    # cycles (measured up to 9e-11 of a leaf's scale on Fig. 5's walks over 14 cycles); test_unroll's bound
    for path, a, b in zip(jax.tree_util.tree_leaves_with_path(ref), jax.tree.leaves(ref), jax.tree.leaves(got)):
        a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
        scale = np.max(np.abs(a[np.isfinite(a)]), initial=1.0)
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-9 * scale, err_msg=jax.tree_util.keystr(path[0]))


def test_fused_kernels_is_checked_at_the_boundary():
    import afcjax
    from afcjax.validation import ParameterError

    with pytest.raises(ParameterError, match="fused_kernels must be True or False; got 1"):
        afcjax.RunConfig(fused_kernels=1)
    params = afcjax.WalkParams(afcjax.RobotParams(), afcjax.flat_ground(48e4, 100.0), afcjax.GaitParams())
    with pytest.raises(ParameterError, match="fused_kernels: the fused kernels run batches"):
        afcjax.walk(params, afcjax.RunConfig(fused_kernels=True))
