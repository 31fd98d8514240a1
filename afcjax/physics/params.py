"""Robot and low-level gait parameters as PyTrees (paper section 4.1, UABOT).

All lengths in m, masses in kg, inertias in kg*m^2 (about the link's own CoM),
angles in rad, torques in N*m, times in s. Every numeric field is a JAX leaf,
so any of them can be swept (vmapped) or differentiated; only the guide-cage
switch is static structure.

The paper gives only the totals (6.5 kg, hip 0.6 m above the ground with
straight legs; 5.8 kg cage). The split below is our choice, documented in
docs/model.md, and every value is a parameter.
"""
from __future__ import annotations

from typing import Any


from afcjax._struct import pytree_dataclass, static_field
import numpy as np

from afcjax.validation import ParameterError, check_leaf_shapes, check_range, is_concrete


@pytree_dataclass
class RobotParams:
    """Planar 4-link point-foot biped: hip point mass, two thighs, two shanks.

    ``thigh_com`` is the distance from the hip along the thigh to its CoM,
    ``shank_com`` the distance from the knee along the shank to its CoM.
    ``with_cage`` adds ``cage_mass`` as horizontal-only inertia at the hip
    (the guide cage's slide-revolute attachment, paper section 4.1): it adds
    to the x-x entry of the mass matrix and carries no weight.
    """

    hip_mass: Any = 2.1
    thigh_mass: Any = 1.4
    shank_mass: Any = 0.8
    thigh_length: Any = 0.3
    shank_length: Any = 0.3
    thigh_com: Any = 0.13
    shank_com: Any = 0.12
    thigh_inertia: Any = 0.0105
    shank_inertia: Any = 0.006
    cage_mass: Any = 5.8
    gravity: Any = 9.81
    hip_torque_max: Any = 30.0
    knee_torque_max: Any = 30.0
    hip_angle_min: Any = -1.2
    hip_angle_max: Any = 1.2
    knee_angle_min: Any = -2.2
    knee_angle_max: Any = 0.0
    with_cage: bool = static_field(default=False)

    @property
    def total_mass(self):
        """Robot mass without the cage (kg); UABOT: 6.5."""
        return self.hip_mass + 2.0 * (self.thigh_mass + self.shank_mass)

    @property
    def leg_length(self):
        """Hip height above the feet with straight legs (m); UABOT: 0.6."""
        return self.thigh_length + self.shank_length

    def validate(self) -> "RobotParams":
        """Check every field's shape (one number per walk) and range; returns ``self`` so it can be chained."""
        check_leaf_shapes("robot", self)
        for name in ("hip_mass", "thigh_mass", "shank_mass"):
            check_range(f"robot.{name}", getattr(self, name), 0.0, 100.0, unit="kg", lo_open=True)
        for name in ("thigh_length", "shank_length"):
            check_range(f"robot.{name}", getattr(self, name), 0.0, 2.0, unit="m", lo_open=True)
        check_range("robot.thigh_com", self.thigh_com, 0.0, self.thigh_length, unit="m", hi_name="robot.thigh_length")
        check_range("robot.shank_com", self.shank_com, 0.0, self.shank_length, unit="m", hi_name="robot.shank_length")
        for name in ("thigh_inertia", "shank_inertia"):
            check_range(f"robot.{name}", getattr(self, name), 0.0, 10.0, unit="kg*m^2", lo_open=True)
        check_range("robot.cage_mass", self.cage_mass, 0.0, 1000.0, unit="kg")
        check_range("robot.gravity", self.gravity, 0.0, 100.0, unit="m/s^2")
        for name in ("hip_torque_max", "knee_torque_max"):
            check_range(f"robot.{name}", getattr(self, name), 0.0, 1e4, unit="N*m", lo_open=True)
        check_range("robot.hip_angle_min", self.hip_angle_min, -3.2, self.hip_angle_max, unit="rad",
                    hi_name="robot.hip_angle_max")
        check_range("robot.knee_angle_min", self.knee_angle_min, -3.2, self.knee_angle_max, unit="rad",
                    hi_name="robot.knee_angle_max")
        check_range("robot.knee_angle_max", self.knee_angle_max, -3.2, 0.5, unit="rad")
        return self


@pytree_dataclass
class GaitParams:
    """Low-level gait generator and tracking controller (model-notes section 4).

    Nominal touchdown configuration: ``step_length`` L_S (distance between the
    footholds of one step), ``final_com_x`` x_f (CoM horizontal distance ahead
    of the stance foot at which the swing foot lands), ``com_height`` (CoM
    height held by the stance leg), ``clearance`` (swing-foot apex height).
    The high-level policy (fixed gait, AFC, pothole strategies) may override
    L_S and x_f per cycle.

    Tracking: the stance leg is a virtual telescopic spring-damper from foot
    to hip (``leg_stiffness`` N/m, ``leg_damping`` N*s/m) with weight
    feed-forward, realised by the stance knee; the swing thigh (through the
    hip joint) and swing knee track inverse-kinematics targets with joint PD
    (``*_kp`` N*m/rad, ``*_kd`` N*m*s/rad). Torques saturate at the robot's
    limits. ``swing_feedforward`` (0-1) scales the swing leg's inverse-dynamics
    feed-forward (two-link pendulum on a fixed hip: target accelerations and
    gravity); ``ground_reference`` (0-1) measures the stance leg's length target
    from the ground surface (1) or from the foot (0): docs/model.md section 5.

    Walk set-up and fall limits: ``initial_speed`` (m/s) of the CoM at the
    first touchdown; the walk counts as fallen when the hip drops below
    ``min_hip_height`` (m) or one cycle lasts longer than ``max_cycle_time`` (s).
    """

    step_length: Any = 0.18
    final_com_x: Any = 0.10
    com_height: Any = 0.40
    clearance: Any = 0.04
    hip_kp: Any = 400.0
    hip_kd: Any = 8.0
    knee_kp: Any = 300.0
    knee_kd: Any = 6.0
    leg_stiffness: Any = 8000.0
    leg_damping: Any = 300.0
    initial_speed: Any = 0.7
    min_hip_height: Any = 0.3
    max_cycle_time: Any = 2.0
    swing_feedforward: Any = 1.0
    ground_reference: Any = 1.0

    def validate(self, robot: RobotParams | None = None) -> "GaitParams":
        """Check shapes (one number per walk) and ranges; with ``robot``, also that the legs can reach the step."""
        check_leaf_shapes("gait", self)
        check_range("gait.step_length", self.step_length, 0.0, 1.0, unit="m", lo_open=True)
        check_range("gait.final_com_x", self.final_com_x, 0.0, self.step_length, unit="m", lo_open=True, hi_open=True,
                    hi_name="gait.step_length")
        check_range("gait.com_height", self.com_height, 0.05, 2.0, unit="m")
        check_range("gait.clearance", self.clearance, 0.0, 0.3, unit="m")
        check_range("gait.ground_reference", self.ground_reference, 0.0, 1.0)
        check_range("gait.swing_feedforward", self.swing_feedforward, 0.0, 1.0)
        for name in ("hip_kp", "hip_kd", "knee_kp", "knee_kd", "leg_stiffness", "leg_damping"):
            check_range(f"gait.{name}", getattr(self, name), 0.0, 1e6)
        check_range("gait.initial_speed", self.initial_speed, 0.0, 5.0, unit="m/s")
        check_range("gait.min_hip_height", self.min_hip_height, 0.0, 2.0, unit="m")
        check_range("gait.max_cycle_time", self.max_cycle_time, 0.0, 60.0, unit="s", lo_open=True)
        if robot is not None:
            check_reach(robot, self.step_length, self.final_com_x, self.com_height, "gait")
        return self


def check_reach(robot: RobotParams, step_length, final_com_x, com_height, where: str) -> None:
    """Reject a touchdown configuration the legs cannot reach (element-wise on batches).

    At touchdown both feet are on the ground: the CoM is ``final_com_x`` ahead
    of the rear (stance) foot and ``step_length - final_com_x`` behind the front
    foot, at ``com_height``; the hip is ``hip_above_com`` higher. Both
    hip-to-foot distances must stay below 98 % of the straight-leg length.
    """
    values = (step_length, final_com_x, com_height, robot.leg_length, hip_above_com(robot))
    if not all(is_concrete(v) for v in values):
        return
    L, xf, h, leg, above = (np.asarray(v, dtype=np.float64) for v in values)
    reach = 0.98 * leg
    hip_height = h + above
    distance = np.sqrt(np.maximum(xf, L - xf) ** 2 + hip_height**2)
    if np.any(distance > reach):
        max_step = 2.0 * np.sqrt(np.maximum(reach**2 - hip_height**2, 0.0))
        bad = np.argmax(np.broadcast_to(distance - reach, np.broadcast(distance, reach).shape))
        L_bad = float(np.broadcast_to(L, np.shape(distance)).ravel()[bad])
        m_bad = float(np.broadcast_to(max_step, np.shape(distance)).ravel()[bad])
        raise ParameterError(
            f"{where}.step_length = {L_bad:g} m cannot be reached: with the CoM centred at com_height the legs "
            f"(98 % of {float(np.max(leg)):g} m) reach at most {m_bad:.3f} m; valid range (0, {m_bad:.3f}] m"
        )


def hip_above_com(robot: RobotParams):
    """Approximate hip height above the CoM in the walking posture (m).

    Straight vertical legs: every leg mass hangs below the hip by its CoM depth.
    """
    leg_moment = robot.thigh_mass * robot.thigh_com + robot.shank_mass * (robot.thigh_length + robot.shank_com)
    return 2.0 * leg_moment / robot.total_mass


def uabot(**overrides: Any) -> RobotParams:
    """UABOT defaults (6.5 kg, hip 0.6 m), validated; keyword overrides any field."""
    try:
        return RobotParams(**overrides).validate()
    except TypeError as exc:
        raise ParameterError(f"unknown robot parameter: {exc}") from None
