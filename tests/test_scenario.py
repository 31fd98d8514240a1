"""Scenarios: presets from the tables, pothole placement and its rules, the random generator, a walk."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import afcjax
from afcjax.paper import generator as tg
from afcjax.paper import scenario as sc
from afcjax.physics.params import check_reach
from afcjax.sim import status as st

L = 0.18
M = 0.01  # default margin


def test_presets_have_the_table_unit_starts_and_pothole_positions():
    assert {"table5-6-7", "table5-8-9"} <= set(sc.list_presets())  # the paper's pairings (and the cross ones)
    s = sc.preset("table5-6-7")
    t = s.terrain.validate()
    starts = [1, 2, 5, 8, 9, 11, 14, 17, 19, 20, 24, 33, 41, 45, 51]
    assert t.basis == "step" and t.n_units == sc.N_UNITS and t.n_potholes == sc.N_POTHOLES
    np.testing.assert_array_equal(np.asarray(t.unit_start)[: len(starts)], starts)
    at24 = starts.index(24)  # Table 5 row 6 (from step 19) and Table 6 row 6 (printed out of order)
    assert float(t.unit_stiffness[at24]) == pytest.approx(2.287e5)
    assert float(t.unit_damping[at24]) == pytest.approx(0.957e5)
    steps = np.array([5, 9, 14, 19, 24, 28, 33, 37])
    widths = np.array([0.21, 0.20, 0.26, 0.24] * 2)
    np.testing.assert_array_equal(np.asarray(s.pothole_step), steps)
    np.testing.assert_allclose(np.asarray(s.pothole_width), widths, rtol=1e-6)
    np.testing.assert_allclose(np.asarray(t.pothole_end), steps * L - M, atol=1e-6)  # far edge margin before foothold P
    np.testing.assert_allclose(np.asarray(t.pothole_start), steps * L - M - widths, atol=1e-6)
    assert int(s.stop) == 37


def test_preset_options_reach_the_terrain():
    printed, slip = sc.preset("table5-8-9"), sc.preset("table5-8-9", damping_unit="slip")
    np.testing.assert_allclose(
        np.asarray(printed.terrain.unit_damping), 100 * np.asarray(slip.terrain.unit_damping), rtol=1e-6
    )
    np.testing.assert_array_equal(np.asarray(printed.pothole_step)[:8], [5, 10, 14, 18, 22, 27, 31, 35])
    dropped = sc.preset("table5-6-7", order="drop").terrain
    assert 24 not in np.asarray(dropped.unit_start).tolist()  # Table 6 row 6 dropped; row 10 goes on
    assert float(dropped.unit_damping[-1]) == pytest.approx(4.543e5)
    with pytest.raises(afcjax.ParameterError, match="preset must be one of"):
        sc.preset("table5-7-9")  # Table 7 is a pothole table, not a damping one


def test_scenarios_of_every_kind_stack():
    batch = afcjax.stack([sc.preset("table5-6-7"), sc.preset("table5-8-9"), sc.fig5(0.27), tg.random_scenario(0)])
    assert batch.terrain.unit_start.shape == (4, sc.N_UNITS)
    assert batch.pothole_step.shape == batch.terrain.pothole_start.shape == (4, sc.N_POTHOLES)
    batch.terrain.validate()


def test_fig5_and_takeoff_anchor():
    t = sc.fig5(0.20, step=3).terrain
    assert float(t.unit_stiffness[0]) == 48e4 and float(t.unit_damping[0]) == 100.0
    assert float(t.pothole_start[0]) == pytest.approx(3 * L - M - 0.20)
    take = sc.fig5(0.20, step=3, placement=sc.Placement(anchor="takeoff")).terrain
    assert float(take.pothole_start[0]) == pytest.approx(2 * L + M)
    assert float(take.pothole_end[0]) == pytest.approx(2 * L + M + 0.20)


def test_max_step_length_is_the_check_reach_bound():
    robot, gait = afcjax.RobotParams(), afcjax.GaitParams()
    m = sc.max_step_length(robot, gait)
    assert 0.34 < m < 0.38
    check_reach(robot, 0.999 * m, 0.999 * m / 2, gait.com_height, "test")
    with pytest.raises(afcjax.ParameterError):
        check_reach(robot, 1.001 * m, 1.001 * m / 2, gait.com_height, "test")
    crouched = afcjax.GaitParams(com_height=0.35)
    p = sc.Placement.for_robot(robot, crouched, margin=0.02, anchor="takeoff")
    assert p.max_step == pytest.approx(sc.max_step_length(robot, crouched)) and p.max_step > m
    assert (p.step_length, p.margin, p.anchor) == (0.18, 0.02, "takeoff")


@pytest.mark.parametrize(
    "steps, widths, match",
    [
        ([1], [0.2], r"pothole 1 \(step 1.*integer >= 2"),
        ([0], [0.2], r"step must be an integer >= 2"),
        ([3.5], [0.2], r"step must be an integer >= 2"),
        ([float("nan")], [0.2], r"step must be an integer"),
        ([4], [0.0], r"width must be in \(0, 0.342\] m"),
        ([4], [-0.1], r"width must be in"),
        ([4], [float("nan")], r"width must be in"),
        ([4], [0.40], r"longest step the legs reach, 0.362 m"),
        ([4], [0.341], r"adjustment step"),
        ([5, 6], [0.2, 0.2], r"potholes 1 \(step 5\) and 2 \(step 6\) overlap"),
        ([5, 5], [0.2, 0.2], r"overlap"),
        ([5, 6], [0.2], r"one length"),
    ],
)
def test_bad_pothole_series_name_the_problem(steps, widths, match):
    with pytest.raises(afcjax.ParameterError, match=match):
        sc.flat_with_potholes(steps, widths)


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: sc.compliance_terrain([1, 2.5], [1e5, 1e5], [1e3, 1e3]), "must be integers"),
        (lambda: sc.compliance_terrain([3, 2], [1e5, 1e5], [1e3, 1e3]), "strictly ascending"),
        (lambda: sc.compliance_terrain([1], [-1e5], [1e3]), r"terrain\.unit_stiffness"),
        (lambda: sc.build_scenario(range(1, 20), [1e5] * 19, [1e3] * 19), "n_units = 16 is smaller"),
        (lambda: sc.fig5(0.2, placement=sc.Placement(margin=-0.01)), r"placement\.margin"),
        (lambda: sc.fig5(0.2, placement=sc.Placement(margin=0.0)), r"placement\.margin must be in \(0, 0\.1\] m"),
        (lambda: sc.fig5(0.2, placement=sc.Placement(anchor="centre")), r"placement\.anchor"),
    ],
)
def test_bad_compliance_and_placement_name_the_field(call, match):
    with pytest.raises(afcjax.ParameterError, match=match):
        call()


def test_merge_sequences_takes_the_values_in_force():
    starts, k, c = sc.merge_sequences([1, 5], [10.0, 50.0], [1, 3, 7], [1.0, 3.0, 7.0])
    assert starts.tolist() == [1, 3, 5, 7]
    assert k.tolist() == [10.0, 10.0, 50.0, 50.0] and c.tolist() == [1.0, 3.0, 3.0, 7.0]


def _leaves_equal(a, b):
    """Leaf by leaf, at JAX's default precision (Terrain's scalar defaults are Python floats)."""
    return all(np.array_equal(jnp.asarray(x), jnp.asarray(y)) for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)))


def test_generator_is_deterministic_per_seed_and_differs_across_seeds():
    assert _leaves_equal(tg.random_scenario(7), tg.random_scenario(7))
    assert not _leaves_equal(tg.random_scenario(7), tg.random_scenario(8))
    batch = tg.random_scenarios([3, 7, 11])
    assert _leaves_equal(jax.tree.map(lambda x: x[1], batch), tg.random_scenario(7))


@pytest.mark.parametrize("seed", [-5, 1.5, "7", True])
def test_generator_seed_must_be_a_non_negative_integer(seed):
    """Issue 13 item 11: seeds -5 and 1.5 were numpy tracebacks."""
    with pytest.raises(afcjax.ParameterError, match="seed must be a non-negative integer"):
        tg.random_scenario(seed)


def test_generated_scenarios_respect_the_ranges_and_the_pothole_rules():
    d = tg.TerrainDistribution()
    batch = tg.random_scenarios(range(200), d)
    batch.terrain.validate()
    t = batch.terrain
    assert t.unit_start.shape == (200, sc.N_UNITS) and batch.pothole_step.shape == (200, sc.N_POTHOLES)
    counts_u, counts_p = [], []
    for b in range(200):
        starts = np.asarray(t.unit_start[b])
        real = starts < 1e8
        counts_u.append(int(real.sum()))
        assert starts[0] == 1 and np.all(np.diff(starts[real]) >= d.unit_length[0])
        assert np.all(np.diff(starts[real]) <= d.unit_length[1])
        k, c = np.asarray(t.unit_stiffness[b])[real], np.asarray(t.unit_damping[b])[real]
        assert np.all((k >= d.stiffness[0] * 0.999) & (k <= d.stiffness[1] * 1.001))
        assert np.all((c >= d.damping[0] * 0.999) & (c <= d.damping[1] * 1.001))
        steps = np.asarray(batch.pothole_step[b])
        holes = steps < sc.NO_POTHOLE
        counts_p.append(int(holes.sum()))
        widths = np.asarray(batch.pothole_width[b])[holes]
        assert np.all((widths >= d.width[0]) & (widths <= d.width[1]))
        p = steps[holes]
        assert np.all(np.diff(p) >= d.min_spacing) and p.min() >= d.first_step and p.max() <= d.last_step
        placed = sc.pothole_intervals(p, widths)  # the same rules as printed series: no error
        np.testing.assert_allclose(placed[:, 0], np.asarray(t.pothole_start[b])[holes], atol=1e-6)
    assert min(counts_u) >= d.n_units[0] and max(counts_u) <= d.n_units[1] and len(set(counts_u)) > 5
    assert min(counts_p) >= d.n_potholes[0] and max(counts_p) <= d.n_potholes[1] and len(set(counts_p)) > 2
    assert np.all(np.asarray(batch.stop) == d.last_step)


@pytest.mark.parametrize(
    "dist, match",
    [
        (tg.TerrainDistribution(first_step=1), r"dist\.first_step"),
        (tg.TerrainDistribution(min_spacing=1), "overlap"),
        (tg.TerrainDistribution(width=(0.2, 0.45)), "longest step"),
        (tg.TerrainDistribution(n_units=(5, 20)), r"dist\.n_units"),
        (tg.TerrainDistribution(last_step=20), r"dist\.last_step = 20"),
        (tg.TerrainDistribution(stiffness=(1e5, 1e4)), r"dist\.stiffness must have lo <= hi"),
        (tg.TerrainDistribution(damping=(float("nan"), 1e4)), r"dist\.damping"),
    ],
)
def test_bad_distributions_name_the_field(dist, match):
    with pytest.raises(afcjax.ParameterError, match=match):
        tg.random_scenario(0, dist)


def test_walk_into_an_unhandled_pothole_falls_in_or_completes():
    """Fig. 5 ground, W = 0.20 m at step 3, no strategy (nominal 0.18 m steps).

    Observed: the nominal foothold 2 (x = 0.36 m) lies in the pothole [0.33, 0.53) m,
    and the walk ends FOOT_IN_POTHOLE after 1 cycle; the test only requires a valid,
    finite outcome.
    """
    s = sc.fig5(0.20, step=3)
    r = afcjax.simulate(afcjax.WalkParams(afcjax.RobotParams(), s.terrain, afcjax.GaitParams()),
                        max_cycles=6, max_time=4.0)
    assert int(r.status) in (st.FOOT_IN_POTHOLE, st.COMPLETED), st.name(r.status)
    assert np.all(np.isfinite(np.asarray(r.q))) and np.all(np.isfinite(np.asarray(r.records.u_f)))


def test_every_tables_5_to_9_combination_is_a_preset():
    """Issue 17: the cross pairings of the printed tables (Table 5's stiffness with Table 6 or 8's damping and
    Table 7 or 9's potholes) are presets too; each takes its potholes from its own pothole table."""
    from afcjax.paper import tables

    assert set(sc.list_presets()) == {"table5-6-7", "table5-8-9", "table5-6-9", "table5-8-7"}
    for name in sc.list_presets():
        pothole_table = int(name[-1])
        scen = sc.preset(name)
        printed = tables.interpret(pothole_table)["step"].to_numpy()
        steps = np.asarray(scen.terrain.pothole_step)
        assert sorted(steps[steps < sc.NO_POTHOLE].tolist()) == sorted(printed.tolist())
