"""Full-order rigid-body dynamics of the floating-base planar biped (6 DOF).

Equations of motion (Lagrange):

    M(q) qdd + h(q, qd) = B tau + J_c(q)^T f_c

``M = sum_k m_k J_k^T J_k + I_k a_k a_k^T (+ m_cage e_x e_x^T)``: J_k is the
2x6 Jacobian of link k's CoM, a_k = d(phi_k)/dq the (constant) angular
Jacobian of its absolute angle. ``h = sum_k m_k J_k^T (Jdot_k qd - g_vec)``:
Coriolis, centrifugal and gravity terms. This is exactly the Euler-Lagrange form
of T = 1/2 qd^T M qd, V = g sum m_k y_k, because the link angular velocities are
linear in qd with constant coefficients. Both are evaluated in closed form,
leg by leg (``_leg_terms``); tests check them against forward-mode autodiff of
the kinematics (``com_jacobians``) and against autodiff of the Lagrangian.

Actuation ``B tau`` (tau = [hip, knee A, knee B], N*m): the hip motor acts
between the thighs on the hip angle theta_B - theta_A; knee motors on psi_A and
psi_B.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from afcjax.physics import kinematics as kin
from afcjax.physics import trig
from afcjax.physics.params import RobotParams

# NumPy constant (not jnp): it takes the dtype of the traced values it meets, so float64 stays float64.
# Joint-to-generalised-force map B (6, 3): columns hip (theta_B - theta_A), knee A, knee B.
ACTUATION = np.array(
    [
        [0.0, 0.0, 0.0],
        [0.0, 0.0, 0.0],
        [-1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 0.0, 1.0],
    ]
)


def _cage_mass(robot: RobotParams):
    return robot.cage_mass if robot.with_cage else 0.0


def com_jacobians(robot: RobotParams, q):
    """Jacobians (5, 2, 6) of the link CoMs of ``kinematics.link_com_positions`` (autodiff)."""
    return jax.jacfwd(lambda qq: kin.link_com_positions(robot, qq))(q)


def leg_inertia(robot: RobotParams, cos_psi):
    """(m_tt, m_tp, m_pp): one leg's own 2x2 block of M in (theta, psi), kg*m^2, at knee angle cos(psi).

    m_tt = m_t a1^2 + m_s (l1^2 + a2^2 + 2 l1 a2 cos psi) + I_t + I_s, m_tp = m_s (a2^2 + l1 a2 cos psi) + I_s,
    m_pp = m_s a2^2 + I_s. Also the swing leg's inertia in the gait's feed-forward (``afcjax.control.gait``).
    """
    m_t, m_s = robot.thigh_mass, robot.shank_mass
    l1, a1, a2 = robot.thigh_length, robot.thigh_com, robot.shank_com
    i_t, i_s = robot.thigh_inertia, robot.shank_inertia
    m_tt = m_t * a1**2 + m_s * (l1**2 + a2**2 + 2.0 * l1 * a2 * cos_psi) + i_t + i_s
    m_tp = m_s * (a2**2 + l1 * a2 * cos_psi) + i_s
    m_pp = m_s * a2**2 + i_s
    return m_tt, m_tp, m_pp


def _leg_terms(robot: RobotParams, theta, psi, theta_dot, psi_dot):
    """Closed-form per-leg pieces of M and h (one leg; thigh angle theta, knee psi).

    With u(phi) = (sin phi, -cos phi), e(phi) = du/dphi, phi0 = theta,
    phi1 = theta + psi, the thigh CoM is hip + a1 u0 and the shank CoM
    hip + l1 u0 + a2 u1. Returns (g_theta (2,), g_psi (2,), M_leg (2, 2), h_base (2,), h_leg (2,)):
    base-leg coupling columns, the leg's own 2x2 block, and its bias forces on
    the base and on (theta, psi).
    """
    m_t, m_s = robot.thigh_mass, robot.shank_mass
    l1, a1, a2 = robot.thigh_length, robot.thigh_com, robot.shank_com
    phi1, phi1_dot = theta + psi, theta_dot + psi_dot
    u0 = jnp.stack([trig.sin(theta), -trig.cos(theta)])
    u1 = jnp.stack([trig.sin(phi1), -trig.cos(phi1)])
    e0 = jnp.stack([trig.cos(theta), trig.sin(theta)])
    e1 = jnp.stack([trig.cos(phi1), trig.sin(phi1)])
    dshank_dtheta = l1 * e0 + a2 * e1
    g_theta = m_t * a1 * e0 + m_s * dshank_dtheta
    g_psi = m_s * a2 * e1
    m_tt, m_tp, m_pp = leg_inertia(robot, trig.cos(psi))
    gravity = jnp.stack([jnp.zeros_like(robot.gravity), -jnp.asarray(robot.gravity)])
    # CoM accelerations at zero qdd, minus gravity (centripetal terms only: angles enter linearly).
    b_thigh = -a1 * theta_dot**2 * u0 - gravity
    b_shank = -l1 * theta_dot**2 * u0 - a2 * phi1_dot**2 * u1 - gravity
    h_base = m_t * b_thigh + m_s * b_shank
    dot = lambda a, b: a[0] * b[0] + a[1] * b[1]
    h_leg = jnp.stack([m_t * a1 * dot(e0, b_thigh) + m_s * dot(dshank_dtheta, b_shank), m_s * a2 * dot(e1, b_shank)])
    block = jnp.stack([jnp.stack([m_tt, m_tp]), jnp.stack([m_tp, m_pp])])
    return g_theta, g_psi, block, h_base, h_leg


def mass_matrix(robot: RobotParams, q):
    """Generalised mass matrix M(q) (6, 6), kg / kg*m / kg*m^2 blocks; symmetric positive definite.

    Closed form (``_leg_terms``); equal to the module docstring's
    sum_k m_k J_k^T J_k + I_k a_k a_k^T (tests/test_dynamics.py checks it against autodiff).
    """
    zero = jnp.zeros((), jnp.result_type(q, robot.thigh_mass))
    ga_t, ga_p, ma, _, _ = _leg_terms(robot, q[2], q[3], zero, zero)
    gb_t, gb_p, mb, _, _ = _leg_terms(robot, q[4], q[5], zero, zero)
    m = robot.total_mass
    rows = [
        [m + _cage_mass(robot), zero, ga_t[0], ga_p[0], gb_t[0], gb_p[0]],
        [zero, m + zero, ga_t[1], ga_p[1], gb_t[1], gb_p[1]],
        [ga_t[0], ga_t[1], ma[0, 0], ma[0, 1], zero, zero],
        [ga_p[0], ga_p[1], ma[1, 0], ma[1, 1], zero, zero],
        [gb_t[0], gb_t[1], zero, zero, mb[0, 0], mb[0, 1]],
        [gb_p[0], gb_p[1], zero, zero, mb[1, 0], mb[1, 1]],
    ]
    return jnp.stack([jnp.stack([jnp.asarray(v, zero.dtype) for v in row]) for row in rows])


def bias_forces(robot: RobotParams, q, qd):
    """h(q, qd) (6,): Coriolis/centrifugal plus gravity generalised forces (N or N*m), closed form."""
    _, _, _, hb_a, ha = _leg_terms(robot, q[2], q[3], qd[2], qd[3])
    _, _, _, hb_b, hb = _leg_terms(robot, q[4], q[5], qd[4], qd[5])
    hip_weight = jnp.stack([jnp.zeros_like(robot.gravity), robot.hip_mass * robot.gravity])
    base = hip_weight + hb_a + hb_b
    return jnp.concatenate([base, ha, hb])


def kinetic_energy(robot: RobotParams, q, qd):
    """Kinetic energy 1/2 qd^T M qd (J), cage included when enabled."""
    return 0.5 * qd @ mass_matrix(robot, q) @ qd


def potential_energy(robot: RobotParams, q):
    """Gravitational potential energy (J) relative to the ground plane y = 0."""
    y = kin.link_com_positions(robot, q)[:, 1]
    return robot.gravity * jnp.sum(kin.link_masses(robot) * y)


def total_energy(robot: RobotParams, q, qd, contact_energy=0.0):
    """Mechanical energy (J): kinetic + gravitational + stored ground-spring energy."""
    return kinetic_energy(robot, q, qd) + potential_energy(robot, q) + contact_energy


def generalized_actuation(tau):
    """Generalised forces (6,) of joint torques ``tau`` = [hip, knee A, knee B] (N*m): ``ACTUATION @ tau``."""
    zero = jnp.zeros_like(tau[0])
    return jnp.stack([zero, zero, -tau[0], tau[1], tau[0], tau[2]])
