"""afcjax: differentiable JAX batch simulator of the UABOT planar biped with an
adaptive feedforward controller on compliant, discontinuous ground.

Public API (the implementation lives in the layer subpackages, README "Layout"):

- parameters: ``RobotParams``, ``GaitParams``, ``Terrain``, ``WalkParams``,
  ``uabot``, ``flat_ground``, ``ground``;
- dynamics: ``mass_matrix``, ``bias_forces``, ``total_energy``,
  ``foot_positions``, ``com_position``;
- simulation: ``SimConfig``, ``step(Model, State, Control) -> State``,
  ``RunConfig`` and ``walk`` (one walk, pure), ``simulate`` /
  ``simulate_batch`` (validated, jitted; ``throw=True`` raises
  ``WalkFailure``), ``stack``, ``broadcast``;
- policies: ``FixedGait``, ``AFC`` (parameters ``AFCParams``); results: ``WalkResult``, ``CycleRecord``,
  ``status``.

float32 by default; ``afcjax.float64()`` (context manager) or
``JAX_ENABLE_X64=1`` switch to float64. Importing never changes JAX's config.
"""
from afcjax.control.afc import AFC, AFCParams
from afcjax.control.policy import Command, FixedGait
from afcjax.physics.config import SimConfig, float64
from afcjax.physics.dynamics import bias_forces, kinetic_energy, mass_matrix, potential_energy, total_energy
from afcjax.physics.integrator import Control, Model, State, step
from afcjax.physics.kinematics import com_position, foot_positions
from afcjax.physics.params import GaitParams, RobotParams, uabot
from afcjax.physics.terrain import Terrain, ground
from afcjax.physics.terrain import flat as flat_ground
from afcjax.sim import status
from afcjax.sim.batch import WalkFailure, broadcast, simulate, simulate_batch, stack, unstack, use_cpu_cores
from afcjax.sim.records import CycleRecord, WalkResult
from afcjax.sim.types import RunConfig, WalkParams
from afcjax.sim.walk import walk, walk_batch
from afcjax.validation import ParameterError

__version__ = "0.1.0"

__all__ = [
    "Command",
    "Control",
    "CycleRecord",
    "FixedGait",
    "GaitParams",
    "Model",
    "ParameterError",
    "RobotParams",
    "RunConfig",
    "SimConfig",
    "State",
    "Terrain",
    "WalkParams",
    "WalkFailure",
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
    "walk_batch",
    "use_cpu_cores",
]
