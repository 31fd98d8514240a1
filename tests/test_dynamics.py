"""Multibody dynamics as physics: Lagrangian identities and energy conservation."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import afcjax
from afcjax.physics import dynamics as dyn
from afcjax.physics import integrator
from afcjax.physics import kinematics as kin
from afcjax.physics import terrain


def _random_states(n, seed=0):
    rng = np.random.default_rng(seed)
    q = np.column_stack([rng.uniform(-1, 1, n), rng.uniform(0.3, 0.7, n), rng.uniform(-1.5, 1.5, (n, 4))])
    qd = rng.normal(0, 2, (n, 6))
    return jnp.asarray(q), jnp.asarray(qd)


def _mass_matrix_autodiff(robot, q):
    """Reference M = sum_k m_k J_k^T J_k + I_k a_k a_k^T (+ cage), J_k by forward-mode autodiff."""
    jac = dyn.com_jacobians(robot, q)
    m = kin.link_masses(robot)
    angles = jax.jacfwd(kin.link_angles)(q)  # (4, 6)
    inertia = jnp.stack([robot.thigh_inertia, robot.shank_inertia] * 2)
    M = jnp.einsum("k,kai,kaj->ij", m, jac, jac) + jnp.einsum("k,ki,kj->ij", inertia, angles, angles)
    return M.at[0, 0].add(robot.cage_mass if robot.with_cage else 0.0)


def _bias_autodiff(robot, q, qd):
    """Reference h = sum_k m_k J_k^T (Jdot_k qd - g), Jdot_k qd by jvp of jvp."""
    pos = lambda qq: kin.link_com_positions(robot, qq)
    _, accel = jax.jvp(lambda qq: jax.jvp(pos, (qq,), (qd,))[1], (q,), (qd,))
    gravity = jnp.array([0.0, -robot.gravity])
    return jnp.einsum("k,kai,ka->i", kin.link_masses(robot), dyn.com_jacobians(robot, q), accel - gravity)


@pytest.mark.parametrize("with_cage", [False, True])
def test_closed_form_terms_match_autodiff_of_the_kinematics(x64, with_cage):
    robot = afcjax.RobotParams(thigh_com=0.11, shank_com=0.14, with_cage=with_cage)
    q, qd = _random_states(50, seed=3)
    M = jax.vmap(lambda a: afcjax.mass_matrix(robot, a))(q)
    np.testing.assert_allclose(M, jax.vmap(lambda a: _mass_matrix_autodiff(robot, a))(q), rtol=1e-12, atol=1e-12)
    h = jax.vmap(lambda a, b: afcjax.bias_forces(robot, a, b))(q, qd)
    np.testing.assert_allclose(h, jax.vmap(lambda a, b: _bias_autodiff(robot, a, b))(q, qd), rtol=1e-12, atol=1e-10)


def test_mass_matrix_symmetric_positive_definite(x64):
    robot = afcjax.RobotParams()
    q, _ = _random_states(50)
    M = jax.vmap(lambda qq: afcjax.mass_matrix(robot, qq))(q)
    np.testing.assert_allclose(M, jnp.swapaxes(M, 1, 2), atol=1e-14)
    assert float(jnp.min(jnp.linalg.eigvalsh(M))) > 0


def test_bias_forces_match_euler_lagrange(x64):
    """h(q, qd) = d/dt(dT/dqd) - dL/dq - M qdd terms, from autodiff of L = T - V."""
    robot = afcjax.RobotParams()
    q, qd = _random_states(20, seed=1)

    def reference(q, qd):
        lag = lambda q, qd: dyn.kinetic_energy(robot, q, qd) - dyn.potential_energy(robot, q)
        mdot_qd = jax.jvp(lambda qq: afcjax.mass_matrix(robot, qq) @ qd, (q,), (qd,))[1]
        return mdot_qd - jax.grad(lag, 0)(q, qd)

    got = jax.vmap(lambda a, b: afcjax.bias_forces(robot, a, b))(q, qd)
    want = jax.vmap(reference)(q, qd)
    np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-10)


def test_total_mass_and_cage_inertia(x64):
    robot = afcjax.RobotParams()
    q, _ = _random_states(1, seed=2)
    M = afcjax.mass_matrix(robot, q[0])
    assert float(M[1, 1]) == pytest.approx(6.5, rel=1e-12)  # vertical: robot mass only
    caged = afcjax.mass_matrix(robot.replace(with_cage=True), q[0])
    diff = np.array(caged - M)
    assert diff[0, 0] == pytest.approx(5.8)
    diff[0, 0] = 0.0
    assert np.all(diff == 0.0)  # horizontal-only inertia


def _energy_series(ground, dt, q0, qd0, duration=1.0, robot=afcjax.RobotParams()):
    """Total energy (J) at the start of every step of an unactuated run, shape (duration / dt,)."""
    cfg = afcjax.SimConfig(dt=dt)

    def body(carry, _):
        q, qd = carry
        q1, qd1, info = integrator.step(integrator.Model(robot, ground, cfg), integrator.State.of(q, qd),
                                        integrator.Control(jnp.zeros(3), jnp.zeros(2)))
        return (q1, qd1), dyn.total_energy(robot, q, qd, info.spring_energy)

    _, energy = jax.jit(lambda: jax.lax.scan(body, (q0, qd0), None, length=int(round(duration / dt))))()
    return np.asarray(energy)


def _energy_drift(ground, dt, q0, qd0, duration=1.0):
    energy = _energy_series(ground, dt, q0, qd0, duration)
    return float(np.max(np.abs(energy - energy[0])) / energy[0])


NO_GROUND = dict(potholes=[(-1e3, 2e3)], friction=0.0, pothole_depth=10.0)  # one pothole over everything


def test_free_fall_energy_error_is_symplectic_eulers_offset_not_a_drift(x64):
    """Issue 13 item 12. Under uniform gravity, semi-implicit Euler changes the energy by exactly -m g^2 dt^2 / 2
    per step (v+ = v - g dt, y+ = y + dt v+), i.e. the shadow energy E + m g dt v_y / 2 is conserved: the error
    grows with the fall speed and is O(dt). Without gravity a tumbling robot (M(q) changing) keeps its energy
    to 1e-4 of 1.4 J over 8 s at dt = 4e-4, an oscillating error, no secular drift from the configuration-dependent
    mass matrix."""
    ground = terrain.ground([-1e9], [1.0], [0.0], **NO_GROUND)
    q0 = jnp.array([0.0, 1.5, 0.15, -0.25, -0.2, -0.05])
    qd0 = jnp.array([0.3, 0.5, 1.0, -1.0, 0.5, 0.2])
    robot = afcjax.RobotParams()
    m, g = float(robot.total_mass), float(robot.gravity)
    for dt in (1e-4, 5e-5):
        energy = _energy_series(ground, dt, q0, qd0, 2.0, robot)
        steps = np.arange(energy.size)
        # rtol 2 %: the legs' tumbling, coupled to the fall through M(q), adds about 1 % to the offset (measured)
        np.testing.assert_allclose(energy - energy[0], -0.5 * m * g**2 * dt**2 * steps, rtol=2e-2, atol=1e-9)
    weightless = _energy_series(ground, 4e-4, q0, qd0, 8.0, afcjax.RobotParams(gravity=0.0))
    assert np.max(np.abs(weightless - weightless[0])) < 1e-4 * weightless[0]  # measured 7.6e-5, 2.1e-5 at the end


def test_energy_conserved_without_ground_damping_or_actuation(x64):
    """Ground off (one pothole over everything), no torques: a tumbling robot in free fall."""
    ground = terrain.ground([-1e9], [1.0], [0.0], potholes=[(-1e3, 2e3)], friction=0.0, pothole_depth=10.0)
    q0 = jnp.array([0.0, 1.5, 0.15, -0.25, -0.2, -0.05])
    qd0 = jnp.array([0.3, 0.5, 1.0, -1.0, 0.5, 0.2])
    assert _energy_drift(ground, 1e-4, q0, qd0) < 1e-3


def test_energy_conserved_with_ground_springs_and_no_damping(x64):
    """Frictionless undamped ground (k = 48e4 N/m): the robot drops, bounces and folds.

    Symplectic Euler's energy error is O(dt) and dominated by contact onsets
    between grid points: 1.8e-2 at dt = 1e-4, 1.6e-3 at 1e-5, 3.3e-4 at 2e-6
    (docs/model.md), so the check runs at dt = 2e-6.
    """
    ground = afcjax.flat_ground(48e4, 0.0, friction=0.0)
    q0 = jnp.array([0.0, 0.62, 0.15, -0.25, -0.15, -0.25])
    assert _energy_drift(ground, 2e-6, q0, jnp.zeros(6)) < 1e-3


def test_generalized_actuation_is_the_actuation_map():
    tau = jnp.array([1.5, -2.0, 0.7])
    np.testing.assert_allclose(dyn.generalized_actuation(tau), dyn.ACTUATION @ tau, rtol=1e-7)
