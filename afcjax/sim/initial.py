"""The touchdown configuration a walk starts from (cycle 0), from the gait and the first command."""
from __future__ import annotations

import jax
import jax.numpy as jnp

from afcjax.control.policy import Command
from afcjax.physics import kinematics as kin
from afcjax.physics.params import hip_above_com
from afcjax.sim.types import WalkParams


def initial_state(params: WalkParams, command: Command):
    """Touchdown configuration for cycle 0: leg A's foot at x = 0 (stance), leg B's at -L_S.

    The CoM is x_i = L_S - x_fc behind the stance foot at ``gait.com_height``;
    the hip moves forward at ``gait.initial_speed`` with both feet at rest.
    Returns (q, qd).
    """
    robot, gait = params.robot, params.gait
    x_i = command.step_length - command.final_com_x
    target = jnp.stack([-x_i, jnp.asarray(gait.com_height)])
    front = jnp.zeros(2)
    rear = jnp.stack([-command.step_length, jnp.zeros_like(command.step_length)])
    hip = target + jnp.stack([jnp.zeros_like(x_i), hip_above_com(robot)])

    def config(hip):
        ta, pa = kin.leg_inverse_kinematics(robot, front - hip)
        tb, pb = kin.leg_inverse_kinematics(robot, rear - hip)
        return jnp.stack([hip[0], hip[1], ta, pa, tb, pb])

    for _ in range(8):  # fixed-point on the hip so the CoM lands on target
        hip = hip + target - kin.com_position(robot, config(hip))
    q = config(hip)
    hip_velocity = jnp.stack([jnp.asarray(gait.initial_speed), jnp.zeros_like(x_i)])
    jac = jax.jacfwd(lambda qq: kin.foot_positions(robot, qq))(q)  # (2, 2, 6)
    rates_a = jnp.linalg.solve(jac[0][:, 2:4], -hip_velocity)
    rates_b = jnp.linalg.solve(jac[1][:, 4:6], -hip_velocity)
    qd = jnp.concatenate([hip_velocity, rates_a, rates_b])
    return q, qd
