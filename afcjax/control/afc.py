"""The adaptive feedforward controller (AFC, paper section 2.1) as a walking policy.

At every touchdown, from the cycle that just ended (``CycleRecord``):

1. identify the dissipation ratio lambda of that cycle, eq. (2)
   (``rod.identify_lambda`` on u_f, v_i, u_i, x_i, x_f, y_i);
2. choose the next cycle's final CoM position x* so that the rod model
   predicts u_fd, eq. (3) (``rod.touchdown_position`` with the new cycle's
   start state: u = u_f, v = v_f, y = y_f, x_i = L_S - x_f by eq. A.1);
3. relax towards it: x_fc(n+1) = x_fc(n) + clip(alpha (x* - x_fc(n)), +-max_change)
   (alpha = ``relaxation``; alpha = 1 is the paper's law);
4. add last cycle's low-level tracking offset x_fc - x_f (``track_offset``), so
   the *measured* x_f, the rod model's input, meets the computed one, and
   command the low-level gait with (L_S, x_fc + offset), where the policy's
   L_S is the step length of the desired speed (``step_length``: by default
   proportional to u_fd, a constant 0.3 s step period; the paper's fixed L_S
   with ``step_exponent`` = 0).

Departures from the paper, all measured (docs/model.md section 9): the
speed-scaled L_S above (at fixed L_S = 0.18 m the CoM cannot vault over the foot
at 0.34 m/s, and 0.75 m/s holds on 2 of the 27 grounds of docs/afc-grounds.md), and three more:
lambda is identified on [-2, 1] instead of |lambda| <= 1, because on this plant
(whose stance leg holds the CoM height, unlike the rod) the identified ratio
sits near -1.1 ... -1.6 and a clip at -1 leaves a 2-6 % speed bias, while a
clip at -3 let the lambda of one transient cycle command a braking that
oscillated for 20 cycles at 0.75 m/s; the update is relaxed (alpha = 0.75),
because the deadbeat law (alpha = 1) meets a plant whose sensitivity du_f/dx_f
differs from the rod model's and oscillates into a fall within 10 cycles; and
x_fc >= 0.31 L_S (``final_x_min_fraction``), so that braking never leaves the
CoM too far behind the next foot to vault over it (without it, soft grounds
stalled in the start-up transient at 0.75 m/s). The exact roots are the default
(``mode="closed"``: closed forms; ``"exact"``: the rod module's bounded Newton
solves, same roots to 1e-9); ``mode="paper"``'s first-order lambda is biased
by C lambda^2 at lambda ~ -1.2.

A desired speed the rod model cannot produce from the current state (no real
x_fc) is clipped to the nearest end of [final_x_min, final_x_max] and the
cycle is flagged (``Command.no_root``); after ``max_unreachable`` such cycles
in a row the walk ends with POLICY_FAILURE (0: never, the walk goes on until
the robot physically falls).
"""
from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import jax.numpy as jnp

from afcjax._struct import pytree_dataclass
from afcjax.control import rod
from afcjax.control.rod import PAPER_ROD
from afcjax.control.policy import Command
from afcjax.validation import check_choice, check_range


MODES = ("closed",) + rod.MODES


@pytree_dataclass
class AFCParams:
    """AFC parameters (leaves: sweepable).

    desired_speed: u_fd (m/s); final_x_min/max: admissible x_fc (m); final_x_min_fraction: the AFC's
    least x_fc is also at least this fraction of the cycle's L_S (dimensionless; 0 = off): a CoM that
    brakes to a stop too far short of the next foot starts that cycle too far behind it to vault over
    (x_i = L_S - x_f), on soft ground at 0.75 m/s the start-up transient stalled so; lam_min/max:
    admissible lambda (dimensionless); relaxation: alpha in (0, 1] of the x_fc update
    (1 = the paper's deadbeat law); max_change: largest x_fc change per cycle (m);
    max_unreachable: cycles in a row without a real x_fc before POLICY_FAILURE (0 = never give up);
    step_speed, step_exponent, step_length_min/max: the policy's step length
    L_S = clip(gait.step_length (u_fd / step_speed)^step_exponent, min, max) (m/s, -, m, m;
    exponent 0 = the paper's fixed L_S); pass_speed: the over-the-foot step rule (m/s; 0 = off, the
    paper): the cycle's step is shortened, never the target speed changed, so that the next cycle starts at
    most sqrt(y (U^2 - pass_speed^2) / g) behind its foot, U the rod model's end speed at the command
    (``pass_step``); rod: the rod model's ``rod.RodConstants`` in eqs. (1)-(3)
    (default the paper's rod; ``afcjax.control.calibrate.CALIBRATED_ROD`` is fitted to this robot).
    """

    desired_speed: Any = 0.6
    final_x_min: Any = 0.03
    final_x_max: Any = 0.16
    final_x_min_fraction: Any = 0.31
    lam_min: Any = -2.0
    lam_max: Any = 1.0
    relaxation: Any = 0.75
    max_change: Any = 0.5
    max_unreachable: Any = 3
    step_speed: Any = 0.6
    step_exponent: Any = 1.0
    step_length_min: Any = 0.06
    step_length_max: Any = 0.30
    pass_speed: Any = 0.0
    rod: Any = PAPER_ROD

    def validate(self) -> "AFCParams":
        self.rod.validate()
        check_range("afc.desired_speed", self.desired_speed, 0.0, 3.0, unit="m/s", lo_open=True)
        check_range("afc.final_x_min", self.final_x_min, 0.0, 0.5, unit="m")
        check_range("afc.final_x_max", self.final_x_max, 0.0, 0.5, unit="m", lo_open=True)
        check_range("afc.final_x_min_fraction", self.final_x_min_fraction, 0.0, 0.9)
        check_range("afc.lam_min", self.lam_min, -10.0, 1.0)
        check_range("afc.lam_max", self.lam_max, -1.0, 10.0)
        check_range("afc.relaxation", self.relaxation, 0.0, 1.0, lo_open=True)
        check_range("afc.max_change", self.max_change, 0.0, 0.5, unit="m", lo_open=True)
        check_range("afc.max_unreachable", self.max_unreachable, 0, 1000)
        check_range("afc.step_speed", self.step_speed, 0.0, 3.0, unit="m/s", lo_open=True)
        check_range("afc.step_exponent", self.step_exponent, 0.0, 2.0)
        check_range("afc.step_length_min", self.step_length_min, 0.0, 1.0, unit="m", lo_open=True)
        check_range("afc.step_length_max", self.step_length_max, 0.0, 1.0, unit="m", lo_open=True)
        check_range("afc.pass_speed", self.pass_speed, 0.0, 1.0, unit="m/s")
        return self


def step_length(gait, afc: AFCParams):
    """The AFC's step length for its desired speed (m).

    L_S = clip(gait.step_length (u_fd / step_speed)^step_exponent, step_length_min, step_length_max):
    with the default exponent 1, a constant step period gait.step_length / step_speed (0.3 s), and
    exactly gait.step_length at u_fd = step_speed. Exponent 0 is the paper's fixed L_S.
    """
    ratio = jnp.asarray(afc.desired_speed) / jnp.asarray(afc.step_speed)
    scaled = jnp.asarray(gait.step_length) * ratio ** jnp.asarray(afc.step_exponent)
    return jnp.clip(scaled, afc.step_length_min, afc.step_length_max)


def pass_step(step_length, final_x, end_speed, height, afc: AFCParams, g):
    """The cycle's step (m) under the over-the-foot rule: L_S = min(step_length, x_f + sqrt(y (U^2 - v^2) / g)),
    at least ``afc.step_length_min``; unchanged where ``afc.pass_speed`` v is 0 (off).

    A linear inverted pendulum at height y = ``height`` (m) that starts x_i = L_S - x_f behind its foot with
    speed U = ``end_speed`` (m/s) passes over it at speed v iff U^2 - (g / y) x_i^2 >= v^2; ``final_x`` (m) is
    where the CoM is expected at the touchdown that ends the cycle. The rule changes the step, not u_fd.
    """
    reach = jnp.sqrt(height / g * jnp.maximum(end_speed**2 - afc.pass_speed**2, 0.0))
    capped = jnp.clip(final_x + reach, afc.step_length_min, step_length)
    return jnp.where(afc.pass_speed > 0, capped, step_length)


class AFCState(NamedTuple):
    """AFC memory between touchdowns: last cycle's tracking offset x_fc - x_f (m), the last
    model-level x_fc before the offset (m, the relaxation's start), how many cycles in a row
    had no real x_fc (int32), and the last identified lambda."""

    offset: Any
    final_x: Any
    unreachable: Any
    lam: Any


@dataclasses.dataclass(frozen=True)
class AFC:
    """AFC policy. mode: ``closed`` (default: the exact roots of eqs. 2-3 from their closed forms,
    O(1) work), ``exact`` (the same roots by bounded Newton iterations, ``rod`` module) or ``paper``
    (the first-order steps the paper prints); track_offset: add last cycle's x_fc - x_f to the
    command. Parameters: ``params.policy`` is an ``AFCParams``."""

    mode: str = "closed"
    track_offset: bool = True

    def __post_init__(self):
        check_choice("afc.mode", self.mode, MODES)

    def init(self, params):
        """Cycle 0 of the AFC policy: the nominal gait scaled to the desired speed, L_S =
        ``step_length(gait, afc)`` and x_fc = gait.final_com_x L_S / gait.step_length (the nominal
        gait itself at u_fd = step_speed)."""
        command, state = self.start(params.gait, params.policy)
        L_S = step_length(params.gait, params.policy)
        x_fc = command.final_com_x * (L_S / command.step_length)
        return command._replace(step_length=L_S, final_com_x=x_fc), state._replace(final_x=x_fc)

    def update(self, params, state, record):
        return self.control(params.policy, state, record, step_length(params.gait, params.policy),
                            jnp.asarray(params.policy.desired_speed), g=params.robot.gravity)

    def start(self, gait, afc: AFCParams):
        """Command for cycle 0 (the nominal gait, gait.step_length and gait.final_com_x) and the initial
        ``AFCState``; the pothole strategies start from it, the AFC policy's ``init`` scales it."""
        zero = jnp.zeros_like(jnp.asarray(gait.step_length))
        command = Command(
            step_length=jnp.asarray(gait.step_length),
            final_com_x=jnp.asarray(gait.final_com_x),
            desired_speed=jnp.asarray(afc.desired_speed) + zero,
            dissipation_ratio=zero,
            status=jnp.int32(0),
            no_root=zero,
        )
        return command, AFCState(zero, jnp.asarray(gait.final_com_x) + zero, jnp.int32(0), zero)

    def control(self, afc: AFCParams, state: AFCState, record, step_length, desired_speed, *, g, final_x_floor=None,
                hold_lambda=None, final_x_bounds=None, give_up=True, keep_step=None):
        """One AFC update at a touchdown: (Command for the next cycle, new AFCState).

        record: the finished cycle's ``CycleRecord``; step_length: the next cycle's L_S (m);
        desired_speed: its u_fd (m/s); final_x_floor: optional lower bound on the model-level
        x_fc (m) for this cycle only (the relaxation goes on from the unbounded value), used by the
        pothole strategies in a span cycle; hold_lambda: optional bool, keep the last lambda
        instead of identifying it on this record (a cycle of another gait: the strategies'
        adjustment and span cycles); g: gravity (m/s^2) of the rod model (the robot's, ``robot.gravity``);
        final_x_bounds: optional (lower, upper) bounds of the command for this cycle instead of (final_x_min, final_x_max) (m; the
        pothole strategies limit braking and let a span cycle send the CoM further); give_up: False =
        never end the walk with POLICY_FAILURE, whatever ``max_unreachable`` says; keep_step: optional bool,
        this cycle's step is not shortened by ``pass_step`` (the strategies' span cycle must reach past the
        pothole). All () arrays.
        """
        lam_args = (record.u_f, record.v_i, record.u_i, record.x_i, record.x_f, record.y_i)
        if self.mode == "closed":
            lam, lam_status = rod.identify_lambda_closed_form(*lam_args, g=g, lam_min=afc.lam_min, lam_max=afc.lam_max,
                                                              constants=afc.rod)
        else:
            lam, lam_status = rod.identify_lambda(*lam_args, mode=self.mode, g=g, lam_min=afc.lam_min, lam_max=afc.lam_max,
                                                  constants=afc.rod)
        if hold_lambda is not None:
            lam = jnp.where(hold_lambda, state.lam, lam)
            lam_status = jnp.where(hold_lambda, rod.STATUS_OK, lam_status)
        x_i_next = record.step_length - record.x_f
        # the AFC's own x_fc range; a caller's final_x_bounds replaces it (the rod solve keeps final_x_min)
        x_min = afc.final_x_min if final_x_bounds is not None else jnp.maximum(afc.final_x_min, afc.final_x_min_fraction * step_length)
        bounds = dict(x_min=x_min, x_max=afc.final_x_max, constants=afc.rod)
        if self.mode == "closed":
            x_star, x_status = rod.touchdown_position_closed_form(
                lam, record.v_f, record.u_f, x_i_next, record.y_f, desired_speed, g=g, **bounds)
        else:
            x_star, x_status = rod.touchdown_position(
                lam, record.v_f, record.u_f, x_i_next, record.y_f, step_length, desired_speed, mode=self.mode, g=g,
                **bounds)
        x_fc = state.final_x + jnp.clip(afc.relaxation * (x_star - state.final_x), -afc.max_change, afc.max_change)
        commanded = x_fc if final_x_floor is None else jnp.maximum(x_fc, final_x_floor)
        offset = record.x_fc - record.x_f if self.track_offset else state.offset
        no_solution = (lam_status == rod.STATUS_NO_REAL_SOLUTION) | (x_status == rod.STATUS_NO_REAL_SOLUTION)
        unreachable = jnp.where(no_solution, state.unreachable + 1, 0)
        final_com_x = jnp.clip(commanded + offset, *(final_x_bounds or (x_min, afc.final_x_max)))
        # where the CoM is expected at the touchdown (the gait lands last cycle's x_fc - x_f short of the command)
        expected_x_f = final_com_x - jnp.maximum(record.x_fc - record.x_f, 0.0)
        end_speed = rod.rod_velocity(lam, record.v_f, record.u_f, x_i_next, expected_x_f, record.y_f, g=g, constants=afc.rod)
        step = pass_step(step_length, expected_x_f, end_speed, record.y_f, afc, g)
        command = Command(
            step_length=step if keep_step is None else jnp.where(keep_step, step_length, step),
            final_com_x=final_com_x,
            desired_speed=desired_speed,
            dissipation_ratio=lam,
            status=jnp.where(give_up & (afc.max_unreachable > 0) & (unreachable >= afc.max_unreachable),
                             jnp.int32(1), jnp.int32(0)),
            no_root=no_solution.astype(x_fc.dtype),
        )
        return command, AFCState(offset, x_fc, unreachable, lam)
