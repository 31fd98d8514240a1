"""The AFC policy inside the walking loop: speed holding, statuses, no NaN, lambda recorded.

The 27-ground acceptance table is docs/afc-grounds.md (python -m analysis.afc_grounds); here one
ground is checked so CI stays short.
"""
import numpy as np

import afcjax
from afcjax import status as st
from afcjax.afc import AFC, AFCParams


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
    params = afcjax.WalkParams(afcjax.RobotParams(), afcjax.flat_ground(48e4, 3200.0), afcjax.GaitParams(),
                               AFCParams(desired_speed=2.9))
    r = afcjax.simulate(params, AFC(), max_cycles=12, max_time=8.0)
    assert int(r.status) == st.POLICY_FAILURE and int(r.cycles) == 3
    assert np.all(np.isfinite(np.asarray(r.q)))
