"""Pothole strategies (eqs. 5 and 6) in the closed loop, one batched call for all checks."""
import jax
import numpy as np
import pytest

import afcjax
from afcjax.paper import scenario
from afcjax.sim import status as st
from afcjax.control.presets import POTHOLE_SPEEDS, afc_preset, pothole_gait, strategy_params, strategy_preset
from afcjax.control.strategy import PotholeStrategy, StrategyParams, crossing_speed, orbital_energy, vault_floor

WIDTH = 0.20  # m
SPAN = scenario.FIG5_STEP  # span step P: the span cycle is P - 1 (0-based), the adjustment cycle P - 2
U_FD = 0.45


FAST = 0.6  # m/s: above the crossing speed of the 0.18 m plan step


def _walk(step_on, velocity_on, fields="printed", u_fd=U_FD, width=WIDTH):
    """A Fig. 5 walk over the robust AFC (``PotholeStrategy()``) with the strategy's ``fields``: "printed"
    (``StrategyParams.paper``, on the paper's fixed L_Sd: the literal preset's gait) or "robust" (the defaults)."""
    preset = "literal" if fields == "printed" else "robust"
    anchor = "landing" if step_on else "takeoff"
    placement = scenario.Placement.for_robot(gait=pothole_gait(u_fd, preset), anchor=anchor)
    terrain = scenario.fig5(width, placement=placement).terrain
    policy = strategy_params(preset, afcjax.AFCParams(desired_speed=u_fd), step_length_control=step_on,
                             velocity_control=velocity_on)
    return afcjax.WalkParams(afcjax.RobotParams(), terrain, pothole_gait(u_fd, preset), policy)


@pytest.fixture(scope="module")
def result():
    """All over the robust AFC. Walks 0, 1: the strategy as printed with both substrategies and with none; 2: the
    robust strategy, both; 3: the robust strategy at u_fd = FAST; 4: the robust strategy at 0.75 m/s over a 0.30 m
    pothole. One batch: the two sets of fields differ in leaves only."""
    params = afcjax.stack([_walk(1.0, 1.0), _walk(0.0, 0.0), _walk(1.0, 1.0, "robust"),
                           _walk(1.0, 1.0, "robust", FAST), _walk(1.0, 1.0, "robust", 0.75, 0.30)])
    return afcjax.simulate_batch(params, PotholeStrategy(), max_cycles=12, max_time=8.0)


def test_whole_strategy_crosses_and_no_strategy_falls(result):
    """Measured (docs/potholes.md): at W_g = 0.20 m the whole strategy walks on with either set of fields, without
    a substrategy the walk stalls in the recovery cycles."""
    assert int(result.status[0]) == st.COMPLETED
    assert int(result.status[2]) == st.COMPLETED
    assert int(result.status[1]) == st.STALL and SPAN <= int(result.cycles[1]) < 12


def test_robust_preset_strides_over_a_wide_pothole_at_speed(result):
    """Measured (docs/pothole-presets.md): at 0.75 m/s the robust preset walks a 0.30 m pothole, 6 cycles past
    the recovery cycle; without the loss floor of its vault bound it stalled 5 cycles after the span (session 6)."""
    assert int(result.status[4]) == st.COMPLETED


def test_robust_preset_realigns_and_bounds_eq6(result):
    """Robust preset: the recovery step returns to planned foothold P + 1 (at (P + 1) L_Sd, within the
    tracking error), eq. (6) raises u_fd by at most velocity_cap, and lambda is held through the adjustment
    and span cycles."""
    p = strategy_params("robust", afcjax.AFCParams())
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
    for after in range(1, int(p.hold_after) + 1):  # nor from the hold_after cycles that follow it
        np.testing.assert_allclose(lam[i + 1 + after], lam[i - 1], rtol=1e-6)
    assert lam[i + 2 + int(p.hold_after)] != lam[i - 1]  # then it is identified again


def test_robust_preset_bounds_the_adjustment_and_slows_down_to_cross(result):
    """The adjustment cycle's x_fc is at most adjust_com_fraction of its step; at u_fd = FAST the walk aims at
    the crossing speed from slow_before cycles before the span cycle to slow_after cycles after it, and at
    FAST elsewhere; at U_FD (below the crossing speed) u_fd never exceeds U_FD but in eq. (6)'s i + 3."""
    p = strategy_params("robust", afcjax.AFCParams())
    L, x_fc = np.asarray(result.records.step_length[2]), np.asarray(result.records.x_fc[2])
    assert x_fc[SPAN - 2] <= float(p.adjust_com_fraction) * L[SPAN - 2] + 1e-6
    assert int(result.status[3]) == st.COMPLETED
    u_fd = np.asarray(result.records.u_fd[3])
    span = SPAN - 1
    near = np.zeros(len(u_fd), bool)
    near[span - int(p.slow_before): span + int(p.slow_after) + 1] = True
    slow = float(crossing_speed(0.18, afcjax.GaitParams().com_height, p.vault_speed, 9.81))
    assert U_FD < slow < FAST
    eq6 = np.zeros(len(u_fd), bool)
    eq6[span + 1: span + 4] = True  # eq. (6) may lower u_fd further there (it never raises it: velocity_cap = 0)
    np.testing.assert_allclose(u_fd[1:][(near & ~eq6)[1:]], slow, rtol=1e-5)  # cycle 0 is the nominal start
    assert np.all(u_fd[eq6] <= slow + 1e-6)
    np.testing.assert_allclose(u_fd[~near], FAST, rtol=1e-6)
    slow_walk = np.asarray(result.records.u_fd[2])[: int(result.cycles[2])]
    slow_walk = np.delete(slow_walk, span + 3)  # eq. (6)'s (u_f(i+2) + u_fd) / 2 may exceed u_fd
    assert np.all(slow_walk <= U_FD + 1e-6)


def test_presets_differ_in_leaves_only():
    paper, robust = strategy_params("literal", afcjax.AFCParams()), strategy_params("robust", afcjax.AFCParams())
    assert jax.tree.structure(paper) == jax.tree.structure(robust)
    assert float(paper.hold_lambda) == 0.0 and float(paper.give_up) == 1.0 and float(paper.realign) == 0.0
    assert float(paper.brake_x_min) == float(afcjax.AFCParams().final_x_min)
    assert float(paper.crossing) == 0.0 and float(paper.vault_guard) == 0.0 and float(paper.adjust_com_fraction) >= 1
    assert float(pothole_gait(0.45).step_length) == pytest.approx(0.18)
    assert float(pothole_gait(0.75).step_length) == pytest.approx(0.225)
    assert float(pothole_gait(0.75, "literal").step_length) == pytest.approx(0.18)
    assert float(pothole_gait(0.45, "calibrated").step_length) == pytest.approx(0.135)  # its AFC's 0.3 s step
    assert float(pothole_gait(0.6, "calibrated").step_length) == pytest.approx(0.18)
    with pytest.raises(afcjax.ParameterError, match="preset"):
        strategy_params("improved", afcjax.AFCParams())


def test_strategy_presets_pair_each_afc_with_its_strategy():
    """literal and calibrated: the strategy as printed over the preset's AFC (policy and rod); robust: the
    robust strategy over the robust AFC; each at its own pothole speed unless one is given."""
    for name in POTHOLE_SPEEDS:
        policy, params = strategy_preset(name, velocity_control=0.0)
        afc_policy, afc = afc_preset(name, POTHOLE_SPEEDS[name])
        assert policy.afc == afc_policy and params.afc == afc and float(params.velocity_control) == 0.0
        assert float(params.hold_lambda) == (1.0 if name == "robust" else 0.0)
    assert float(strategy_preset("calibrated", 0.7)[1].afc.desired_speed) == 0.7


def test_vault_floor_is_the_lip_energy_bound():
    """The floor makes the LIP speed over the foot two cycles ahead exactly vault_speed (closed form)."""
    g, y, L, v, loss = 9.81, 0.4, 0.18, 0.2, -0.03
    energy = 0.55**2 - g / y * 0.09**2
    x = float(vault_floor(energy, loss, L, y, v, g))
    u_f2 = energy - loss + g / y * x**2  # end of the next cycle
    e_next = u_f2 - g / y * (L - x) ** 2  # start of the one after it
    assert e_next - loss == pytest.approx(v**2, rel=1e-9)
    assert float(orbital_energy(0.5, 0.1, 0.4, g)) == pytest.approx(0.25 - g / 0.4 * 0.01)
    u = float(crossing_speed(L, y, v, g))  # passes each foot of a symmetric gait at v
    assert float(orbital_energy(u, L / 2, y, g)) == pytest.approx(v**2, rel=1e-6)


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


def test_strategy_walks_ground_without_potholes():
    """A terrain with no potholes (shape (0,) pothole arrays) is a valid input: the robust strategy walks it
    as a normal AFC walk with the crossing speed never applied (it used to fail in a min over no potholes)."""
    policy = strategy_params("robust", afcjax.AFCParams(desired_speed=FAST))
    params = afcjax.WalkParams(afcjax.RobotParams(), afcjax.flat_ground(48e4, 3200.0), pothole_gait(FAST), policy)
    r = afcjax.simulate(params, PotholeStrategy(), max_cycles=8, max_time=6.0)
    assert int(r.status) == st.COMPLETED
    np.testing.assert_allclose(np.asarray(r.records.u_fd)[:8], FAST, rtol=1e-6)
