"""``afcjax.unroll``: a function evaluated on split arrays gives the function's values (each rule, the physics
step on random states, its derivatives, whole walks), and split values stay split through the loop."""
import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import afcjax
from afcjax import unroll
from afcjax.physics import integrator
from afcjax.sim.initial import initial_state


def _on_split(fn):
    """``unrolled(fn)`` on split arguments, its results joined back (for one instance)."""
    return lambda *a: unroll.join(unroll.unrolled(fn)(*unroll.split_small(a)))


def _split_vmap(fn, *args):
    return jax.jit(jax.vmap(_on_split(fn)))(*args)


def _rules(x, m, k):
    """One of each kind of operation the interpreter handles: element-wise with size-1 broadcasting,
    reductions, products (one of integers accumulated in floats), data movement with known indices (an
    operation with several results among them) and with run-time ones, calls and a custom derivative."""
    col, row = x[:2, None], m[:1, :]
    return dict(
        broadcast=jnp.where(col > row, col * row, jnp.sin(col) - row),
        reductions=(jnp.sum(m, axis=0), jnp.max(m, axis=1), jnp.min(x), jnp.prod(x[:3])),
        products=(m @ x[:3], m @ m.T, jnp.einsum("ij,ij->i", m, m),
                  jax.lax.dot_general(jnp.arange(3) + k, jnp.arange(3) - k, (((0,), (0,)), ((), ())),
                                      preferred_element_type=x.dtype),
                  jax.lax.dot_general(x.astype(jnp.float32), x[::-1].astype(jnp.float32), (((0,), (0,)), ((), ())),
                                      preferred_element_type=x.dtype)),  # float32 entries summed in float64
        moves=(jnp.stack([x[1], x[0]]), jnp.concatenate([x[2:], x[:2]]), m.T.reshape(-1)[::2],
               x[jnp.array([3, 0, 3])], x.at[1].set(2.0 * x[2]), jnp.pad(x[:3], (1, 2)),
               jax.lax.dynamic_slice(x, (2,), (3,)), jnp.flip(m, 1), jnp.broadcast_to(x[:3], (2, 3)),
               jax.lax.unstack(m, axis=1), tuple(x[:2])),  # iterating: unstack from jax 0.11 on
        calls=(jax.jit(lambda a: jnp.clip(a, -0.5, 0.5) ** 2)(x), afcjax.physics.trig.cos(x)),
        traced_index=(x[k], x.at[k].set(3.0), jnp.take(x, jnp.stack([k, 5 - k]), mode="clip"), m[k % 2],
                      jax.lax.dynamic_slice(m, (k % 2, k), (1, 2))),  # known only at run time: by cases
        too_large=jnp.concatenate([x, x, x])[k],  # by a run-time index into 18 entries: the fallback
    )


def test_every_rule_gives_the_function_s_values(x64):
    key = jax.random.split(jax.random.PRNGKey(0), 2)
    x = jax.random.normal(key[0], (5, 6))
    m = jax.random.normal(key[1], (5, 2, 3))
    k = jnp.array([0, 3, 5, -1, 7])  # in range, wrapped (-1) and out of range (clamped, dropped)
    before = dict(unroll.fallback_counts)
    got = _split_vmap(_rules, x, m, k)
    ref = jax.vmap(_rules)(x, m, k)
    for path, a, b in zip(jax.tree_util.tree_leaves_with_path(ref), jax.tree.leaves(ref), jax.tree.leaves(got)):
        assert b.dtype == a.dtype, jax.tree_util.keystr(path)
        np.testing.assert_allclose(np.asarray(b), np.asarray(a), rtol=1e-14, atol=1e-15,
                                   err_msg=jax.tree_util.keystr(path))
    fallbacks = {name: n - before.get(name, 0) for name, n in unroll.fallback_counts.items()}
    assert {name: n for name, n in fallbacks.items() if n} == {"dynamic_slice": 1}, fallbacks


def test_results_come_back_split_when_small_and_as_arrays_otherwise():
    out = unroll.unrolled(lambda x: (x * 2.0, jnp.sum(x), jnp.zeros(40)))(unroll.Unrolled.of(jnp.arange(6.0)))
    assert isinstance(out[0], unroll.Unrolled) and out[0].shape == (6,)
    np.testing.assert_array_equal(np.asarray(out[0].array()), 2.0 * np.arange(6.0))
    assert not isinstance(out[1], unroll.Unrolled) and float(out[1]) == 15.0
    assert not isinstance(out[2], unroll.Unrolled) and out[2].shape == (40,)


def _random_steps(n: int, smooth: bool, seed: int = 0):
    """``n`` random physics-step inputs: a posture within +-0.1 rad and +-4 mm of standing (so that feet are
    pressed in, touching or in the air), velocities up to 1 m/s or rad/s, torques up to 20 N*m, and ground
    stiffness 3e4..6e5 N/m and damping 50..3200 N*s/m."""
    base = afcjax.WalkParams(afcjax.RobotParams(), afcjax.flat_ground(48e4, 100.0), afcjax.GaitParams())
    q_stand, _ = initial_state(base, afcjax.FixedGait().init(base)[0])
    keys = jax.random.split(jax.random.PRNGKey(seed), 5)
    q = q_stand + jax.random.uniform(keys[0], (n, 6), minval=-0.1, maxval=0.1) * jnp.array([1, 0.04, 1, 1, 1, 1])
    qd = jax.random.uniform(keys[1], (n, 6), minval=-1.0, maxval=1.0)
    tau = jax.random.uniform(keys[2], (n, 3), minval=-20.0, maxval=20.0)
    k = jnp.exp(jax.random.uniform(keys[3], (n,), minval=np.log(3e4), maxval=np.log(6e5)))
    c = jnp.exp(jax.random.uniform(keys[4], (n,), minval=np.log(50.0), maxval=np.log(3200.0)))
    terrain = afcjax.broadcast(base.terrain, n).replace(unit_stiffness=k[:, None], unit_damping=c[:, None])
    cfg = afcjax.SimConfig(contact_model="smooth" if smooth else "sharp")

    def step(q, qd, tau, terrain):
        new = integrator.step(integrator.Model(base.robot, terrain, cfg), integrator.State.of(q, qd),
                              integrator.Control(tau, jnp.zeros(2)))
        return new.q, new.qd, new.info.force

    return step, (q, qd, tau, terrain)


@pytest.mark.parametrize("smooth", [False, True], ids=["sharp", "smooth"])
def test_the_physics_step_on_split_arrays_is_the_step_on_1000_random_states(x64, smooth):
    step, args = _random_steps(1000, smooth)
    before = sum(unroll.fallback_counts.values())
    got = _split_vmap(step, *args)
    ref = jax.jit(jax.vmap(step))(*args)
    assert sum(unroll.fallback_counts.values()) == before  # nothing in the step is stacked back
    force = np.asarray(ref[2])
    assert (force[:, 0] > 0).any() and (force[:, 0] == 0).any()  # some feet pressed in, some not
    for name, a, b in zip(("q", "qd", "force"), ref, got):
        scale = np.max(np.abs(np.asarray(a)), axis=0)
        np.testing.assert_allclose(np.asarray(b), np.asarray(a), rtol=1e-11, atol=1e-12 * scale.max(), err_msg=name)


def test_derivatives_through_split_arrays_are_the_step_s(x64):
    """Forward and reverse mode of the step in every input, against the step's own (the custom sine and
    cosine derivatives are replaced by their primal's, the same for ``jnp.sin``)."""
    step, args = _random_steps(8, smooth=True, seed=1)
    q, qd, tau, terrain = args
    loss = lambda fn: lambda q, qd, tau, terrain: jnp.sum(fn(q, qd, tau, terrain)[1] ** 2)
    split = _on_split(step)
    ref = jax.jit(jax.vmap(jax.grad(loss(step), argnums=(0, 1, 2))))(*args)
    got = jax.jit(jax.vmap(jax.grad(loss(split), argnums=(0, 1, 2))))(*args)
    for a, b in zip(ref, got):
        np.testing.assert_allclose(np.asarray(b), np.asarray(a), rtol=1e-9, atol=1e-12)
    tangent = jnp.ones(6)
    jvp = lambda fn: jax.vmap(lambda q, qd, tau, terrain: jax.jvp(lambda v: fn(q, v, tau, terrain)[0], (qd,),
                                                                 (tangent,))[1])
    np.testing.assert_allclose(np.asarray(jax.jit(jvp(split))(*args)), np.asarray(jax.jit(jvp(step))(*args)),
                               rtol=1e-12, atol=1e-14)


def test_a_batch_walked_on_split_arrays_is_the_same_walks(x64):
    """Fig. 5's pothole walks with the literal preset (they fall in different ways and cycles) and one on NaN ground,
    with the loop on split arrays against the vector layout: statuses and cycles identical (the NaN walk's is
    NONFINITE, the others carry on), the rest to rounding."""
    from afcjax.paper import reproduce
    from afcjax.sim import status as st
    from afcjax.sim import walk as walk_module

    cases = [p for _, p in reproduce.fig5_cases((0.21, 0.27), preset="literal")]
    cases.append(cases[0].replace(terrain=cases[0].terrain.replace(
        unit_stiffness=jnp.full_like(cases[0].terrain.unit_stiffness, jnp.nan))))
    params = afcjax.stack(cases)
    run = afcjax.RunConfig(reproduce.controller("literal"), max_cycles=14, max_time=10.0)
    simulate = lambda unrolled: jax.jit(functools.partial(walk_module._simulate, run=run, start=None,
                                                          walks=walk_module.Walks(True, unrolled)))(params)
    ref, got = simulate(False), simulate(True)
    np.testing.assert_array_equal(got.status, ref.status)
    np.testing.assert_array_equal(got.cycles, ref.cycles)
    assert int(got.status[-1]) == st.NONFINITE
    assert len(set(np.asarray(ref.status[:-1]).tolist())) >= 2, ref.status
    # The sums' order differs (rounding, ~1e-16), and contact amplifies it over 14 cycles: measured 8e-9 of
    # a record's value (5e-12 m/s on a small speed), so the bound is 1e-9 of each leaf's largest value.
    for path, a, b in zip(jax.tree_util.tree_leaves_with_path(ref), jax.tree.leaves(ref), jax.tree.leaves(got)):
        a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
        scale = np.max(np.abs(a[np.isfinite(a)]), initial=1.0)
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-9 * scale, err_msg=jax.tree_util.keystr(path[0]))


def _scan_operands(params) -> tuple:
    """A ``scan`` equation's (number of constants, number of carry leaves): named in its parameters up to
    jax 0.10, and the sizes of the first two groups of its ``ft_in`` (the operands' structure) from 0.11 on."""
    if "num_consts" in params:
        return params["num_consts"], params["num_carry"]
    consts, carry, _ = params["ft_in"].unpack()
    return len(consts.vals), len(carry.vals)


def _chunk_loop_carries(closed_jaxpr) -> list:
    """The carry shapes of every ``scan`` in a jaxpr, nested ones included."""
    found = []

    def visit(jaxpr):
        for eqn in jaxpr.eqns:
            if eqn.primitive.name == "scan":
                n, n_carry = _scan_operands(eqn.params)
                found.append([tuple(v.aval.shape) for v in eqn.invars[n:n + n_carry]])
            for sub in jax.extend.core.jaxprs_in_params(eqn.params):
                visit(sub)

    visit(closed_jaxpr.jaxpr)
    return found


def test_walk_batch_splits_its_loop_from_the_threshold_on():
    """From ``trig.POLYNOMIAL_MIN_BATCH`` float32 walks on the CPU, the chunk loop carries q as (B,) arrays,
    not one (B, 6) array (traced only)."""
    from afcjax.physics import trig
    from afcjax.sim.walk import walk_batch

    if jax.default_backend() != "cpu":
        pytest.skip("the split layout is for CPU batches only")
    base = afcjax.WalkParams(afcjax.RobotParams(), afcjax.flat_ground(48e4, 100.0), afcjax.GaitParams())
    run = afcjax.RunConfig(max_cycles=2, max_time=0.05)
    for n, split in ((trig.POLYNOMIAL_MIN_BATCH - 1, False), (trig.POLYNOMIAL_MIN_BATCH, True)):
        carries = _chunk_loop_carries(jax.make_jaxpr(functools.partial(walk_batch, run=run))(afcjax.broadcast(base, n)))
        walk_loops = [shapes for shapes in carries if len(shapes) > 12]  # the chunks' and the steps' scans
        assert len(walk_loops) == 2, carries
        steps_split = [(n, 6) not in shapes and shapes.count((n,)) >= 12 for shapes in walk_loops]
        assert steps_split == [False, split], (n, walk_loops)  # the chunk scan's carry is never split
