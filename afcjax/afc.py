"""The adaptive feedforward controller (AFC, paper section 2.1) as a walking policy.

At every touchdown, from the cycle that just ended (``CycleRecord``):

1. identify the dissipation ratio lambda of that cycle, eq. (2)
   (``rod.identify_lambda`` on u_f, v_i, u_i, x_i, x_f, y_i);
2. choose the next cycle's final CoM position x_fc so that the rod model
   predicts u_fd, eq. (3) (``rod.touchdown_position`` with the new cycle's
   start state: u = u_f, v = v_f, y = y_f, x_i = L_S - x_f by eq. A.1);
3. command the low-level gait with (L_S, x_fc).

The low-level gait lands the swing foot a little before the commanded x_fc
(tracking error). The paper counts such errors into the plant; ``AFC``
optionally (``track_offset=True``, default) adds last cycle's offset x_fc -
x_f to the command, so the *measured* x_f, the rod model's input, meets the
computed one.

EXPERIMENTAL (issue #3 is open): on the full-order plant this law does not yet
hold u_f within 5 % of u_fd. First measurements (u_fd = 0.6 m/s, 30 cycles,
the 25 Table 3 x 4 grounds + the 2 Table 2 materials, paper mode, offset
tracking): 20 of 27 grounds walk 30 cycles with u_f settling 10-18 % above
u_fd (identified lambda pinned near its bound -1: the rod model loses more
speed at lambda = 0 than this plant does); the 5 lowest-damping grounds
(c = 200 N*s/m) and both Table 2 materials stall or end in POLICY_FAILURE
(no real x_fc). ``mode="exact"`` (deadbeat) and eq. (3) read as a Newton step
from the measured x_f both diverge within 10 cycles. Not exported from
``afcjax``; see the issue notes.
"""
from __future__ import annotations

import dataclasses
from typing import Any

import jax.numpy as jnp

from afcjax import rod
from afcjax._struct import pytree_dataclass
from afcjax.policy import Command
from afcjax.validation import check_choice, check_range


@pytree_dataclass
class AFCParams:
    """AFC parameters (leaves: sweepable). desired_speed u_fd (m/s); final_x_min/max: admissible
    x_fc (m); lam_min/max: admissible lambda."""

    desired_speed: Any = 0.6
    final_x_min: Any = 0.03
    final_x_max: Any = 0.16
    lam_min: Any = -1.0
    lam_max: Any = 1.0

    def validate(self) -> "AFCParams":
        check_range("afc.desired_speed", self.desired_speed, 0.0, 3.0, unit="m/s", lo_open=True)
        check_range("afc.final_x_min", self.final_x_min, 0.0, 0.5, unit="m")
        check_range("afc.final_x_max", self.final_x_max, 0.0, 0.5, unit="m", lo_open=True)
        check_range("afc.lam_min", self.lam_min, -10.0, 1.0)
        check_range("afc.lam_max", self.lam_max, -1.0, 10.0)
        return self


@dataclasses.dataclass(frozen=True)
class AFC:
    """AFC policy. mode: ``paper`` (first-order steps of eqs. 2-3) or ``exact`` (root solves)."""

    mode: str = "paper"
    track_offset: bool = True

    def __post_init__(self):
        check_choice("afc.mode", self.mode, rod.MODES)

    def init(self, params):
        g, a = params.gait, params.policy
        zero = jnp.zeros_like(jnp.asarray(g.step_length))
        command = Command(
            step_length=jnp.asarray(g.step_length),
            final_com_x=jnp.asarray(g.final_com_x),
            desired_speed=jnp.asarray(a.desired_speed) + zero,
            dissipation_ratio=zero,
            status=jnp.int32(0),
        )
        return command, zero  # state: tracking offset x_fc - x_f of the last cycle (m)

    def update(self, params, offset, record):
        a = params.policy
        L_S = jnp.asarray(params.gait.step_length)
        lam, lam_status = rod.identify_lambda(
            record.u_f, record.v_i, record.u_i, record.x_i, record.x_f, record.y_i,
            mode=self.mode, lam_min=a.lam_min, lam_max=a.lam_max,
        )
        x_i_next = record.step_length - record.x_f
        x_fc, x_status = rod.touchdown_position(
            lam, record.v_f, record.u_f, x_i_next, record.y_f, L_S, a.desired_speed,
            mode=self.mode, x_min=a.final_x_min, x_max=a.final_x_max,
        )
        new_offset = record.x_fc - record.x_f if self.track_offset else offset
        command_x = jnp.clip(x_fc + new_offset, a.final_x_min, a.final_x_max)
        failed = (lam_status == rod.STATUS_NO_REAL_SOLUTION) | (x_status == rod.STATUS_NO_REAL_SOLUTION)
        command = Command(
            step_length=L_S,
            final_com_x=command_x,
            desired_speed=jnp.asarray(a.desired_speed) + jnp.zeros_like(L_S),
            dissipation_ratio=lam,
            status=jnp.where(failed, jnp.int32(1), jnp.int32(0)),
        )
        return command, new_offset
