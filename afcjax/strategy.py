"""Striding over potholes: the step-length (eq. 5) and desired-velocity (eq. 6) substrategies.

``PotholeStrategy`` is a walking policy (``afcjax.policy``) that wraps the AFC
(``base="afc"``) or the fixed nominal gait (``base="fixed"``, the "without the
controller" baseline). Its parameters ``StrategyParams`` live in
``WalkParams.policy``; which substrategies act is a pair of 0/1 *leaves*, so the
four variants of Fig. 5 (none, step length only, velocity only, both) run in
one compiled batch.

Cycle indexing (docs/potholes.md section 1): cycle n ends when the swing foot
lands on footstep n + 1. A pothole with span step P (``Terrain.pothole_step``)
is crossed by the *span cycle* i = P - 1; cycle i - 1 = P - 2 is the
*adjustment cycle*, i + 1 the recovery cycle. The pothole is the interval
[a, b) of ``params.terrain`` with the same index; ``margin`` is the planned
distance between each edge and the nearest foothold.

Per cycle n, with X the stance foot's x at the start of the cycle (m):

- span cycle (every variant, as C.18: the span is the pothole):
  L_S = b + span_landing - X, the foot lands ``span_landing`` past the far edge; the CoM
  is sent at least ``span_com_fraction`` of the span ahead of the take-off
  foot (x_fc >= span_com_fraction L_S), so the recovery cycle does not start
  with the CoM far behind its foot (section 3.2, objective (1): in the span
  cycle u_fc "the higher the better");
- adjustment cycle, step-length substrategy on (eq. 5): L_S = a - margin - X,
  the foot lands ``margin`` before the near edge; with the pothole placed by
  ``scenario.Placement(anchor="landing")`` this is 2 L_Sd - (W + 2 margin),
  eq. (5) with the margins, measured from where the foot really is. Off: the
  nominal L_Sd (place the pothole with ``anchor="takeoff"`` so that the
  nominal step ends before it);
- desired-velocity substrategy on (eq. 6, AFC base only): u_fd(i+1) =
  u_fd(i+2) = u_f(i), the measured end velocity of the span cycle, and
  u_fd(i+3) = (u_f(i+2) + u_fd) / 2; the nominal u_fd otherwise;
- every other cycle: nominal L_Sd, and the base policy's x_fc and u_fd;
- with ``hold_lambda`` = 1, lambda is not identified on an adjustment or span
  cycle (a different gait, not the ground's dissipation): the AFC keeps the
  last lambda and eq. (2) resumes on the recovery cycle. Default 0: eq. (2)
  on every cycle, as the paper writes it.

A pothole at span step 2 has its adjustment cycle at cycle 0, whose command
is the nominal start; the step-length substrategy cannot act on it.
"""
from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import jax.numpy as jnp

from afcjax._struct import pytree_dataclass
from afcjax.afc import AFC, AFCParams, AFCState
from afcjax.policy import Command
from afcjax.validation import ParameterError, check_choice, check_range, is_concrete

BASES = ("afc", "fixed")
NO_SPAN = -(10**6)  # last_span of a walk that has crossed no pothole yet
# The substrategy variants of Fig. 5: name -> (step_length_control, velocity_control), 1 = on.
VARIANTS = {"none": (0.0, 0.0), "step length": (1.0, 0.0), "velocity": (0.0, 1.0), "both": (1.0, 1.0)}


@pytree_dataclass
class StrategyParams:
    """Pothole-strategy parameters (all leaves, sweepable).

    afc: ``AFCParams`` of the AFC base (nominal u_fd etc.; unused by the fixed base).
    step_length_control, velocity_control: 1.0 = substrategy on, 0.0 = off.
    margin: planned distance (m) between a pothole edge and the nearest foothold (as the scenario's
    ``Placement.margin``); the adjustment step aims this far before the near edge.
    span_landing: how far past the far edge the span step aims (m); more than ``margin`` because
    the swing foot lags its target and must not come down inside the pothole.
    span_com_fraction: least x_fc in the span cycle, as a fraction of the span (dimensionless).
    hold_lambda: 1.0 = keep the last lambda through adjustment and span cycles, 0.0 = identify it on
    every cycle (the paper).
    """

    afc: AFCParams = AFCParams()
    step_length_control: Any = 1.0
    velocity_control: Any = 1.0
    margin: Any = 0.01
    span_landing: Any = 0.03
    span_com_fraction: Any = 0.5
    hold_lambda: Any = 0.0

    def validate(self) -> "StrategyParams":
        self.afc.validate()
        for name in ("step_length_control", "velocity_control", "hold_lambda"):
            value = getattr(self, name)
            if is_concrete(value) and not jnp.all((jnp.asarray(value) == 0) | (jnp.asarray(value) == 1)):
                raise ParameterError(f"strategy.{name} must be 0 (off) or 1 (on); got {value}")
        check_range("strategy.margin", self.margin, 0.0, 0.1, unit="m", lo_open=True)
        check_range("strategy.span_landing", self.span_landing, 0.0, 0.1, unit="m", lo_open=True)
        check_range("strategy.span_com_fraction", self.span_com_fraction, 0.0, 1.0)
        return self


class StrategyState(NamedTuple):
    """Policy memory: the AFC's state, the stance foot's x (m), the cycle about to start (int32),
    the last span cycle's index (int32, ``NO_SPAN`` before any) and its end velocity u_f (m/s)."""

    afc: AFCState
    stance_x: Any
    cycle: Any
    last_span: Any
    span_speed: Any


@dataclasses.dataclass(frozen=True)
class PotholeStrategy:
    """The paper's high-level strategy over a base policy ("afc" or "fixed"); see the module doc."""

    base: str = "afc"
    afc: AFC = AFC()

    def __post_init__(self):
        check_choice("strategy.base", self.base, BASES)

    def init(self, params):
        command, afc_state = self.afc.start(params.gait, params.policy.afc)
        zero = jnp.zeros_like(jnp.asarray(params.gait.step_length))
        if self.base == "fixed":
            command = command._replace(desired_speed=zero)
        return command, StrategyState(afc_state, zero, jnp.int32(0), jnp.int32(NO_SPAN), zero)

    def update(self, params, state: StrategyState, record):
        p, gait, terrain = params.policy, params.gait, params.terrain
        finished = state.cycle
        n = finished + 1
        x_stance = state.stance_x + record.step_length
        steps = terrain.pothole_step

        is_span = jnp.any(steps - 1 == n)
        is_adjustment = jnp.any(steps - 2 == n)
        # the edge of the (unique, potholes do not overlap) pothole whose span / adjustment cycle is n
        far_edge = jnp.sum(jnp.where(steps - 1 == n, terrain.pothole_end, 0.0))
        near_edge = jnp.sum(jnp.where(steps - 2 == n, terrain.pothole_start, 0.0))
        nominal = jnp.asarray(gait.step_length)
        step_length = jnp.where(
            is_span,
            far_edge + p.span_landing - x_stance,
            jnp.where(is_adjustment & (p.step_length_control > 0.5), near_edge - p.margin - x_stance, nominal),
        )
        floor = jnp.where(is_span, p.span_com_fraction * step_length, 0.0)

        # eq. (6): schedule of the desired velocity after the span cycle i.
        finished_was_span = jnp.any(steps - 1 == finished)
        finished_was_special = finished_was_span | jnp.any(steps - 2 == finished)
        last_span = jnp.where(finished_was_span, finished, state.last_span)
        span_speed = jnp.where(finished_was_span, record.u_f, state.span_speed)
        after = n - last_span
        u_nominal = jnp.asarray(p.afc.desired_speed)
        on = p.velocity_control > 0.5
        desired = jnp.where(on & ((after == 1) | (after == 2)), span_speed,
                            jnp.where(on & (after == 3), 0.5 * (record.u_f + u_nominal), u_nominal))

        if self.base == "afc":
            command, afc_state = self.afc.control(p.afc, state.afc, record, step_length, desired, floor,
                                                  hold_lambda=finished_was_special & (p.hold_lambda > 0.5))
        else:
            command = Command(
                step_length=step_length,
                final_com_x=jnp.maximum(jnp.asarray(gait.final_com_x), floor),
                desired_speed=jnp.zeros_like(nominal),
                dissipation_ratio=jnp.zeros_like(nominal),
                status=jnp.int32(0),
            )
            afc_state = state.afc
        return command, StrategyState(afc_state, x_stance, n, last_span, span_speed)
