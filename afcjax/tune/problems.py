"""Tuning problems: a batch of walks, a ``ParameterSpace`` and a scalar loss of z, ready for ``jax.grad``.

``GaitTuning`` (notebook 1): the AFC walks a batch of grounds at one desired
speed; loss = mean over walks of the speed-tracking error (``objectives.tracking_error``,
cycles ``skip``..) plus ``cot_weight`` times the cost of transport. Grounds are
drawn log-uniformly over Tables 3 and 4's ranges (``table34_grounds``).
Everything is one vmapped, jittable function of z; walks use the smooth
contact model (``SimConfig(contact_model="smooth")``) so the loss is C^1 in z.
"""
from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from afcjax.control.afc import AFC, AFCParams
from afcjax.physics.config import SimConfig
from afcjax.physics.params import GaitParams, RobotParams
from afcjax.physics.terrain import flat
from afcjax.sim.batch import stack
from afcjax.sim.types import RunConfig, WalkParams
from afcjax.sim.walk import walk
from afcjax.tune import objectives
from afcjax.tune.space import Knob, ParameterSpace

TABLE34_STIFFNESS = (3e4, 48e4)  # N/m, Table 3's range
TABLE34_DAMPING = (2e2, 5.12e4)  # N*s/m, Table 4's range

# Eight continuous knobs of the gait and the AFC (ranges around the defaults, in each leaf's units).
GAIT_AND_AFC = ParameterSpace((
    Knob("gait.com_height", 0.36, 0.44),  # m, CoM height held by the stance leg
    Knob("gait.clearance", 0.02, 0.06),  # m, swing-foot apex
    Knob("gait.leg_stiffness", 2e3, 3e4, log=True),  # N/m, virtual stance leg
    Knob("gait.leg_damping", 50.0, 1e3, log=True),  # N*s/m
    Knob("policy.relaxation", 0.3, 1.0),  # AFC relaxation alpha
    Knob("policy.final_x_max", 0.10, 0.20),  # m, upper bound of x_fc
    Knob("policy.final_x_min_fraction", 0.1, 0.5),  # lower bound of x_fc as a fraction of L_S
    Knob("gait.step_length", 0.14, 0.24),  # m, L_S at the AFC's step_speed: the step timing
))


def table34_grounds(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(k (n,) N/m, c (n,) N*s/m), log-uniform over Tables 3 and 4's ranges, from ``default_rng(seed)``."""
    rng = np.random.default_rng(seed)
    log_uniform = lambda lo, hi: np.exp(rng.uniform(np.log(lo), np.log(hi), n))
    return log_uniform(*TABLE34_STIFFNESS), log_uniform(*TABLE34_DAMPING)


@dataclasses.dataclass(frozen=True)
class GaitTuning:
    """The AFC on a batch of flat grounds; ``loss(z)`` and ``terms(z)`` are pure and jittable.

    stiffness, damping: (B,) grounds (N/m, N*s/m); desired_speed (m/s); cycles: walked per evaluation;
    skip: start-up cycles left out of the tracking error; cot_weight: weight of the cost of transport.
    """

    stiffness: tuple
    damping: tuple
    space: ParameterSpace = GAIT_AND_AFC
    desired_speed: float = 0.6
    cycles: int = 10
    skip: int = 2
    cot_weight: float = 0.01
    max_time: float = 4.5  # s: 10 cycles at 0.6 m/s take ~3.3 s
    smooth: bool = True

    @property
    def run(self) -> RunConfig:
        model = "smooth" if self.smooth else "sharp"
        return RunConfig(policy=AFC(), sim=SimConfig(contact_model=model), max_cycles=self.cycles,
                         max_time=self.max_time)

    def base(self) -> WalkParams:
        """The batch of (B,) walks at the default parameters (the precision in force)."""
        afc = AFCParams(desired_speed=self.desired_speed)
        return stack([WalkParams(RobotParams(), flat(k, c), GaitParams(), afc)
                      for k, c in zip(self.stiffness, self.damping)])

    def with_grounds(self, stiffness, damping) -> "GaitTuning":
        return dataclasses.replace(self, stiffness=tuple(map(float, stiffness)), damping=tuple(map(float, damping)))

    @property
    def steps_per_evaluation(self) -> int:
        """Integration steps one evaluation computes (every walk runs its whole time budget under vmap)."""
        return len(self.stiffness) * int(np.ceil(self.max_time / self.run.sim.dt))

    def terms(self, z, base: Any = None) -> dict:
        """Per-walk tracking error (B,), cost of transport (B,), status, cycles, and the loss."""
        base = self.base() if base is None else base
        params = self.space.apply(base, z)
        results = jax.vmap(lambda p: walk(p, self.run))(params)
        tracking = jax.vmap(lambda r: objectives.tracking_error(r, self.desired_speed, self.skip))(results)
        cot = jax.vmap(lambda r, p: objectives.cost_of_transport(r, p.robot))(results, params)
        loss = jnp.mean(tracking) + self.cot_weight * jnp.mean(cot)
        return {"loss": loss, "tracking": tracking, "cot": cot, "status": results.status, "cycles": results.cycles}

    def loss(self, z, base: Any = None):
        """(loss, terms): for ``jax.value_and_grad(..., has_aux=True)``."""
        terms = self.terms(z, base)
        return terms["loss"], terms
