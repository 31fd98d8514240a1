"""Checks across the parameter groups of a walk (``check_walk``): one batch shape, the ground holds the robot,
the time step is where the integrator is trusted.

Time step against the ground (``check_time_step``). The integrator (``afcjax.physics.integrator``) takes
the ground spring explicitly and the ground damper implicitly. For a foot of effective mass m on a spring k
with damper c, a step of semi-implicit Euler on the test equation m x'' = -k x - c x' (damper at the end of
the step) is stable when

    k dt^2 / m < 4 + 2 c dt / m,   i.e.   dt < (c + sqrt(c^2 + 4 k m)) / k,

2 sqrt(m / k) without damping. Beyond it the penetration grows step by step and the walk ends within a
cycle or two in ``stall``, ``hip_collapse`` or ``foot_in_pothole``: the integrator's failure, reported as
the robot's. m is bounded below over every posture by ``foot_mass_bound``: adding mass anywhere only
raises a point's effective mass (M grows, so J M^-1 J^T shrinks), so the bound is the shank alone with
every other link massless, a free planar body of mass m_s and inertia I_s about its CoM pushed at the foot,
r = shank_length - shank_com from its CoM: 1 / m <= 1 / m_s + r^2 / I_s. The feet decouple in this bound,
so it holds for both feet together too. Measured (``python -m analysis.integrator_limits``, docs/model.md
section 4): within the bound every walk ended as at dt = 1e-5 s; beyond it most fell.

The ground against the robot's weight (``check_ground_carries``): a foot that sinks ``terrain.pothole_depth``
counts as fallen into a pothole (``afcjax.sim.status.FOOT_IN_POTHOLE``: the test is the depth, not the
pothole), so a ground on which an ordinary step sinks a foot that deep reports a pothole fall on ground without
one. A weight put suddenly on an undamped spring sinks it up to ``IMPACT_FACTOR`` = 2 times its static
deflection m g / k, so the ground must have k > 2 m g / pothole_depth (6376.5 N/m for UABOT and 2 cm). Measured
on flat ground, 6 cycles at dt = 1e-4 s: k = 4500 N/m with c = 0 sank 20 mm (foot_in_pothole in cycle 1),
k = 5500 completed at 19.6 mm, 6500 at 17.4 mm.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from afcjax.physics.params import RobotParams
from afcjax.validation import ParameterError, is_concrete


IMPACT_FACTOR = 2.0  # peak over static deflection of an undamped spring loaded suddenly


def foot_mass_bound(robot: RobotParams):
    """Lower bound (kg) of a foot's effective mass normal to the ground over every posture (module
    docstring): 1 / (1 / m_s + r^2 / I_s), r = shank_length - shank_com. UABOT: 0.150 kg."""
    r = robot.shank_length - robot.shank_com
    return 1.0 / (1.0 / robot.shank_mass + r**2 / robot.shank_inertia)


def stable_time_step(stiffness, damping, mass):
    """Largest stable time step (s) of the explicit spring ``stiffness`` (N/m) with the implicit damper
    ``damping`` (N*s/m) on ``mass`` (kg): (c + sqrt(c^2 + 4 k m)) / k."""
    k, c, m = (np.asarray(x, dtype=np.float64) for x in (stiffness, damping, mass))
    return (c + np.sqrt(c**2 + 4.0 * k * m)) / k


def _concrete(*values) -> bool:
    return all(is_concrete(v) for v in values)


def check_time_step(dt: float, robot: RobotParams, terrain: Any) -> None:
    """Raise ``ParameterError`` when ``dt`` (s) is beyond the ground spring's stable step
    (``stable_time_step`` with ``foot_mass_bound``) on any ground unit of ``terrain`` (element-wise on
    batches; tracers are not checked)."""
    if not _concrete(terrain.unit_stiffness, terrain.unit_damping, robot.shank_mass, robot.shank_length,
                     robot.shank_com, robot.shank_inertia):
        return
    k, c = np.asarray(terrain.unit_stiffness, np.float64), np.asarray(terrain.unit_damping, np.float64)
    m = np.asarray(foot_mass_bound(robot), np.float64)[..., None]  # one bound per walk, for all its units
    limit = stable_time_step(k, c, m)
    if np.all(dt <= limit):
        return
    i = np.unravel_index(np.argmin(limit), limit.shape)
    k_i, c_i, m_i = float(k[i]), float(c[i]), float(np.broadcast_to(m, limit.shape)[i])
    raise ParameterError(
        f"config.dt = {dt:g} s is beyond the integrator's stable step on the ground k = {k_i:g} N/m, c = {c_i:g} "
        f"N*s/m: the ground spring is explicit, stable only for dt <= (c + sqrt(c^2 + 4 k m)) / k = "
        f"{float(limit[i]):.3g} s with m = {m_i:.3g} kg, the least effective mass of a foot; beyond it the walk "
        f"fails from the integrator, not the robot. Valid: config.dt in (0, {float(limit[i]):.3g}] s on this "
        f"ground, or terrain.unit_stiffness <= {4.0 * m_i / dt**2 + 2.0 * c_i / dt:.3g} N/m at this dt"
    )


def check_ground_carries(robot: RobotParams, terrain: Any) -> None:
    """Raise ``ParameterError`` when a step can sink a foot ``terrain.pothole_depth`` into a ground unit
    (module docstring): unless k > ``IMPACT_FACTOR`` total_mass gravity / pothole_depth (element-wise)."""
    if not _concrete(terrain.unit_stiffness, terrain.pothole_depth, robot.hip_mass, robot.thigh_mass,
                     robot.shank_mass, robot.gravity):
        return
    weight = np.asarray(robot.total_mass * robot.gravity, np.float64)[..., None]
    depth = np.asarray(terrain.pothole_depth, np.float64)[..., None]
    k = np.asarray(terrain.unit_stiffness, np.float64)
    floor = np.broadcast_to(IMPACT_FACTOR * weight / depth, np.broadcast_shapes(k.shape, weight.shape, depth.shape))
    if np.all(k > floor):
        return
    i = np.unravel_index(np.argmax(floor - k), floor.shape)
    k_i, w_i = float(np.broadcast_to(k, floor.shape)[i]), float(np.broadcast_to(weight, floor.shape)[i])
    d_i = float(np.broadcast_to(depth, floor.shape)[i])
    raise ParameterError(
        f"terrain.unit_stiffness = {k_i:g} N/m cannot carry the robot: a step onto it sinks a foot up to "
        f"{IMPACT_FACTOR:g} x weight / k = {IMPACT_FACTOR * w_i / k_i:.3g} m (weight {w_i:.3g} N), at least "
        f"terrain.pothole_depth = {d_i:g} m, the depth at which a foot counts as fallen into a pothole; valid: "
        f"terrain.unit_stiffness > {IMPACT_FACTOR:g} x weight / pothole_depth = {IMPACT_FACTOR * w_i / d_i:.5g} N/m "
        f"(or a deeper terrain.pothole_depth)"
    )


def check_walk(robot: RobotParams, terrain: Any, gait: Any, dt: float | None = None) -> None:
    """The checks across the groups of a walk or a batch, each group validated on its own before: robot,
    terrain and gait describe the same walks (one batch shape), the ground carries the robot
    (``check_ground_carries``) and, with ``dt`` (s), the time step is stable on it (``check_time_step``)."""
    shapes = {"robot": np.shape(robot.hip_mass), "terrain": np.shape(terrain.friction), "gait": np.shape(gait.step_length)}
    if len(set(shapes.values())) > 1:
        raise ParameterError("robot, terrain and gait must describe the same walks, one number per walk in every "
                             "field (shape () for one walk, the batch's shape for a batch); got " +
                             ", ".join(f"{group} {shape}" for group, shape in shapes.items()))
    check_ground_carries(robot, terrain)
    if dt is not None:
        check_time_step(dt, robot, terrain)
