"""Tests of the calibration race (afcjax/tune/calibration_race.py): three optimizers on the rod-model fit's residual."""
from __future__ import annotations

import jax
import numpy as np
import pytest

from afcjax.control import calibrate
from afcjax.tune import calibration_race
from test_calibrate import CALIBRATED_LIKE, synthetic_cycles

SECONDS = 0.5  # wall-clock allowed to each method


def noisy_cycles(seed=0) -> calibrate.CycleData:
    """Synthetic cycles (eq. (1) with CALIBRATED_LIKE, lambdas -0.2..0.3) with 1 % noise on u_f: a residual that
    does not vanish at the optimum, as on the robot's cycles."""
    data = synthetic_cycles(CALIBRATED_LIKE, ground_lambda=np.linspace(-0.2, 0.3, 6), seed=seed)
    fields = data._asdict()
    fields["u_f"] = data.u_f * (1 + 0.01 * np.random.default_rng(seed + 1).standard_normal(len(data)))
    return calibrate.CycleData(**fields)


@pytest.fixture(scope="module")
def raced():
    data = noisy_cycles()
    return data, calibration_race.race(data, seconds=SECONDS, popsize=8)


def test_every_method_runs_with_monotone_time_stamps(raced):
    _, result = raced
    assert list(result.traces) == list(calibration_race.METHODS)
    for method, trace in result.traces.items():
        assert len(trace.loss) >= 3, method
        assert trace.seconds[0] == 0.0 and trace.loss[0] == result.start_loss, method
        assert np.all(np.diff(trace.seconds) >= 0), method
        assert np.all(np.diff(trace.best) <= 0), method
        assert trace.budget[0] == 0 and np.all(np.diff(trace.budget) > 0), method  # residual evaluations spent
        assert trace.seconds[-1] < SECONDS + 0.5, method  # stops at the limit (after one more step or generation)
        assert result.compile_seconds[method] > 0, method
    assert result.traces["cma_es"].seconds[-1] >= SECONDS  # CMA-ES ran until the limit


def test_lm_lowers_the_loss_and_is_the_fit(raced):
    """The timed LM ends below the start, at the loss and constants of ``fit_rod_constants`` on the same data."""
    data, result = raced
    fit = calibrate.fit_rod_constants(data)
    for method in ("lm_exact", "lm_exact_dense", "lm_finite_difference"):
        trace = result.traces[method]
        assert trace.best[-1] < 0.5 * result.start_loss, method
        np.testing.assert_allclose(trace.best_z[:3], [getattr(fit.constants, f) for f in calibrate.FREE_CONSTANTS],
                                   atol=1e-7, err_msg=method)
    assert len(result.traces["lm_exact"].loss) - 1 == fit.steps
    n = len(fit.ground_lambda) + 3
    assert result.traces["lm_exact"].budget[-1] == fit.steps * (n + 1)  # evaluations: the residual and n tangents
    fit_loss = 0.5 * np.sum(np.concatenate([fit.residuals, fit.ground_lambda]) ** 2)  # ridge 1
    np.testing.assert_allclose(result.traces["lm_exact"].best[-1], fit_loss, rtol=1e-10)
    assert result.traces["cma_es"].best[-1] < result.start_loss


def test_central_difference_jacobian_matches_autodiff(x64):
    residuals, z0 = calibrate.calibration_problem(noisy_cycles())
    z = z0 + 0.05
    exact = jax.jacfwd(residuals)(z)
    wrapped = calibration_race.with_jacobian(residuals, calibration_race.central_differences(residuals))
    fd = jax.jacfwd(wrapped)(z)
    np.testing.assert_allclose(wrapped(z), residuals(z), rtol=0)
    np.testing.assert_allclose(fd, exact, atol=1e-8)
    assert np.max(np.abs(exact)) > 0.1  # not a vacuous comparison


def test_first_reach():
    from afcjax.tune.optimize import Trace

    trace = Trace()
    for loss, seconds in ((3.0, 0.0), (2.0, 0.5), (2.5, 0.7), (1.0, 1.2)):
        trace.add(loss, np.zeros(1), 10 * seconds, seconds)
    assert calibration_race.first_reach(trace, 2.0) == (0.5, 5.0)
    assert calibration_race.first_reach(trace, 1.5) == (1.2, 12.0)
    assert calibration_race.first_reach(trace, 0.5) == (np.inf, np.inf)
