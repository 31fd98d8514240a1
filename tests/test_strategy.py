"""Pothole strategies (eqs. 5 and 6) in the closed loop, one batched call for all checks."""
import numpy as np
import pytest

import afcjax
from afcjax import scenario
from afcjax import status as st
from afcjax.strategy import PotholeStrategy, StrategyParams

WIDTH = 0.20  # m
SPAN = scenario.FIG5_STEP  # span step P: the span cycle is P - 1 (0-based), the adjustment cycle P - 2
U_FD = 0.45


def _walk(step_on, velocity_on):
    anchor = "landing" if step_on else "takeoff"
    terrain = scenario.fig5(WIDTH, placement=scenario.Placement(anchor=anchor)).terrain
    policy = StrategyParams(afcjax.AFCParams(desired_speed=U_FD), step_length_control=step_on, velocity_control=velocity_on)
    return afcjax.WalkParams(afcjax.RobotParams(), terrain, afcjax.GaitParams(), policy)


@pytest.fixture(scope="module")
def result():
    params = afcjax.stack([_walk(1.0, 1.0), _walk(0.0, 0.0)])
    return afcjax.simulate_batch(params, PotholeStrategy(), max_cycles=12, max_time=8.0)


def test_whole_strategy_crosses_and_no_strategy_falls(result):
    """Measured (docs/potholes.md): at W_g = 0.20 m the whole strategy walks on, without it the walk stalls
    in the recovery cycles."""
    assert int(result.status[0]) == st.COMPLETED
    assert int(result.status[1]) == st.STALL and SPAN <= int(result.cycles[1]) < 12


def test_step_lengths_follow_eq5(result):
    """Adjustment step 2 L_Sd - (W + 2 margin) (+ drift), span W + margin + span_landing, measured footholds."""
    L = np.asarray(result.records.step_length[0])
    p = StrategyParams()
    margin, landing = float(p.margin), float(p.span_landing)
    nominal = float(afcjax.GaitParams().step_length)
    adjustment, span = L[SPAN - 2], L[SPAN - 1]
    # footholds drift from the plan by the tracking error of the nominal steps (about 3 mm per step)
    assert abs(adjustment - (2 * nominal - WIDTH - 2 * margin)) < 0.02
    assert span > WIDTH + margin + landing - 0.005
    # the foot landed before the near edge and past the far edge
    terrain = scenario.fig5(WIDTH).terrain
    lo, hi = float(terrain.pothole_start[0]), float(terrain.pothole_end[0])
    footholds = np.cumsum(L)
    assert footholds[SPAN - 2] < lo and footholds[SPAN - 1] > hi
    assert abs(L[SPAN] - nominal) < 0.01  # recovery step nominal


def test_desired_velocity_schedule_follows_eq6(result):
    u_f = np.asarray(result.records.u_f[0])
    u_fd = np.asarray(result.records.u_fd[0])
    i = SPAN - 1  # span cycle
    np.testing.assert_allclose(u_fd[i + 1], u_f[i], rtol=1e-6)
    np.testing.assert_allclose(u_fd[i + 2], u_f[i], rtol=1e-6)
    np.testing.assert_allclose(u_fd[i + 3], 0.5 * (u_f[i + 2] + U_FD), rtol=1e-6)
    np.testing.assert_allclose(u_fd[: i + 1], U_FD, rtol=1e-6)
    np.testing.assert_allclose(u_fd[i + 4 :], U_FD, rtol=1e-6)


def test_strategy_parameters_are_validated():
    params = _walk(0.5, 1.0)
    with pytest.raises(afcjax.ParameterError, match="strategy.step_length_control"):
        afcjax.simulate(params, PotholeStrategy(), max_cycles=2, max_time=1.0)
    with pytest.raises(afcjax.ParameterError, match="strategy.base"):
        PotholeStrategy(base="magic")
