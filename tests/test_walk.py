"""The walking loop: nominal gait, smoothness in gait parameters, printed grounds, batching."""
import jax.numpy as jnp
import numpy as np

import afcjax
from afcjax.sim import status as st
from afcjax.sim.batch import _walk_many

# Every stiffness (N/m) and damping (N*s/m) printed in Tables 2-8 of the paper.
TABLE_K = [9.7e4, 69e4] + [v * 1e4 for v in (3, 6, 12, 24, 48)] + [
    v * 1e5 for v in (0.7, 4.7, 0.3, 3.8, 4.0, 2.287, 6.058, 6.03, 3.044, 4.543)]
TABLE_C = [115.0, 35.0] + [v * 1e4 for v in (0.02, 0.08, 0.32, 1.28, 5.12)] + [
    v * 1e5 for v in (2.814, 6.647, 4.683, 4.398, 7.338, 0.957, 6.058, 6.03, 3.044, 4.543,
                      5.087, 7.562, 1.673, 5.675, 1.891, 4.859, 3.602, 3.671, 5.296)]


def _with_grounds(base, k, c):
    batch = afcjax.broadcast(base, len(k))
    t = batch.terrain.replace(unit_stiffness=jnp.asarray(k)[:, None], unit_damping=jnp.asarray(c)[:, None])
    return batch.replace(terrain=t)


def test_nominal_gait_walks_30_cycles(nominal_params):
    r = afcjax.simulate(nominal_params, max_cycles=30, max_time=12.0)
    assert st.name(int(r.status)) == "completed"
    assert int(r.cycles) == 30
    uf = np.asarray(r.records.u_f)
    # The fixed gait has no speed feedback (that is the AFC's job): it accelerates
    # from 0.58 m/s and settles by cycle 12 into a period-3 pattern between about
    # 1.11 and 1.27 m/s (docs/model.md section 7). It must stay in a walking band
    # and its speed must have settled (no drift between cycles 13-21 and 22-30).
    assert np.all((uf > 0.5) & (uf < 1.4)), uf
    assert abs(np.mean(uf[21:30]) - np.mean(uf[12:21])) < 0.03 * np.mean(uf[12:21]), uf
    steps = np.asarray(r.records.step_length)
    assert np.all(np.abs(steps - 0.18) < 0.01)


def test_outcome_changes_smoothly_with_gait_parameter(nominal_params):
    """u_f after 5 cycles against the commanded x_f: monotone, no jumps (small second differences).

    (Further out, single touchdowns on this nearly undamped ground sometimes
    rebound and the fixed gait's speed wanders: docs/model.md, "Fixed gait".)
    """
    xf = np.linspace(0.098, 0.102, 11)
    batch = afcjax.broadcast(nominal_params, len(xf))
    batch = batch.replace(gait=batch.gait.replace(final_com_x=jnp.asarray(xf)))
    r = afcjax.simulate_batch(batch, max_cycles=5, max_time=3.0)
    assert np.all(np.asarray(r.status) == st.COMPLETED)
    uf5 = np.asarray(r.records.u_f)[:, 4]
    steps = np.diff(uf5)
    assert np.all(steps > 0), uf5  # leaning further forward at touchdown walks faster
    assert np.max(np.abs(np.diff(steps))) < 0.3 * np.mean(steps), uf5


def test_every_printed_ground_pair_is_finite_with_bounded_penetration(nominal_params):
    """All 17 x 27 (k, c) combinations of Tables 2-8: no NaN, penetration below 2 cm, a status for each."""
    K, C = (a.ravel() for a in np.meshgrid(TABLE_K, TABLE_C))
    r = afcjax.simulate_batch(_with_grounds(nominal_params, K, C), max_cycles=3, max_time=1.2)
    assert np.all(np.isfinite(np.asarray(r.q))) and np.all(np.isfinite(np.asarray(r.qd)))
    assert float(jnp.max(r.max_penetration)) < 0.02
    assert not np.any(np.asarray(r.status) == st.NONFINITE)
    # With the fixed gait most grounds are walked; the report keeps the rest as statuses.
    assert np.mean(np.asarray(r.status) == st.COMPLETED) > 0.9


def test_batch_of_1024_grounds_in_one_call_without_recompiling(nominal_params):
    rng = np.random.default_rng(0)
    k = rng.uniform(3e4, 6e5, 1024)
    c = rng.uniform(0.0, 5e4, 1024)
    first = afcjax.simulate_batch(_with_grounds(nominal_params, k, c), max_cycles=1, max_time=0.05)
    compiled = _walk_many._cache_size()
    second = afcjax.simulate_batch(_with_grounds(nominal_params, k[::-1].copy(), c * 0.5), max_cycles=1, max_time=0.05)
    assert _walk_many._cache_size() == compiled
    assert first.status.shape == second.status.shape == (1024,)
    assert not np.allclose(np.asarray(first.q), np.asarray(second.q))


def test_nan_in_one_walk_is_that_walks_status(nominal_params):
    """A non-finite parameter (bypassing validation) fails its own walk only."""
    batch = _with_grounds(nominal_params, np.array([48e4, np.nan, 24e4]), np.array([100.0, 100.0, 100.0]))
    r = afcjax.simulate_batch(batch, max_cycles=2, max_time=1.0, validate=False)
    status = np.asarray(r.status)
    assert status[1] == st.NONFINITE
    assert status[0] == status[2] == st.COMPLETED
    assert np.all(np.isfinite(np.asarray(r.q)))


def test_pothole_under_the_foothold_is_a_fall(nominal_params):
    """A pothole where the second footstep lands (about x = 0.36 m): the foot falls in."""
    t = afcjax.ground([-1e9], [48e4], [100.0], potholes=[(0.30, 0.12)])
    r = afcjax.simulate(nominal_params.replace(terrain=t), max_cycles=5, max_time=3.0)
    assert int(r.status) == st.FOOT_IN_POTHOLE
    assert int(r.cycles) == 1


def test_step_basis_units_change_the_ground_at_a_footstep(nominal_params):
    """Ground units by footstep index (Tables 5, 6, 8): soft from footstep 3 on sinks the feet deeper."""
    hard = afcjax.ground([0], [48e4], [100.0], basis="step")
    soft_later = afcjax.ground([0, 3], [48e4, 3e4], [100.0, 100.0], basis="step")
    a = afcjax.simulate(nominal_params.replace(terrain=hard), max_cycles=6, max_time=3.0)
    b = afcjax.simulate(nominal_params.replace(terrain=soft_later), max_cycles=6, max_time=3.0)
    np.testing.assert_allclose(np.asarray(a.records.u_f)[:2], np.asarray(b.records.u_f)[:2], rtol=1e-6)
    assert float(b.max_penetration) > 3 * float(a.max_penetration)


def test_actuator_work_and_cost_of_transport_on_the_nominal_walk(nominal_params):
    """Work of the motors is positive and finite; distance matches the footholds;
    cost of transport work / (m g distance) is 1.02 on the nominal 30-cycle walk (docs/model.md section 6)."""
    r = afcjax.simulate(nominal_params, max_cycles=30, max_time=12.0)
    work, distance = float(r.actuator_work), float(r.distance)
    assert np.isfinite(work) and work > 0
    # CoM start to end vs the sum of step lengths: equal up to the CoM's offset from the footholds.
    assert abs(distance - float(np.sum(r.records.step_length))) < 0.05
    robot = nominal_params.robot
    cot = work / (float(robot.total_mass) * float(robot.gravity) * distance)
    assert 0.3 < cot < 1.5, cot


def test_progress_callback_reports_every_chunk_and_changes_nothing(nominal_params):
    """Issue 17: ``simulate(..., progress=f)`` calls f(done, total) on the host once per chunk of steps
    (a whole batch at once), and the walk is the same as without it."""
    calls = []
    batch = afcjax.broadcast(nominal_params, 2)
    plain = afcjax.simulate_batch(batch, max_cycles=3, max_time=1.5)
    watched = afcjax.simulate_batch(batch, max_cycles=3, max_time=1.5, progress=lambda d, t: calls.append((d, t)))
    assert sorted(calls) == [(i + 1, 60) for i in range(60)]  # 1.5 s / 1e-4 s / 250 steps per chunk
    np.testing.assert_array_equal(np.asarray(plain.records.u_f), np.asarray(watched.records.u_f))
