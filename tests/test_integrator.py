"""Integrator: convergence order in dt, and stability on every printed ground."""
import jax
import jax.numpy as jnp
import numpy as np

import afcjax
from afcjax.physics import integrator
from afcjax.physics import terrain

ROBOT = afcjax.RobotParams()


def _posture_torques(q, qd, q_hold, gain):
    """Joint PD holding the posture q_hold: [hip = theta_B - theta_A, knee A, knee B] (N*m)."""
    joints = lambda x: jnp.stack([x[4] - x[2], x[3], x[5]])
    return -gain * (joints(q) - joints(q_hold)) - 0.05 * gain * joints(qd)


def _final_state(ground, dt, q0, qd0, duration, gain=0.0):
    cfg = afcjax.SimConfig(dt=dt)

    def body(carry, _):
        q, qd = carry
        tau = _posture_torques(q, qd, q0, gain)
        q1, qd1, _ = integrator.step(integrator.Model(ROBOT, ground, cfg), integrator.State.of(q, qd),
                                      integrator.Control(tau, jnp.zeros(2)))
        return (q1, qd1), None

    (q, qd), _ = jax.lax.scan(body, (q0, qd0), None, length=int(round(duration / dt)))
    return jnp.concatenate([q, qd])


def _observed_order(ground, q0, qd0, duration=0.2, gain=0.0):
    steps = np.array([4e-4, 2e-4, 1e-4, 5e-5])
    final = lambda h: _final_state(ground, h, q0, qd0, duration, gain)
    reference = final(3.125e-6)
    errors = np.array([float(jnp.linalg.norm(final(h) - reference)) for h in steps])
    slope = np.polyfit(np.log(steps), np.log(errors), 1)[0]
    return slope, errors


def test_first_order_in_free_flight(x64):
    ground = terrain.ground([-1e9], [1.0], [0.0], potholes=[(-1e3, 2e3)], pothole_depth=10.0)
    slope, errors = _observed_order(ground, jnp.array([0.0, 1.5, 0.15, -0.25, -0.2, -0.05]),
                                    jnp.array([0.3, 0.5, 1.0, -1.0, 0.5, 0.2]))
    assert 0.9 < slope < 1.15, (slope, errors)


def test_first_order_in_persistent_compliant_contact(x64):
    """Both feet stay loaded on soft damped ground (no contact switching), posture held
    by joint PD: the scheme's own order with the implicit contact dampers active."""
    ground = afcjax.flat_ground(3e4, 200.0)
    params = afcjax.WalkParams(ROBOT, ground, afcjax.GaitParams(initial_speed=0.0))
    from afcjax.sim.initial import initial_state

    q0, _ = initial_state(params, afcjax.FixedGait().init(params)[0])
    q0 = q0.at[1].add(-0.002)  # 2 mm into the ground: about twice the static sinkage
    slope, errors = _observed_order(ground, q0, jnp.zeros(6).at[0].set(0.1), duration=0.1, gain=200.0)
    assert 0.9 < slope < 1.15, (slope, errors)


def test_posture_hold_keeps_both_feet_loaded(x64):
    """Guard for the test above: its normal forces never drop to zero."""
    ground = afcjax.flat_ground(3e4, 200.0)
    params = afcjax.WalkParams(ROBOT, ground, afcjax.GaitParams(initial_speed=0.0))
    from afcjax.sim.initial import initial_state

    q0, _ = initial_state(params, afcjax.FixedGait().init(params)[0])
    q0 = q0.at[1].add(-0.002)
    cfg = afcjax.SimConfig(dt=1e-4)

    def body(carry, _):
        q, qd = carry
        q1, qd1, info = integrator.step(integrator.Model(ROBOT, ground, cfg), integrator.State.of(q, qd),
                                        integrator.Control(_posture_torques(q, qd, q0, 200.0), jnp.zeros(2)))
        return (q1, qd1), info.force[0::2]

    _, normal = jax.lax.scan(body, (q0, jnp.zeros(6).at[0].set(0.1)), None, length=1000)
    assert float(jnp.min(normal)) > 1.0


def _drop_peak_penetration(grounds, dt, onset):
    from afcjax.mjx import drop
    from afcjax.mjx.checks import as_float64

    k, c = (np.array(x) for x in zip(*grounds))
    series = drop.ours(as_float64(afcjax.uabot()), k, c, int(round(0.08 / dt)), dt, onset=onset)
    return series.penetration.max(axis=(1, 2))


def test_crossing_onset_resolves_the_impact_penetration_at_the_default_step(x64):
    """Issue 13 item 13: a drop on high-damping ground at dt = 1e-4 sank 50 % too deep because contact began
    only in the step after the crossing. With the crossing onset (the default) the peak penetration is within
    5 % of the continuous reference (dt = 1e-6) on the damped corners of Tables 3 x 4; the MuJoCo rule kept
    for the cross-checks still shows the defect (docs/contact-onset.md has all 25 grounds)."""
    assert afcjax.SimConfig().contact_onset == "crossing"
    grounds = [(48e4, 5.12e4), (3e4, 5.12e4), (12e4, 0.32e4), (3e4, 0.02e4)]
    reference = _drop_peak_penetration(grounds, 1e-6, "crossing")
    crossing = _drop_peak_penetration(grounds, 1e-4, "crossing")
    step_start = _drop_peak_penetration(grounds, 1e-4, "step_start")
    np.testing.assert_array_less(np.abs(crossing / reference - 1), 0.05)
    assert step_start[0] / reference[0] - 1 > 0.3


def _final_state_onset(ground, onset, q0, qd0, n_steps=400):
    cfg = afcjax.SimConfig(contact_onset=onset)

    def body(carry, _):
        q1, qd1, _ = integrator.step(integrator.Model(ROBOT, ground, cfg), integrator.State.of(*carry),
                                      integrator.Control(jnp.zeros(3), jnp.zeros(2)))
        return (q1, qd1), None

    return np.asarray(jnp.concatenate(jax.lax.scan(body, (q0, qd0), None, length=n_steps)[0]))


def test_onsets_agree_without_damping(x64):
    """The onset rule acts through the damper only (a_n = c d for a foot above the surface), so on undamped
    ground the two onsets give the same steps."""
    q0 = jnp.array([0.0, 0.6, -0.3, -0.2, 0.25, -0.1])
    q0 = q0.at[1].add(-jnp.min(afcjax.foot_positions(ROBOT, q0)[:, 1]) + 2e-4)
    qd0 = jnp.array([0.3, -0.6, 0.5, -0.4, 0.2, 0.1])
    ground = terrain.flat(48e4, 0.0)
    finals = [_final_state_onset(ground, onset, q0, qd0) for onset in ("crossing", "step_start")]
    np.testing.assert_array_equal(finals[0], finals[1])


def test_a_nan_stiffness_under_a_pressed_foot_gives_a_nan_normal_force():
    """A NaN ground parameter (one that bypassed validation) must reach the state, so the walk reports it as
    NONFINITE; before, the frictionless pass's `P_n > 0` was False for NaN, the foot dropped out of the solve
    and its normal force was a silent 0 (only the tangential row still carried the NaN)."""
    from afcjax.sim.initial import initial_state

    params = afcjax.WalkParams(ROBOT, afcjax.flat_ground(3e4, 200.0), afcjax.GaitParams(initial_speed=0.0))
    q0, qd0 = initial_state(params, afcjax.FixedGait().init(params)[0])
    q0 = q0.at[1].add(-0.001)  # both feet 1 mm into the ground
    ground = params.terrain.replace(unit_stiffness=jnp.full_like(params.terrain.unit_stiffness, jnp.nan))
    step = jax.jit(lambda g: integrator.step(integrator.Model(ROBOT, g, afcjax.SimConfig()),
                                             integrator.State.of(q0, qd0), integrator.Control(jnp.zeros(3))))
    assert np.all(np.isfinite(np.asarray(step(params.terrain).info.force)))  # the same state on real ground
    nan = step(ground)
    assert np.all(np.isnan(np.asarray(nan.info.force)[0::2]))
    assert not np.any(np.isfinite(np.asarray(nan.qd)[:2]))
