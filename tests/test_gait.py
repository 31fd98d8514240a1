"""Swing-foot target profiles: C^2 at the phase ends, so the feed-forward torque does not jump at touchdown."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import afcjax
from afcjax.control import gait as gaitlib
from afcjax.control.policy import FixedGait
from afcjax.sim.types import RunConfig
from afcjax.sim.stages import init_carry


def _derivatives(f, s):
    d1 = jax.grad(f)
    return float(f(s)), float(d1(s)), float(jax.grad(d1)(s))


@pytest.mark.parametrize("s", [0.0, 1.0])
@pytest.mark.parametrize("side", [-1e-4, 1e-4])
def test_profiles_have_zero_rate_and_curvature_at_the_ends(s, side):
    with afcjax.float64():
        for f, value in ((gaitlib.minimum_jerk, s), (gaitlib.swing_height, 0.0)):
            v, d1, d2 = _derivatives(f, jnp.float64(s + side))
            assert v == pytest.approx(value, abs=1e-10)
            # rate O(side^2) (<= 192 side^2 for the height), curvature O(side): both -> 0, no jump across s
            assert abs(d1) < 1e-5 and abs(d2) < 0.05


def test_height_peaks_at_the_clearance_and_keeps_descending_after_touchdown_phase():
    s = np.linspace(0.0, 1.0, 2001)
    h = np.asarray(gaitlib.swing_height(jnp.asarray(s)))
    assert h.max() == pytest.approx(1.0, abs=1e-6) and s[h.argmax()] == pytest.approx(0.5, abs=1e-3)
    assert float(gaitlib.swing_height(1.1)) < 0 and float(gaitlib.swing_height(1.2)) < float(gaitlib.swing_height(1.1))


def test_torque_at_the_first_state_is_the_same_traced_and_concrete():
    """docs/model.md section 8: with the old profiles the nested JVP at s = 0 gave 2.79 N*m traced and 0.65 N*m
    concrete; with C^2 profiles both agree."""
    with afcjax.float64():
        params = afcjax.WalkParams(afcjax.RobotParams(), afcjax.flat_ground(48e4, 100.0), afcjax.GaitParams())
        carry = init_carry(params, RunConfig(FixedGait(), max_cycles=4))
        torques = lambda p: gaitlib.joint_torques(p.robot, p.gait, carry.phase, carry.q, carry.qd)
        traced = np.asarray(jax.jit(torques)(params))
        with jax.disable_jit():
            concrete = np.asarray(torques(params))
    np.testing.assert_allclose(traced, concrete, atol=1e-9)
