"""Planar kinematics of the 4-link biped.

Generalised coordinates (6,), the same order as the MJCF model in
``afcjax.mjx``::

    q = [x_hip, y_hip, theta_A, psi_A, theta_B, psi_B]

``x_hip, y_hip``: hip position in the world (m), x forward, y up, ground at
y = 0. ``theta_L``: absolute angle of leg L's thigh from the downward vertical,
counter-clockwise positive (theta > 0 puts the knee ahead of the hip).
``psi_L``: relative knee angle (shank absolute angle = theta + psi); psi < 0 is
flexion (the foot moves behind the thigh line), as in a human knee.

A unit vector at absolute angle phi from the downward vertical is
``(sin phi, -cos phi)``.
"""
from __future__ import annotations

import jax.numpy as jnp

from afcjax.physics import trig
from afcjax.physics.params import RobotParams

LEG_A, LEG_B = 0, 1
NQ = 6


def _down(phi):
    return jnp.stack([trig.sin(phi), -trig.cos(phi)], axis=-1)


def leg_angles(q, leg):
    """(thigh absolute angle, knee relative angle) of ``leg`` (0 = A, 1 = B; may be traced)."""
    theta = jnp.where(leg == LEG_A, q[2], q[4])
    psi = jnp.where(leg == LEG_A, q[3], q[5])
    return theta, psi


def link_angles(q):
    """Absolute angles (4,) of [thigh A, shank A, thigh B, shank B] (rad)."""
    return jnp.stack([q[2], q[2] + q[3], q[4], q[4] + q[5]])


def knee_positions(robot: RobotParams, q):
    """Knee positions (2, 2): rows leg A, leg B (m)."""
    hip = q[:2]
    return jnp.stack([hip + robot.thigh_length * _down(q[2]), hip + robot.thigh_length * _down(q[4])])


def foot_positions(robot: RobotParams, q):
    """Point-foot positions (2, 2): rows leg A, leg B; columns x, y (m)."""
    knees = knee_positions(robot, q)
    phi = link_angles(q)
    return knees + robot.shank_length * _down(jnp.stack([phi[1], phi[3]]))


def link_com_positions(robot: RobotParams, q):
    """CoM positions (5, 2) of [hip, thigh A, shank A, thigh B, shank B] (m)."""
    hip = q[:2]
    knees = knee_positions(robot, q)
    phi = link_angles(q)
    return jnp.stack(
        [
            hip,
            hip + robot.thigh_com * _down(phi[0]),
            knees[0] + robot.shank_com * _down(phi[1]),
            hip + robot.thigh_com * _down(phi[2]),
            knees[1] + robot.shank_com * _down(phi[3]),
        ]
    )


def link_masses(robot: RobotParams):
    """Masses (5,) in the order of ``link_com_positions`` (kg)."""
    return jnp.stack(
        [
            jnp.asarray(robot.hip_mass),
            jnp.asarray(robot.thigh_mass),
            jnp.asarray(robot.shank_mass),
            jnp.asarray(robot.thigh_mass),
            jnp.asarray(robot.shank_mass),
        ]
    )


def com_position(robot: RobotParams, q):
    """Whole-robot CoM (2,) in m (the cage is not part of the CoM).

    Sums unrolled over the 5 links: under vmap this fuses, a ``reduce`` would not.
    """
    m = link_masses(robot)
    pos = link_com_positions(robot, q)
    weighted = sum((m[k] * pos[k] for k in range(1, 5)), m[0] * pos[0])
    return weighted / robot.total_mass


def leg_inverse_kinematics(robot: RobotParams, offset):
    """Thigh angle and knee angle putting the foot at ``offset`` (2,) from the hip.

    Knee-forward (psi <= 0) branch. Targets beyond reach are pulled in to 99.9 %
    of the straight leg (and closer than 5 % of it pushed out), so the result is
    always finite. Returns (theta, psi) in rad.
    """
    l1, l2 = robot.thigh_length, robot.shank_length
    r2 = jnp.sum(offset**2)
    r_max, r_min = 0.999 * (l1 + l2), 0.05 * (l1 + l2)
    r = jnp.clip(jnp.sqrt(jnp.maximum(r2, r_min**2)), r_min, r_max)
    cos_psi = jnp.clip((r**2 - l1**2 - l2**2) / (2.0 * l1 * l2), -1.0, 1.0)
    psi = -jnp.arccos(cos_psi)
    gamma = jnp.arctan2(offset[0], -offset[1])
    beta = jnp.arctan2(l2 * trig.sin(psi), l1 + l2 * trig.cos(psi))
    return gamma - beta, psi
