"""Tests of the rod model's calibration (afcjax/control/calibrate.py) and of RodConstants in eqs. (1)-(3)."""
from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import afcjax
from afcjax.control import calibrate, presets, rod
from afcjax.sim.records import CycleRecord

FIT_TOL = 1e-6  # constants recovered from noise-free synthetic cycles (float64 LM)
EXACT_TOL = 1e-9  # closed forms vs bounded Newton, float64
CALIBRATED_LIKE = rod.RodConstants(kinetic_gain=1.04, work_gain=0.56, radius_weight=-0.6)


def synthetic_cycles(constants, n_grounds=6, per_ground=40, seed=0, ground_lambda=None) -> calibrate.CycleData:
    """Cycles whose u_f is eq. (1) itself with ``constants`` and a lambda per ground (default 0)."""
    rng = np.random.default_rng(seed)
    n = n_grounds * per_ground
    ground = np.repeat(np.arange(n_grounds), per_ground)
    lam = np.zeros(n_grounds) if ground_lambda is None else np.asarray(ground_lambda)
    rows = dict(u_i=rng.uniform(0.3, 0.8, n), v_i=rng.uniform(0.0, 0.1, n), x_i=rng.uniform(0.05, 0.14, n),
                y_i=rng.uniform(0.395, 0.405, n), x_f=rng.uniform(0.05, 0.13, n))
    with jax.enable_x64(True):
        rows["u_f"] = np.asarray(calibrate.rod_speeds(constants, jnp.asarray(lam[ground]), rows))
    data = calibrate.CycleData(**rows, previous=dict(rows), ground=ground, walk=ground, speed=rows["u_i"])
    return data.select(data.u_f > 0.2)  # as collected: cycles of a robot walking forward


@pytest.mark.parametrize("truth", [rod.PAPER_ROD, CALIBRATED_LIKE], ids=["paper rod", "calibrated-like"])
def test_fit_recovers_the_constants_of_synthetic_cycles(truth):
    fit = calibrate.fit_rod_constants(synthetic_cycles(truth))
    assert fit.converged
    for field in calibrate.FREE_CONSTANTS:
        assert abs(getattr(fit.constants, field) - getattr(truth, field)) < FIT_TOL, field
    assert np.max(np.abs(fit.ground_lambda)) < FIT_TOL
    assert np.max(np.abs(fit.residuals)) < FIT_TOL


def test_fit_puts_ground_differences_into_lambda():
    """Grounds with their own lambda: the fit finds their order and the constants stay near the truth (the ridge
    pulls the lambdas towards 0, so not exactly)."""
    truth_lam = np.array([-0.2, -0.1, 0.0, 0.1, 0.2, 0.3])
    fit = calibrate.fit_rod_constants(synthetic_cycles(CALIBRATED_LIKE, ground_lambda=truth_lam), ridge=1e-3)
    assert np.all(np.diff(fit.ground_lambda) > 0)
    np.testing.assert_allclose(fit.ground_lambda, truth_lam, atol=2e-2)


def test_identified_lambda_is_the_root_for_other_constants(x64):
    data = synthetic_cycles(CALIBRATED_LIKE, ground_lambda=np.linspace(-0.5, 0.5, 6))
    lam = calibrate.identified_lambda(CALIBRATED_LIKE, data._asdict())
    np.testing.assert_allclose(lam, np.linspace(-0.5, 0.5, 6)[data.ground], atol=EXACT_TOL)
    assert np.max(calibrate.one_cycle_errors(CALIBRATED_LIKE, data.select(data.ground == 2))) < EXACT_TOL


def test_closed_forms_match_newton_for_calibrated_constants(x64):
    """Eqs. (2) and (3) with kappa != 1: the closed forms (the AFC's default) are the bounded-Newton roots."""
    rng = np.random.default_rng(3)
    lam, v, u = rng.uniform(-0.5, 0.5, 50), rng.uniform(0, 0.1, 50), rng.uniform(0.3, 0.8, 50)
    x_i, x_f = rng.uniform(0.05, 0.12, 50), rng.uniform(0.05, 0.12, 50)
    c = CALIBRATED_LIKE

    def solves(lam, v, u, x_i, x_f):
        u_f = rod.rod_velocity(lam, v, u, x_i, x_f, 0.4, constants=c)
        return (rod.identify_lambda_closed_form(u_f, v, u, x_i, x_f, 0.4, constants=c),
                rod.identify_lambda(u_f, v, u, x_i, x_f, 0.4, mode="exact", constants=c),
                rod.touchdown_position_closed_form(lam, v, u, x_i, 0.4, u_f, constants=c),
                rod.touchdown_position(lam, v, u, x_i, 0.4, 0.18, u_f, mode="exact", constants=c))

    (l1, s1), (l2, s2), (x1, t1), (x2, t2) = jax.jit(jax.vmap(solves))(lam, v, u, x_i, x_f)
    for value, truth in ((l1, lam), (l2, lam), (x1, x_f), (x2, x_f)):
        np.testing.assert_allclose(value, truth, atol=EXACT_TOL)
    assert all(np.all(np.asarray(s) == rod.STATUS_OK) for s in (s1, s2, t1, t2))


def test_paper_rod_is_the_default():
    """RodConstants() is the paper's rod: U with and without it are the same numbers."""
    args = (0.3, -0.05, 0.5, 0.08, 0.1, 0.4)
    assert float(rod.rod_velocity(*args)) == float(rod.rod_velocity(*args, constants=rod.RodConstants(0.75, 0.75, 1.0)))


@pytest.mark.parametrize("field,value", [("kinetic_gain", 0.0), ("work_gain", -1.0), ("radius_weight", -2.0)])
def test_rod_constants_out_of_range_are_refused(field, value):
    with pytest.raises(afcjax.ParameterError, match=f"rod.{field}"):
        afcjax.AFCParams(rod=rod.PAPER_ROD.replace(**{field: value})).validate()


def _record(**values):
    zero = jnp.float32(0.0)
    fields = dict.fromkeys(CycleRecord._fields, zero)
    fields.update({k: jnp.float32(v) for k, v in values.items()})
    fields["status"] = jnp.int32(0)
    return CycleRecord(**fields)


def test_probing_afc_moves_x_fc_within_its_amplitude_and_by_seed():
    policy = calibrate.ProbingAFC()
    base = afcjax.WalkParams(afcjax.RobotParams(), afcjax.flat_ground(48e4, 100.0), afcjax.GaitParams(),
                             calibrate.ProbeParams(afcjax.AFCParams(), seed=7, amplitude=0.0))
    record = _record(u_i=0.6, x_i=0.08, y_i=0.4, u_f=0.61, x_f=0.1, y_f=0.4, step_length=0.18, x_fc=0.1)
    _, plain_state = policy.init(base)
    plain, _ = policy.update(base, plain_state, record)
    moved = []
    for seed in (7, 8):
        probe = base.replace(policy=base.policy.replace(seed=seed, amplitude=0.01))
        _, state = policy.init(probe)
        command, state = policy.update(probe, state, record)
        assert int(state.cycle) == 1
        moved.append(float(command.final_com_x) - float(plain.final_com_x))
    assert all(0 < abs(m) <= 0.01 for m in moved) and moved[0] != moved[1]


def test_stored_calibration_loads_and_names_its_provenance():
    stored = calibrate.load_calibration()
    assert {"command", "commit", "date"} <= stored.keys()
    calibrate.calibrated_rod().validate()
    policy, params = presets.afc_preset("calibrated", 0.45)
    assert params.rod == calibrate.calibrated_rod() and policy.mode == "paper" and float(params.lam_min) == -1.0


def test_unknown_preset_is_refused():
    with pytest.raises(afcjax.ParameterError, match="AFC preset"):
        presets.afc_preset("improved")


@pytest.mark.slow
def test_calibrated_afc_tracks_the_speed_with_lambda_in_range():
    """The calibrated preset on a soft-damped and a stiff-light ground at 0.35 and 0.6 m/s: every walk holds
    u_fd within 5 % from cycle 11 on, with lambda inside [-1, 1] unclipped on most cycles (docs/calibration.md)."""
    from analysis.afc_grounds import matched_initial_speed

    params, speeds = [], []
    for u in (0.35, 0.6):
        policy, afc = presets.afc_preset("calibrated", u)
        gait = afcjax.GaitParams(initial_speed=matched_initial_speed(afc))
        for k, c in ((3e4, 5.12e4), (48e4, 200.0)):
            params.append(afcjax.WalkParams(afcjax.RobotParams(), afcjax.flat_ground(k, c), gait, afc))
            speeds.append(u)
    result = afcjax.simulate_batch(afcjax.stack(params), policy, max_cycles=25, max_time=16.0)
    assert np.all(np.asarray(result.cycles) == 25)
    u_f, lam = np.asarray(result.records.u_f)[:, 10:25], np.asarray(result.records.lam)[:, 10:25]
    assert np.max(np.abs(u_f - np.asarray(speeds)[:, None]) / np.asarray(speeds)[:, None]) < 0.05
    assert np.mean(np.abs(lam) < 0.999) > 0.9
