"""The AFC policy inside the walking loop: speed holding, statuses, no NaN, lambda recorded.

The 27-ground acceptance table is docs/afc-grounds.md (python -m analysis.afc_grounds); here one
ground is checked so CI stays short.
"""
import numpy as np
import pytest

import afcjax
from afcjax.control.afc import AFC, AFCParams, pass_step
from afcjax.sim import status as st


def test_afc_walks_the_nominal_ground_and_records_lambda():
    params = afcjax.WalkParams(afcjax.RobotParams(), afcjax.flat_ground(48e4, 3200.0), afcjax.GaitParams(), AFCParams())
    r = afcjax.simulate(params, AFC(), max_cycles=12, max_time=8.0)
    assert int(r.status) == st.COMPLETED
    lam = np.asarray(r.records.lam)[1:]
    assert np.all(np.isfinite(lam)) and np.all((lam >= -3.0) & (lam <= 1.0)) and np.any(lam != 0.0)
    np.testing.assert_allclose(np.asarray(r.records.u_fd), 0.6)
    # The commanded x_fc moves away from the nominal 0.10 m: the controller acts.
    assert np.ptp(np.asarray(r.records.x_fc)) > 1e-3


def test_afc_parameters_are_validated():
    params = afcjax.WalkParams(afcjax.RobotParams(), afcjax.flat_ground(48e4, 3200.0), afcjax.GaitParams(),
                               AFCParams(desired_speed=-0.5))
    import pytest

    with pytest.raises(afcjax.ParameterError, match="afc.desired_speed"):
        afcjax.simulate(params, AFC(), max_cycles=2, max_time=1.0)


def test_afc_failure_is_a_status_not_a_crash():
    """A desired speed the rod model cannot produce ends the walk with POLICY_FAILURE after
    ``max_unreachable`` (3) cycles in a row without a real x_fc; the state stays finite."""
    # fixed L_S (step_exponent 0): with the speed-scaled step the 2.9 m/s walk would stall in cycle 0,
    # a fall rather than the policy's own failure, which is what this test is about
    params = afcjax.WalkParams(afcjax.RobotParams(), afcjax.flat_ground(48e4, 3200.0), afcjax.GaitParams(),
                               AFCParams(desired_speed=2.9, step_exponent=0.0))
    r = afcjax.simulate(params, AFC(), max_cycles=12, max_time=8.0)
    assert int(r.status) == st.POLICY_FAILURE and int(r.cycles) == 3
    # the three completed cycles are recorded, the failing one included
    assert np.all(np.asarray(r.records.t)[:3] > 0) and np.all(np.asarray(r.records.t)[3:] == 0)
    assert np.all(np.isfinite(np.asarray(r.q)))


def test_afc_holds_the_desired_speed_and_fails_cleanly_on_too_soft_ground():
    """One batch: u_fd = 0.5625 m/s on the stiffest, least damped Table 3 x 4 ground and on PVC (Table 2):
    within 5 % from cycle 10 on (docs/afc-grounds.md: all 27 grounds, 55 cycles, largest error 2.9 %); a
    ground 100 x softer than Table 3's softest (k = 300 N/m) is refused by validation (it cannot carry the
    robot, docs/model.md section 4) and, simulated unvalidated, a fall with a status, no NaN."""
    cases = [(48e4, 200.0, 0.5625), (9.7e4, 115.0, 0.5625), (300.0, 100.0, 0.5625)]
    params = afcjax.stack([
        afcjax.WalkParams(afcjax.RobotParams(), afcjax.flat_ground(k, c), afcjax.GaitParams(), AFCParams(desired_speed=u))
        for k, c, u in cases])
    with pytest.raises(afcjax.ParameterError, match="terrain.unit_stiffness = 300 N/m cannot carry the robot"):
        params.validate()
    r = afcjax.simulate_batch(params, AFC(), max_cycles=25, max_time=14.0, validate=False)
    for j, (_, _, u_fd) in enumerate(cases[:2]):
        assert int(r.status[j]) == st.COMPLETED
        u_f = np.asarray(r.records.u_f[j])[9:]
        assert np.max(np.abs(u_f - u_fd)) < 0.05 * u_fd
    assert int(r.status[2]) not in (st.COMPLETED, st.RUNNING, st.NONFINITE)
    assert np.all(np.isfinite(np.asarray(r.q[2]))) and np.all(np.isfinite(np.asarray(r.records.u_f[2])))


def test_afc_holds_the_speed_band_on_the_hardest_grounds():
    """Issue #3's band, u_fd = 0.6 m/s -25 % and +25 %, on the grounds with the largest errors in
    docs/afc-grounds.md (k = 3e4, c = 200) and the one that used to collapse (poplar board), starting with
    the CoM at u_fd as the table does, and the two grounds that stalled at 0.75 m/s in the start-up transient
    before the AFC's x_fc floor scaled with L_S: within 5 % of u_fd from cycle 10 to 25."""
    from analysis.afc_grounds import matched_initial_speed

    cases = [(3e4, 200.0, 0.45), (3e4, 200.0, 0.75), (69e4, 35.0, 0.45), (69e4, 35.0, 0.75),
             (9.7e4, 115.0, 0.75), (12e4, 200.0, 0.75)]  # PVC and 12e4 / 200 stalled at 0.75 m/s before x_fc >= 0.31 L_S
    walks = []
    for k, c, u in cases:
        afc = AFCParams(desired_speed=u)
        gait = afcjax.GaitParams(initial_speed=matched_initial_speed(afc))
        walks.append(afcjax.WalkParams(afcjax.RobotParams(), afcjax.flat_ground(k, c), gait, afc))
    r = afcjax.simulate_batch(afcjax.stack(walks), AFC(), max_cycles=25, max_time=14.0)
    for j, (_, _, u_fd) in enumerate(cases):
        assert int(r.status[j]) == st.COMPLETED, cases[j]
        u_f = np.asarray(r.records.u_f[j])[9:]
        assert np.max(np.abs(u_f - u_fd)) < 0.05 * u_fd, (cases[j], u_f)
    # the step length follows the desired speed: 0.135 m at 0.45 m/s, 0.225 m at 0.75 m/s (measured
    # footholds fall short of the command by the swing's tracking error, a few mm)
    steps = np.asarray(r.records.step_length)[:, 5:25]
    assert np.all(np.abs(steps[[0, 2]] - 0.135) < 0.005) and np.all(np.abs(steps[[1, 3]] - 0.225) < 0.008)
    # the AFC never commands x_fc below final_x_min_fraction of its step (cycle 0 is the nominal command)
    fraction = float(AFCParams().final_x_min_fraction)
    commanded_step = np.array([0.135 if u == 0.45 else 0.225 for _, _, u in cases])[:, None]
    assert np.all(np.asarray(r.records.x_fc)[:, 1:25] >= fraction * commanded_step - 1e-6)


def test_pass_step_keeps_the_next_cycle_over_its_foot():
    """The over-the-foot rule: the step it returns starts the next cycle exactly where a linear inverted pendulum
    with the predicted end speed passes over the foot at pass_speed; off (0) or a step already short: unchanged."""
    g, y, u, v, x_f = 9.81, 0.4, 0.5, 0.3, 0.06
    afc = AFCParams(pass_speed=v)
    step = float(pass_step(0.18, x_f, u, y, afc, g))
    x_i = step - x_f
    assert u**2 - g / y * x_i**2 == pytest.approx(v**2, rel=1e-5) and step < 0.18
    assert float(pass_step(0.10, x_f, u, y, afc, g)) == pytest.approx(0.10)  # already passes
    assert float(pass_step(0.18, x_f, u, y, AFCParams(), g)) == pytest.approx(0.18)  # off
    assert float(pass_step(0.18, 0.0, 0.2, y, afc, g)) == pytest.approx(float(afc.step_length_min))  # floor
