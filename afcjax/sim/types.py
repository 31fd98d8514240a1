"""The inputs of a walk: ``WalkParams`` (every sweepable value, a PyTree) and ``RunConfig`` (the static
settings: policy, integrator, cycles, time limit, trajectory sampling)."""
from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from afcjax._struct import pytree_dataclass
from afcjax.control.policy import FixedGait, Policy
from afcjax.physics.config import SimConfig
from afcjax.physics.limits import check_walk
from afcjax.physics.params import GaitParams, RobotParams
from afcjax.physics.terrain import Terrain
from afcjax.validation import ParameterError, check_range

MAX_CYCLES_LIMIT = 100_000  # cycles: the record buffers are (max_cycles,) per walk
MAX_TIME_LIMIT = 1e5  # s


@pytree_dataclass
class WalkParams:
    """Everything a walk depends on that may be swept: robot, terrain, gait, policy parameters."""

    robot: RobotParams
    terrain: Terrain
    gait: GaitParams
    policy: Any = ()

    def validate(self, sim: SimConfig | None = None) -> "WalkParams":
        """Check every group, then across them (``afcjax.physics.limits.check_walk``), with ``sim`` its time step
        on this ground too."""
        self.robot.validate()
        self.terrain.validate()
        self.gait.validate(self.robot)
        if hasattr(self.policy, "validate"):
            self.policy.validate()
        check_walk(self.robot, self.terrain, self.gait, None if sim is None else sim.dt)
        return self


def _is_count(value) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool)


@dataclasses.dataclass(frozen=True)
class RunConfig:
    """The static settings of a walk (hashable; a change compiles a new program).

    policy: the high-level policy (``afcjax.control.policy.Policy``); sim: the integrator and contact
    settings; max_cycles: walking cycles to simulate (the record buffers are (max_cycles,));
    max_time: simulated time limit (s; a walk that reaches it first ends with TIMEOUT);
    trajectory_every: sample (t, q, qd) every n steps (0 = no trajectory); report_progress: call the
    progress listeners (``afcjax.sim.reporting``) after every chunk of steps (a host callback; off
    by default, so the default program has none: any callback made the walk about 25 % slower on
    XLA:CPU, and reporting 20 times per walk instead of every chunk did not change that, session 12);
    fused_kernels: a batch's ordinary steps run in GPU kernels (``afcjax.fused``, ``walk_batch`` only;
    forward only: a kernel has no derivative; off the GPU the kernels are interpreted, for tests, slowly).
    """

    policy: Policy = FixedGait()
    sim: SimConfig = SimConfig()
    max_cycles: int = 30
    max_time: float = 20.0
    trajectory_every: int = 0
    report_progress: bool = False
    fused_kernels: bool = False

    def __post_init__(self):
        if not _is_count(self.max_cycles) or not 1 <= self.max_cycles <= MAX_CYCLES_LIMIT:
            raise ParameterError(f"max_cycles must be an integer in [1, {MAX_CYCLES_LIMIT}]; got {self.max_cycles!r}")
        if not _is_count(self.trajectory_every) or self.trajectory_every < 0:
            raise ParameterError("trajectory_every must be an integer >= 0 (0 = no trajectory); "
                                 f"got {self.trajectory_every!r}")
        check_range("max_time", self.max_time, 0.0, MAX_TIME_LIMIT, unit="s", lo_open=True)
        if not isinstance(self.fused_kernels, bool):
            raise ParameterError(f"fused_kernels must be True or False; got {self.fused_kernels!r}")
        object.__setattr__(self, "max_cycles", int(self.max_cycles))
        object.__setattr__(self, "trajectory_every", int(self.trajectory_every))
        object.__setattr__(self, "max_time", float(self.max_time))
