"""Pothole strategies (eqs. 5 and 6) in the closed loop, one batched call for all checks."""
import jax
import numpy as np
import pytest

import afcjax
from afcjax import scenario
from afcjax import status as st
from afcjax.strategy import PotholeStrategy, StrategyParams, orbital_energy, pothole_gait, preset_params, vault_floor

WIDTH = 0.20  # m
SPAN = scenario.FIG5_STEP  # span step P: the span cycle is P - 1 (0-based), the adjustment cycle P - 2
U_FD = 0.45


def _walk(step_on, velocity_on, preset="paper"):
    anchor = "landing" if step_on else "takeoff"
    terrain = scenario.fig5(WIDTH, placement=scenario.Placement(anchor=anchor)).terrain
    policy = preset_params(preset, afcjax.AFCParams(desired_speed=U_FD), step_length_control=step_on,
                           velocity_control=velocity_on)
    return afcjax.WalkParams(afcjax.RobotParams(), terrain, pothole_gait(U_FD, preset), policy)


@pytest.fixture(scope="module")
def result():
    """Walks 0, 1: the paper preset with both substrategies and with none; 2: the improved preset, both.
    One batch: the presets differ in leaves only."""
    params = afcjax.stack([_walk(1.0, 1.0), _walk(0.0, 0.0), _walk(1.0, 1.0, "improved")])
    return afcjax.simulate_batch(params, PotholeStrategy(), max_cycles=12, max_time=8.0)


def test_whole_strategy_crosses_and_no_strategy_falls(result):
    """Measured (docs/potholes.md): at W_g = 0.20 m the whole strategy walks on with either preset, without
    a substrategy the walk stalls in the recovery cycles."""
    assert int(result.status[0]) == st.COMPLETED
    assert int(result.status[2]) == st.COMPLETED
    assert int(result.status[1]) == st.STALL and SPAN <= int(result.cycles[1]) < 12


def test_improved_preset_realigns_and_bounds_eq6(result):
    """Improved preset: the recovery step returns to planned foothold P + 1 (at (P + 1) L_Sd, within the
    tracking error), eq. (6) raises u_fd by at most velocity_cap, and lambda is held through the adjustment
    and span cycles."""
    p = preset_params("improved")
    L = np.asarray(result.records.step_length[2])
    nominal = float(afcjax.GaitParams().step_length)
    footholds = np.cumsum(L)
    assert abs(footholds[SPAN] - (SPAN + 1) * nominal) < 0.01
    assert abs(footholds[SPAN + 1] - (SPAN + 2) * nominal) < 0.01
    u_f, u_fd = np.asarray(result.records.u_f[2]), np.asarray(result.records.u_fd[2])
    i = SPAN - 1
    np.testing.assert_allclose(u_fd[i + 1], min(u_f[i], U_FD + float(p.velocity_cap)), rtol=1e-6)
    lam = np.asarray(result.records.lam[2])  # the command's lambda, identified on the cycle before it
    np.testing.assert_allclose(lam[i], lam[i - 1], rtol=1e-6)  # not learnt from the adjustment cycle
    np.testing.assert_allclose(lam[i + 1], lam[i - 1], rtol=1e-6)  # nor from the span cycle


def test_presets_differ_in_leaves_only():
    paper, improved = preset_params("paper"), preset_params("improved")
    assert jax.tree.structure(paper) == jax.tree.structure(improved)
    assert float(paper.hold_lambda) == 0.0 and float(paper.give_up) == 1.0 and float(paper.realign) == 0.0
    assert float(paper.brake_x_min) == float(afcjax.AFCParams().final_x_min)
    assert float(pothole_gait(0.45).step_length) == pytest.approx(0.18)
    assert float(pothole_gait(0.75).step_length) == pytest.approx(0.225)
    assert float(pothole_gait(0.75, "paper").step_length) == pytest.approx(0.18)
    with pytest.raises(afcjax.ParameterError, match="preset"):
        preset_params("magic")


def test_vault_floor_is_the_lip_energy_bound():
    """The floor makes the LIP speed over the foot two cycles ahead exactly vault_speed (closed form)."""
    g, y, L, v, loss = 9.81, 0.4, 0.18, 0.2, -0.03
    energy = 0.55**2 - g / y * 0.09**2
    x = float(vault_floor(energy, loss, L, y, v, g))
    u_f2 = energy - loss + g / y * x**2  # end of the next cycle
    e_next = u_f2 - g / y * (L - x) ** 2  # start of the one after it
    assert e_next - loss == pytest.approx(v**2, rel=1e-9)
    assert float(orbital_energy(0.5, 0.1, 0.4, g)) == pytest.approx(0.25 - g / 0.4 * 0.01)


def test_step_lengths_follow_eq5(result):
    """Adjustment step 2 L_Sd - (W + 2 margin) (+ drift), span W + margin + span_landing, measured footholds."""
    L = np.asarray(result.records.step_length[0])
    p = StrategyParams.paper()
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
