"""Differentiable per-walk objectives from a ``WalkResult`` (for one walk; ``vmap`` over a batch).

Rows of ``records`` after a fall are zero, so a cycle the walk did not reach
counts with u_f = 0: its tracking error is 1 (a fall costs one unit per
missing cycle) and it pulls a soft minimum of u_f to 0. These terms are
discrete in the number of cycles reached, so they carry no gradient of their
own; gradients come from the cycles that were walked.
"""
from __future__ import annotations

import jax.numpy as jnp
from jax.scipy.special import logsumexp

from afcjax.physics.params import RobotParams
from afcjax.sim.records import WalkResult


def tracking_error(result: WalkResult, desired_speed, skip: int = 0):
    """Mean over cycles skip.. of ((u_f - u_fd) / u_fd)^2 (dimensionless; u_fd in m/s, a scalar)."""
    u_f = result.records.u_f[skip:]
    return jnp.mean(((u_f - desired_speed) / desired_speed) ** 2)


def cost_of_transport(result: WalkResult, robot: RobotParams, min_distance: float = 0.05):
    """Actuator work / (m g distance) (dimensionless; ``WalkResult.actuator_work``), the distance floored at
    ``min_distance`` (m) so a walk that falls at once stays finite."""
    distance = jnp.maximum(result.distance, min_distance)
    return result.actuator_work / (robot.total_mass * robot.gravity * distance)


def soft_min(values, temperature):
    """-T log(mean exp(-values / T)) (the values' units): a smooth lower bound-like minimum, within
    T log(n) of the true minimum of n values and equal to it as T -> 0."""
    return -temperature * (logsumexp(-values / temperature) - jnp.log(values.shape[-1]))


def soft_min_speed(result: WalkResult, temperature: float = 0.05, skip: int = 0):
    """``soft_min`` of u_f over cycles skip.. (m/s): near 0 when the walk stalled or fell, else its
    slowest touchdowns; a smooth surrogate of walking through."""
    return soft_min(result.records.u_f[skip:], temperature)
