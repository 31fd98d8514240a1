"""Low-level gait generator and tracking controller (model-notes section 4).

Phase variable (dimensionless, 0 at touchdown, 1 at the commanded touchdown):

    s = (x_com - x_stance + x_i) / (x_i + x_fc)

with x_stance the stance foot's x at touchdown, x_i the CoM distance behind
it then, x_fc the commanded final CoM position ahead of it.

Outputs and their targets:
- stance leg: virtual telescopic leg from the stance foot to the hip, length
  target r_d so the hip sits at y_com_d + (y_hip - y_com) (the CoM height is
  held at ``com_height``); force = weight feed-forward + spring-damper,
  realised by the stance knee torque tau = F dr/dpsi. With
  ``ground_reference`` = 1 the target is measured from the ground surface
  (y = 0) under the foot instead of from the foot, so a foot that lifts off or
  bounces on a stiff, undamped ground is pressed back and damped by the leg.
- swing foot: world target x_d = x_sw0 + (x_stance + L_S - x_sw0) b(s),
  b the minimum-jerk step 10 s^3 - 15 s^4 + 6 s^5 on [0, 1]; y_d = clearance
  64 s^3 (1 - s)^3 on [0, 1] (peak ``clearance`` at s = 1/2), continued
  downwards as -clearance 64 (s - 1)^3 for s > 1 so the foot always lands.
  Both profiles have zero first and second derivatives at s = 0 and s = 1
  (and are held constant for s < 0), so the target accelerations, and with
  them the swing feed-forward torque, are continuous in s: a touchdown that
  moves across a step boundary moves the walk continuously (docs/model.md
  sections 5 and 8).
  Inverse kinematics gives swing thigh and knee targets, tracked by PD plus
  (scaled by ``swing_feedforward``) the inverse dynamics of the swing leg as a
  two-link pendulum on a fixed hip, M_leg(psi) q_d'' + G(q) (the hip motor
  drives the swing thigh against the stance thigh).
Target velocities and accelerations are the exact first and second time
derivatives of the targets along the current motion (nested forward-mode
autodiff, generalised accelerations taken as zero), so the PD acts on tracking
errors only. docs/model.md section 5 has the equations and measurements.
"""
from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from afcjax.physics import dynamics as dyn
from afcjax.physics import kinematics as kin
from afcjax.physics import trig
from afcjax.physics.params import GaitParams, RobotParams


SWING_HEIGHT_SCALE = 64.0  # 64 s^3 (1 - s)^3 peaks at 1 for s = 1/2; its mirror -64 (s - 1)^3 is the descent past s = 1


class GaitPhase(NamedTuple):
    """Per-cycle quantities the controller needs (all scalars).

    stance: stance leg (0 = A, 1 = B, int32); stance_x: stance foot x at
    touchdown (m); swing_x0: swing foot x at touchdown (m); x_i: CoM distance
    behind the stance foot at touchdown (m); step_length, final_com_x: the
    cycle's commanded L_S and x_fc (m).
    """

    stance: Any
    stance_x: Any
    swing_x0: Any
    x_i: Any
    step_length: Any
    final_com_x: Any


def phase(robot: RobotParams, cyc: GaitPhase, q):
    """Gait phase s(q) (dimensionless)."""
    x_com = kin.com_position(robot, q)[0]
    return (x_com - cyc.stance_x + cyc.x_i) / (cyc.x_i + cyc.final_com_x)


def minimum_jerk(s):
    """10 s^3 - 15 s^4 + 6 s^5 on [0, 1], 0 below and 1 above: zero first and second derivatives at both ends."""
    s = jnp.clip(s, 0.0, 1.0)
    return s * s * s * (10.0 + s * (-15.0 + 6.0 * s))


def swing_height(s):
    """Swing-foot height profile in units of the clearance: 64 s^3 (1 - s)^3 on [0, 1] (peak 1 at s = 1/2),
    0 for s < 0 and -64 (s - 1)^3 for s > 1 (the foot keeps descending until it lands). C^2 everywhere."""
    rise = jnp.clip(s, 0.0, 1.0)
    below = jnp.maximum(s - 1.0, 0.0)
    return SWING_HEIGHT_SCALE * (rise * (1.0 - rise)) ** 3 - SWING_HEIGHT_SCALE * below**3


def swing_foot_target(gait: GaitParams, cyc: GaitPhase, s):
    """World position (2,) the swing foot should be at for phase ``s`` (m): x by ``minimum_jerk``,
    y = clearance ``swing_height(s)``."""
    x = cyc.swing_x0 + (cyc.stance_x + cyc.step_length - cyc.swing_x0) * minimum_jerk(s)
    y = gait.clearance * swing_height(s)
    return jnp.stack([x, y])


def _targets(robot: RobotParams, gait: GaitParams, cyc: GaitPhase, q):
    """(virtual stance-leg length target and actual length, swing thigh and knee targets)."""
    swing = 1 - cyc.stance
    feet = kin.foot_positions(robot, q)
    stance_foot = feet[cyc.stance]
    hip = q[:2]
    com = kin.com_position(robot, q)
    hip_y_target = gait.com_height + (hip[1] - com[1])
    foot_y_ref = (1.0 - gait.ground_reference) * stance_foot[1]
    r_target = jnp.sqrt((hip[0] - stance_foot[0]) ** 2 + (hip_y_target - foot_y_ref) ** 2)
    r = jnp.sqrt(jnp.sum((hip - stance_foot) ** 2))
    foot_target = swing_foot_target(gait, cyc, phase(robot, cyc, q))
    theta_d, psi_d = kin.leg_inverse_kinematics(robot, foot_target - hip)
    theta_st, _ = kin.leg_angles(q, cyc.stance)
    hip_angle = jnp.where(swing == kin.LEG_B, theta_d - theta_st, theta_st - theta_d)
    hip_angle = jnp.clip(hip_angle, robot.hip_angle_min, robot.hip_angle_max)
    theta_d = jnp.where(swing == kin.LEG_B, theta_st + hip_angle, theta_st - hip_angle)
    psi_d = jnp.clip(psi_d, robot.knee_angle_min, robot.knee_angle_max)
    return jnp.stack([r_target, r, theta_d, psi_d])


def _swing_feedforward(robot: RobotParams, theta, psi, theta_dd, psi_dd):
    """Swing-leg torques (thigh, knee) in N*m that give the target accelerations on a fixed hip.

    The swing leg as a two-link pendulum hanging from an unaccelerated hip: tau = M(psi) [theta_dd,
    psi_dd] + C(psi, rates) + G(theta, psi) with the leg blocks of docs/model.md section 2; the
    velocity terms are left out (the PD acts on the rates).
    """
    mt, ms, a1, a2, l1 = robot.thigh_mass, robot.shank_mass, robot.thigh_com, robot.shank_com, robot.thigh_length
    g = robot.gravity
    m_tt, m_tp, m_pp = dyn.leg_inertia(robot, trig.cos(psi))
    g_t = g * ((mt * a1 + ms * l1) * trig.sin(theta) + ms * a2 * trig.sin(theta + psi))
    g_p = g * ms * a2 * trig.sin(theta + psi)
    return m_tt * theta_dd + m_tp * psi_dd + g_t, m_tp * theta_dd + m_pp * psi_dd + g_p


def joint_torques(robot: RobotParams, gait: GaitParams, cyc: GaitPhase, q, qd):
    """Joint torques (3,) [hip, knee A, knee B] in N*m, saturated at the robot's limits."""
    targets = lambda qq: _targets(robot, gait, cyc, qq)
    rates_of = lambda qq: jax.jvp(targets, (qq,), (qd,))
    (values, rates), (_, accels) = jax.jvp(rates_of, (q,), (qd,))
    r_target, r, theta_d, psi_d = values
    r_target_dot, r_dot, theta_d_dot, psi_d_dot = rates
    swing = 1 - cyc.stance
    theta_sw, psi_sw = kin.leg_angles(q, swing)
    theta_sw_dot = jnp.where(swing == kin.LEG_A, qd[2], qd[4])
    psi_sw_dot = jnp.where(swing == kin.LEG_A, qd[3], qd[5])
    _, psi_st = kin.leg_angles(q, cyc.stance)

    feet = kin.foot_positions(robot, q)
    height = jnp.maximum(q[1] - feet[cyc.stance, 1], 0.05)
    weight = robot.total_mass * robot.gravity * r / height
    leg_force = weight + gait.leg_stiffness * (r_target - r) + gait.leg_damping * (r_target_dot - r_dot)
    l1, l2 = robot.thigh_length, robot.shank_length
    dr_dpsi = -l1 * l2 * trig.sin(psi_st) / jnp.maximum(r, 1e-3)
    tau_stance_knee = leg_force * dr_dpsi

    ff_thigh, ff_knee = _swing_feedforward(robot, theta_sw, psi_sw, accels[2], accels[3])
    thigh_pd = gait.hip_kp * (theta_d - theta_sw) + gait.hip_kd * (theta_d_dot - theta_sw_dot) + gait.swing_feedforward * ff_thigh
    tau_hip = jnp.where(swing == kin.LEG_B, thigh_pd, -thigh_pd)
    tau_swing_knee = (gait.knee_kp * (psi_d - psi_sw) + gait.knee_kd * (psi_d_dot - psi_sw_dot)
                      + gait.swing_feedforward * ff_knee)

    knee_a = jnp.where(cyc.stance == kin.LEG_A, tau_stance_knee, tau_swing_knee)
    knee_b = jnp.where(cyc.stance == kin.LEG_B, tau_stance_knee, tau_swing_knee)
    tau = jnp.stack([tau_hip, knee_a, knee_b])
    limits = jnp.stack([robot.hip_torque_max, robot.knee_torque_max, robot.knee_torque_max])
    return jnp.clip(tau, -limits, limits)
