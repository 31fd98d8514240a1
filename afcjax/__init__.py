"""afcjax: differentiable JAX batch simulator of the UABOT planar biped with an
adaptive feedforward controller on compliant, discontinuous ground.

Public API (implementation lives in the plain modules behind it):

- parameters: ``RobotParams``, ``GaitParams``, ``Terrain``, ``WalkParams``,
  ``uabot``, ``flat_ground``, ``ground``;
- dynamics: ``mass_matrix``, ``bias_forces``, ``total_energy``,
  ``foot_positions``, ``com_position``;
- simulation: ``SimConfig``, ``step``, ``walk`` (one walk, pure),
  ``simulate`` / ``simulate_batch`` (validated, jitted), ``stack``,
  ``broadcast``;
- policies: ``FixedGait``, ``AFC`` (parameters ``AFCParams``); results: ``WalkResult``, ``CycleRecord``,
  ``status``.

float32 by default; ``afcjax.float64()`` (context manager) or
``JAX_ENABLE_X64=1`` switch to float64. Importing never changes JAX's config.
"""
from afcjax.control.afc import AFC, AFCParams
from afcjax.control.policy import Command, FixedGait
from afcjax.physics.config import SimConfig, float64
from afcjax.physics.dynamics import bias_forces, kinetic_energy, mass_matrix, potential_energy, total_energy
from afcjax.physics.integrator import step
from afcjax.physics.kinematics import com_position, foot_positions
from afcjax.physics.params import GaitParams, RobotParams, uabot
from afcjax.physics.terrain import Terrain, ground
from afcjax.physics.terrain import flat as flat_ground
from afcjax.sim import status
from afcjax.sim.batch import broadcast, simulate, simulate_batch, stack, unstack
from afcjax.sim.walk import CycleRecord, WalkParams, WalkResult, walk
from afcjax.validation import ParameterError

__version__ = "0.1.0"

__all__ = [
    "Command",
    "CycleRecord",
    "FixedGait",
    "GaitParams",
    "ParameterError",
    "RobotParams",
    "SimConfig",
    "Terrain",
    "WalkParams",
    "WalkResult",
    "bias_forces",
    "broadcast",
    "com_position",
    "flat_ground",
    "AFC",
    "AFCParams",
    "float64",
    "foot_positions",
    "ground",
    "kinetic_energy",
    "mass_matrix",
    "potential_energy",
    "simulate",
    "simulate_batch",
    "stack",
    "status",
    "step",
    "total_energy",
    "uabot",
    "unstack",
    "walk",
]
