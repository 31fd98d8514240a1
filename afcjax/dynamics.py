"""Full-order rigid-body dynamics of the floating-base planar biped (6 DOF).

Equations of motion (Lagrange):

    M(q) qdd + h(q, qd) = B tau + J_c(q)^T f_c

``M = sum_k m_k J_k^T J_k + I_k a_k a_k^T (+ m_cage e_x e_x^T)``: J_k is the
2x6 Jacobian of link k's CoM (obtained by forward-mode autodiff of the
kinematics), a_k = d(phi_k)/dq the (constant) angular Jacobian of its absolute
angle. ``h = sum_k m_k J_k^T (Jdot_k qd) - sum_k m_k J_k^T g_vec``: Coriolis,
centrifugal and gravity terms; Jdot_k qd is the second directional derivative
of the CoM position along qd (autodiff jvp-of-jvp). This is exactly the
Euler-Lagrange form of T = 1/2 qd^T M qd, V = g sum m_k y_k, because the link
angular velocities are linear in qd with constant coefficients.

Actuation ``B tau`` (tau = [hip, knee A, knee B], N*m): the hip motor acts
between the thighs on the hip angle theta_B - theta_A; knee motors on psi_A and
psi_B.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from afcjax import kinematics as kin
from afcjax.params import RobotParams

# NumPy constants (not jnp): they take the dtype of the traced values they meet, so float64 stays float64.
# Angular Jacobians: link absolute angles [thigh A, shank A, thigh B, shank B] w.r.t. q.
_ANGLE_JACOBIAN = np.array(
    [
        [0.0, 0.0, 1.0, 0.0, 0.0, 0.0],
        [0.0, 0.0, 1.0, 1.0, 0.0, 0.0],
        [0.0, 0.0, 0.0, 0.0, 1.0, 0.0],
        [0.0, 0.0, 0.0, 0.0, 1.0, 1.0],
    ]
)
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


def _link_inertias(robot: RobotParams):
    return jnp.stack(
        [
            jnp.asarray(robot.thigh_inertia),
            jnp.asarray(robot.shank_inertia),
            jnp.asarray(robot.thigh_inertia),
            jnp.asarray(robot.shank_inertia),
        ]
    )


def _cage_mass(robot: RobotParams):
    return robot.cage_mass if robot.with_cage else 0.0


def com_jacobians(robot: RobotParams, q):
    """Jacobians (5, 2, 6) of the link CoMs of ``kinematics.link_com_positions``."""
    return jax.jacfwd(lambda qq: kin.link_com_positions(robot, qq))(q)


def mass_matrix(robot: RobotParams, q):
    """Generalised mass matrix M(q) (6, 6), kg / kg*m / kg*m^2 blocks; symmetric positive definite."""
    jac = com_jacobians(robot, q)
    m = kin.link_masses(robot)
    translational = jnp.einsum("k,kai,kaj->ij", m, jac, jac)
    rotational = jnp.einsum("k,ki,kj->ij", _link_inertias(robot), _ANGLE_JACOBIAN, _ANGLE_JACOBIAN)
    cage = jnp.zeros((6, 6), dtype=translational.dtype).at[0, 0].set(_cage_mass(robot))
    return translational + rotational + cage


def bias_forces(robot: RobotParams, q, qd):
    """h(q, qd) (6,): Coriolis/centrifugal plus gravity generalised forces (N or N*m)."""
    pos = lambda qq: kin.link_com_positions(robot, qq)
    vel = lambda qq: jax.jvp(pos, (qq,), (qd,))[1]
    _, accel_bias = jax.jvp(vel, (q,), (qd,))  # (5, 2): Jdot qd per link
    jac = com_jacobians(robot, q)
    m = kin.link_masses(robot)
    gravity = jnp.stack([jnp.zeros_like(robot.gravity), -jnp.asarray(robot.gravity)])
    return jnp.einsum("k,kai,ka->i", m, jac, accel_bias - gravity[None, :])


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
    """Generalised forces (6,) of joint torques ``tau`` = [hip, knee A, knee B] (N*m)."""
    return ACTUATION @ tau
