"""Tuning problems: a batch of walks, a ``ParameterSpace`` and a scalar loss of z, ready for ``jax.grad``.

``GaitTuning`` (notebook 1): the AFC walks a batch of grounds at one desired
speed; loss = mean over walks of the speed-tracking error (``objectives.tracking_error``,
cycles ``skip``..) plus ``cot_weight`` times the cost of transport. Grounds are
drawn log-uniformly over Tables 3 and 4's ranges (``table34_grounds``).

``StrategyTuning`` (notebook 2): the improved pothole strategy walks random
pothole series (``afcjax.paper.generator.MONTE_CARLO``, one per seed); loss =
mean over walks of 1 - margin / u_fd, the margin being the soft minimum of u_f
over the walk (``objectives.soft_min_speed``): a smooth surrogate of walking
through (a walk that stalls or falls has margin near 0 and costs about 1).

Everything is one vmapped, jittable function of z; walks use the smooth
contact model (``SimConfig(contact_model="smooth")``) by default, so the loss is
C^1 in z wherever no touchdown jumps.
"""
from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from afcjax.control.afc import AFC, AFCParams
from afcjax.control.strategy import PotholeStrategy
from afcjax.physics.config import SimConfig
from afcjax.physics.params import GaitParams, RobotParams
from afcjax.physics.terrain import flat
from afcjax.paper import generator
from afcjax.paper.reproduce import controller, pothole_placement, strategy_walk
from afcjax.sim.batch import stack
from afcjax.sim.types import RunConfig, WalkParams
from afcjax.sim.walk import walk_batch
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

# Eight continuous knobs of the pothole strategy (``StrategyParams``; the improved preset's values inside).
POTHOLE_STRATEGY = ParameterSpace((
    Knob("policy.span_landing", 0.015, 0.06),  # m past the far edge that the span step aims at
    Knob("policy.span_com_fraction", 0.3, 0.7),  # least x_fc of the span cycle / the span
    Knob("policy.adjust_com_fraction", 0.4, 0.9),  # largest x_fc of the adjustment cycle / its step
    Knob("policy.span_x_max", 0.16, 0.28),  # m, largest x_fc of a span cycle
    Knob("policy.brake_x_min", 0.04, 0.10),  # m, least x_fc of the other cycles
    Knob("policy.afc.relaxation", 0.3, 1.0),  # AFC relaxation alpha
    Knob("policy.loss_rate", 0.2, 1.0),  # weight of the newest cycle in the look-ahead's energy-loss estimate
    Knob("policy.vault_speed", 0.2, 0.4),  # m/s, least CoM speed over the foot the look-ahead keeps
))


def table34_grounds(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(k (n,) N/m, c (n,) N*s/m), log-uniform over Tables 3 and 4's ranges, from ``default_rng(seed)``."""
    rng = np.random.default_rng(seed)
    log_uniform = lambda lo, hi: np.exp(rng.uniform(np.log(lo), np.log(hi), n))
    return log_uniform(*TABLE34_STIFFNESS), log_uniform(*TABLE34_DAMPING)


class _Problem:
    """What both problems share: ``loss`` from ``terms``."""

    def loss(self, z, base: Any = None):
        """(loss, terms): for ``jax.value_and_grad(..., has_aux=True)``."""
        terms = self.terms(z, base)
        return terms["loss"], terms


@dataclasses.dataclass(frozen=True)
class GaitTuning(_Problem):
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
        """Integration steps one evaluation computes, counted as every walk running its whole time budget (an
        upper bound: a batch stops early only when all its walks have ended)."""
        return len(self.stiffness) * int(np.ceil(self.max_time / self.run.sim.dt))

    def terms(self, z, base: Any = None) -> dict:
        """Per-walk tracking error (B,), cost of transport (B,), status, cycles, and the loss."""
        base = self.base() if base is None else base
        params = self.space.apply(base, z)
        results = walk_batch(params, self.run)
        tracking = jax.vmap(lambda r: objectives.tracking_error(r, self.desired_speed, self.skip))(results)
        cot = jax.vmap(lambda r, p: objectives.cost_of_transport(r, p.robot))(results, params)
        loss = jnp.mean(tracking) + self.cot_weight * jnp.mean(cot)
        return {"loss": loss, "tracking": tracking, "cot": cot, "status": results.status, "cycles": results.cycles}


@dataclasses.dataclass(frozen=True)
class StrategyTuning(_Problem):
    """The improved pothole strategy on random series; ``loss(z)`` and ``terms(z)`` are pure and jittable.

    seeds: one random series each (``generator.random_scenario`` with ``generator.MONTE_CARLO``, the
    potholes placed for the improved gait at ``desired_speed``, m/s); cycles and max_time (s) as the Monte
    Carlo study walks them; temperature: of the soft minimum (m/s).
    """

    seeds: tuple
    space: ParameterSpace = POTHOLE_STRATEGY
    desired_speed: float = 0.6
    cycles: int = generator.MONTE_CARLO_CYCLES
    temperature: float = 0.05
    smooth: bool = True

    @property
    def max_time(self) -> float:
        return 0.6 * self.cycles + 2.0

    @property
    def run(self) -> RunConfig:
        model = "smooth" if self.smooth else "sharp"
        return RunConfig(policy=controller("robust"), sim=SimConfig(contact_model=model), max_cycles=self.cycles,
                         max_time=self.max_time)

    def base(self) -> WalkParams:
        """The batch of (B,) walks with the robust preset (the precision in force)."""
        placement = pothole_placement(self.desired_speed, "robust", "landing")
        return stack([strategy_walk(generator.random_scenario(int(s), generator.MONTE_CARLO, placement=placement).terrain,
                                    "robust", self.desired_speed) for s in self.seeds])

    def with_seeds(self, seeds) -> "StrategyTuning":
        return dataclasses.replace(self, seeds=tuple(map(int, seeds)))

    @property
    def steps_per_evaluation(self) -> int:
        return len(self.seeds) * int(np.ceil(self.max_time / self.run.sim.dt))

    def terms(self, z, base: Any = None) -> dict:
        """Per-walk margin (B,, m/s), status, cycles, and the loss."""
        base = self.base() if base is None else base
        results = walk_batch(self.space.apply(base, z), self.run)
        margin = jax.vmap(lambda r: objectives.soft_min_speed(r, self.temperature))(results)
        loss = jnp.mean(1.0 - margin / self.desired_speed)
        return {"loss": loss, "margin": margin, "status": results.status, "cycles": results.cycles}
