"""afcjax.tune's building blocks without walks: the parameter box, the objectives' fall accounting, the
Floquet state reduction, and the optimisation loops on a quadratic."""
import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

import afcjax
from afcjax.physics import kinematics as kin
from afcjax.sim.records import WalkResult, empty_records
from afcjax.tune import floquet, objectives, optimize
from afcjax.tune.sensitivity import Direction, central_differences, derivatives
from afcjax.tune.problems import GAIT_AND_AFC
from afcjax.tune.space import Knob, ParameterSpace


def _params():
    return afcjax.WalkParams(afcjax.RobotParams(), afcjax.flat_ground(48e4, 100.0), afcjax.GaitParams(),
                             afcjax.AFCParams())


def test_space_round_trips_and_never_leaves_its_box():
    params = _params()
    z = GAIT_AND_AFC.encode(params)
    assert np.allclose(list(GAIT_AND_AFC.values(z).values()),
                       [0.40, 0.04, 8000.0, 300.0, 0.75, 0.16, 0.31, 0.18], rtol=1e-5)
    for extreme in (-50.0, 50.0):
        moved = GAIT_AND_AFC.apply(params, jnp.full(len(GAIT_AND_AFC.knobs), extreme))
        for knob in GAIT_AND_AFC.knobs:
            value = float(np.asarray(getattr(getattr(moved, knob.path.split(".")[0]), knob.path.split(".")[1])))
            assert knob.lo * (1 - 1e-6) <= value <= knob.hi * (1 + 1e-6)  # float32 rounding at a saturated end


def test_space_gradient_flows_into_a_leaf_broadcast_over_the_batch():
    space = ParameterSpace((Knob("terrain.unit_stiffness", 1e4, 1e6, log=True),))
    batch = afcjax.stack([_params(), _params()])
    grad = jax.grad(lambda z: jnp.sum(space.apply(batch, z).terrain.unit_stiffness))(jnp.zeros(1))
    assert np.isfinite(grad).all() and float(grad[0]) > 0


@pytest.mark.parametrize("knob, message", [(("gait.nope", 0.0, 1.0), "has no field 'nope'"),
                                           (("gait.com_height", 1.0, 0.5), "needs finite lo < hi")])
def test_bad_knobs_are_rejected_with_their_path(knob, message):
    with pytest.raises(afcjax.ParameterError, match=message):
        ParameterSpace((Knob(*knob),)).check(_params())


def test_missing_cycles_cost_one_each_and_pull_the_soft_minimum_to_zero():
    records = empty_records((4,), jnp.float32)._replace(u_f=jnp.array([0.6, 0.6, 0.0, 0.0]))
    result = WalkResult(1, 2, 1.0, records, None, None, 0.0, None, 10.0, 1.0, None, None)
    assert float(objectives.tracking_error(result, 0.6)) == pytest.approx(0.5)
    assert float(objectives.soft_min_speed(result, 0.01)) < 0.01
    assert float(objectives.cost_of_transport(result, afcjax.RobotParams())) == pytest.approx(
        10.0 / (afcjax.RobotParams().total_mass * 9.81), rel=1e-3)


def test_sensitivities_by_autodiff_and_differences_agree_on_a_known_function(x64):
    """f = k^2 c of each ground: d f / d log k = 2 f and d f / d log c = f; an additive direction d f / d k = 2 k c.
    Several difference steps at once give (B, D, S), one step (B, D)."""
    batch = afcjax.stack([afcjax.WalkParams(afcjax.RobotParams(), afcjax.flat_ground(k, c), afcjax.GaitParams())
                          for k, c in ((3e4, 200.0), (48e4, 51200.0))])
    f = lambda p: p.terrain.unit_stiffness[0] ** 2 * p.terrain.unit_damping[0]
    directions = [Direction("terrain.unit_stiffness", log=True), Direction("terrain.unit_damping", log=True),
                  Direction("terrain.unit_stiffness")]
    values, slopes = map(np.asarray, derivatives(f, batch, directions))
    k, c = (np.asarray(x)[:, 0] for x in (batch.terrain.unit_stiffness, batch.terrain.unit_damping))
    np.testing.assert_allclose(values, k ** 2 * c, rtol=1e-12)
    expected = np.stack([2 * values, values, 2 * k * c], axis=1)
    np.testing.assert_allclose(slopes, expected, rtol=1e-12)
    several = np.asarray(central_differences(f, batch, directions, (1e-4, 1e-6)))
    assert several.shape == (2, 3, 2)
    np.testing.assert_allclose(several[:, :, 0], expected, rtol=1e-6)
    # 1e-6 added to k = 4.8e5 is represented only to its float64 spacing, 5.8e-11: a 6e-5 relative step error
    np.testing.assert_allclose(several[:, :, 1], expected, rtol=2e-4)
    one = np.asarray(central_differences(f, batch, directions, 1e-4))
    np.testing.assert_allclose(one, several[:, :, 0], rtol=1e-12)


def test_floquet_reduction_puts_the_stance_foot_at_the_origin_and_mirrors_the_legs():
    q = jnp.array([0.3, 0.55, 0.2, -0.4, -0.1, -0.6])
    qd = jnp.arange(6.0)
    r = floquet.reduce(q, qd, kin.LEG_B)
    assert np.allclose(r[1:5], [-0.1, -0.6, 0.2, -0.4]) and np.allclose(r[7:], [4, 5, 2, 3])
    q2, _ = floquet.expand(afcjax.RobotParams(), floquet.reduce(q, qd, kin.LEG_A))
    assert float(kin.foot_positions(afcjax.RobotParams(), q2)[kin.LEG_A, 0]) == pytest.approx(0.0, abs=1e-6)


def test_both_optimisers_descend_a_quadratic_and_account_their_budget():
    target = jnp.array([1.0, -2.0])
    loss = lambda z: jnp.sum((z - target) ** 2)
    for mode in ("reverse", "forward"):
        trace = optimize.gradient_descent(jax.jit(optimize.value_and_gradient(loss, mode)), jnp.zeros(2),
                                          optax.adam(0.3), 40, steps_per_iteration=3.0)
        assert trace.best[-1] < 0.01 * trace.loss[0] and trace.budget[-1] == 120.0
    cma_trace = optimize.cma_es(optimize.over_candidates(loss), np.zeros(2), sigma0=1.0, popsize=6,
                                budget=600.0, steps_per_candidate=1.0)
    assert cma_trace.best[-1] < 0.01 * 5.0 and cma_trace.budget[-1] <= 600.0
    lines = []
    gradient, evolution = optimize.at_equal_budget(jax.jit(optimize.value_and_gradient(loss, "forward")), loss,
                                                   jnp.zeros(2), optimizer=optax.adam(0.3), iterations=10,
                                                   gradient_cost=4.0, steps_per_evaluation=2.0, popsize=4,
                                                   report=lines.append)
    assert gradient.budget[-1] == 80.0 and evolution.budget[-1] <= 80.0 < evolution.budget[-1] + 4 * 2.0
    assert len(lines) == len(gradient.loss) + len(evolution.loss)


def test_a_walk_continued_from_another_walks_end_with_its_controller_memory_is_the_same_walk():
    """``walk(start=(q, qd, command, policy_state))`` of a WalkResult's end state: what the Floquet map of
    the AFC closed loop (``floquet.AFC_MEMORY``) is built on."""
    with afcjax.float64():
        params = afcjax.WalkParams(afcjax.RobotParams(), afcjax.flat_ground(12e4, 800.0), afcjax.GaitParams(),
                                   afcjax.AFCParams())
        run = lambda n: afcjax.RunConfig(policy=afcjax.AFC(), max_cycles=n, max_time=0.5 * n + 1)
        whole = afcjax.walk(params, run(4))
        first = afcjax.walk(params, run(2))
        rest = afcjax.walk(params, run(2), start=(first.q, first.qd, first.command, first.policy_state))
        np.testing.assert_allclose(rest.records.u_f, whole.records.u_f[2:], rtol=1e-9)
        np.testing.assert_allclose(rest.records.x_fc, whole.records.x_fc[2:], rtol=1e-9)
        memory = floquet.memory_of(floquet.AFC_MEMORY, first.command, first.policy_state)
        assert memory.shape == (2,) and float(memory[0]) == float(first.command.final_com_x)
        # without the memory the AFC starts afresh, and the walk differs
        fresh = afcjax.walk(params, run(2), start=(first.q, first.qd))
        assert abs(float(fresh.records.x_fc[0]) - float(whole.records.x_fc[2])) > 1e-4
