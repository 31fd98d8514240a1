"""Striding over potholes: the step-length (eq. 5) and desired-velocity (eq. 6) substrategies.

``PotholeStrategy`` is a walking policy (``afcjax.control.policy``) that wraps the AFC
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
- every other cycle: nominal L_Sd (with ``realign``, the step to the planned
  foothold (n + 1) L_Sd), and the base policy's x_fc and u_fd;
- adjustment cycle, ``adjust_com_fraction`` < 1: x_fc at most that fraction of its step, so the
  span cycle starts with the CoM behind the take-off foot and its long swing has time;
- ``crossing`` = 1: from ``slow_before`` cycles before a span cycle to ``slow_after`` cycles after
  it, u_fd is at most ``crossing_speed`` (the LIP walk on the plan step that passes its feet at
  ``vault_speed``): faster walks slow down to cross;
- ``vault_guard`` = 1: x_fc at least ``vault_floor`` (the cycle after the next one passes its foot);
- with ``hold_lambda`` = 1, lambda is not identified on an adjustment or span
  cycle (a different gait, not the ground's dissipation): the AFC keeps the
  last lambda and eq. (2) resumes on the recovery cycle.

The field defaults of ``StrategyParams`` are the robust controller's
(``hold_lambda``, ``realign``, ``brake_x_min``, ``span_x_max``, ``velocity_cap``,
``give_up``, ``adjust_com_fraction``, ``vault_guard``, ``crossing``);
``StrategyParams.paper`` (fields ``paper_fields``) is the strategy as printed (eq. (2) on every
cycle, L_Sd from wherever the foot is, eq. (6) as printed, the AFC's x_fc range and
give-up rule, no slow-down). The named controllers that combine an AFC with these fields
("literal", "calibrated", "robust") are ``afcjax.control.presets``; docs/potholes.md section 2
compares them.

A pothole at span step 2 has its adjustment cycle at cycle 0, whose command
is the nominal start; the step-length substrategy cannot act on it.
"""
from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import jax.numpy as jnp

from afcjax._struct import pytree_dataclass
from afcjax.control.afc import AFC, AFCParams, AFCState
from afcjax.control.policy import Command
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
    adjust_com_fraction: largest x_fc in the adjustment cycle, as a fraction of its step (dimensionless;
    >= 1 leaves the AFC's bound): a lower x_fc starts the span cycle with the CoM further behind the
    take-off foot, so the span's long swing has more CoM travel, and time, to cover its distance.
    hold_lambda: 1.0 = keep the last lambda through adjustment and span cycles and the ``hold_after``
    cycles after a span, 0.0 = identify it on every cycle (the paper).
    hold_after: cycles after a span cycle whose lambda is not identified either (a count): they start far
    from the normal gait's state, and a lambda identified there (often at its clip) was then held through
    the next pothole's adjustment and span cycles when two potholes lie 4-5 steps apart.
    vault_guard: 1.0 = bound x_fc from below so that the cycle after the next one can carry the CoM over
    its foot (``vault_floor``: the inverted-pendulum energy bound, two cycles ahead), 0.0 = off (the
    paper's one-cycle law).
    vault_speed: the least CoM speed over the foot (m/s) that the bound keeps in that cycle and that the
    crossing speed is computed for.
    loss_rate: weight (0-1] of the newest normal cycle in the running estimate of the per-cycle
    orbital-energy loss that the bound uses (dimensionless).
    loss_floor: least per-cycle loss (m^2/s^2) the bound assumes: the estimate is often negative (the stance
    leg and the swing reaction add energy on some cycles), and a bound that counts on a gain lets the AFC
    brake into a stall.
    realign: 1.0 = a normal cycle steps to its planned foothold (n + 1) L_Sd (``gait.step_length``),
    so footholds return to the plan the potholes were placed on after a span; 0.0 = nominal L_Sd from
    wherever the foot is (the paper).
    realign_limit: largest change (m) of a realigning step from L_Sd.
    span_x_max: largest x_fc (m) of a span cycle (the AFC's final_x_max bounds every other cycle);
    a wide span needs the CoM about half-way over it, beyond final_x_max.
    velocity_cap: eq. (6) raises u_fd after a span to at most the nominal u_fd plus this (m/s; 0 = eq. (6)
    can only lower u_fd, when the span ends slower than the nominal u_fd).
    brake_x_min: least commanded x_fc (m) of every other cycle, instead of the AFC's final_x_min: a
    shorter x_fc brakes harder but starts the next cycle further behind its foot.
    crossing: 1.0 = near a pothole, from ``slow_before`` cycles before its span cycle to ``slow_after``
    cycles after it, u_fd is at most the crossing speed ``crossing_speed`` (the slowest walk on the plan
    step that passes over its feet at ``vault_speed``), so a faster walk slows down to cross; 0.0 = off.
    slow_before, slow_after: cycles (counts, compared with the cycle index).
    give_up: 1.0 = end the walk with POLICY_FAILURE after ``afc.max_unreachable`` cycles in a row
    without a real x_fc (the AFC's rule); 0.0 = never: such a cycle takes the nearest feasible x_fc
    (``Command.no_root``) and the walk ends only when the robot physically falls.

    The field defaults are the robust controller's (docs/potholes.md section 2);
    ``StrategyParams.paper`` is the strategy as printed (``paper_fields``).
    """

    afc: AFCParams = AFCParams()
    step_length_control: Any = 1.0
    velocity_control: Any = 1.0
    margin: Any = 0.01
    span_landing: Any = 0.03
    span_com_fraction: Any = 0.5
    adjust_com_fraction: Any = 0.6
    hold_lambda: Any = 1.0
    vault_guard: Any = 1.0
    vault_speed: Any = 0.3
    loss_rate: Any = 0.5
    loss_floor: Any = -0.06
    realign: Any = 1.0
    realign_limit: Any = 0.05
    span_x_max: Any = 0.22
    velocity_cap: Any = 0.0
    brake_x_min: Any = 0.07
    give_up: Any = 0.0
    crossing: Any = 1.0
    slow_before: Any = 3.0
    slow_after: Any = 4.0
    hold_after: Any = 2.0

    @classmethod
    def paper(cls, afc: AFCParams = AFCParams(), **overrides) -> "StrategyParams":
        """The strategy as printed over the AFC parameters ``afc`` (``paper_fields``); keywords override fields."""
        return cls(afc, **{**paper_fields(afc), **overrides})

    def validate(self) -> "StrategyParams":
        self.afc.validate()
        for name in ("step_length_control", "velocity_control", "hold_lambda", "vault_guard", "realign", "give_up",
                     "crossing"):
            value = getattr(self, name)
            if is_concrete(value) and not jnp.all((jnp.asarray(value) == 0) | (jnp.asarray(value) == 1)):
                raise ParameterError(f"strategy.{name} must be 0 (off) or 1 (on); got {value}")
        check_range("strategy.margin", self.margin, 0.0, 0.1, unit="m", lo_open=True)
        check_range("strategy.span_landing", self.span_landing, 0.0, 0.1, unit="m", lo_open=True)
        check_range("strategy.span_com_fraction", self.span_com_fraction, 0.0, 1.0)
        check_range("strategy.adjust_com_fraction", self.adjust_com_fraction, 0.0, 10.0, lo_open=True)
        check_range("strategy.vault_speed", self.vault_speed, 0.0, 2.0, unit="m/s")
        check_range("strategy.loss_rate", self.loss_rate, 0.0, 1.0, lo_open=True)
        check_range("strategy.loss_floor", self.loss_floor, -10.0, 10.0, unit="m^2/s^2")
        check_range("strategy.realign_limit", self.realign_limit, 0.0, 0.1, unit="m")
        check_range("strategy.span_x_max", self.span_x_max, 0.0, 0.5, unit="m", lo_open=True)
        check_range("strategy.velocity_cap", self.velocity_cap, 0.0, 10.0, unit="m/s")
        check_range("strategy.brake_x_min", self.brake_x_min, 0.0, 0.5, unit="m")
        check_range("strategy.slow_before", self.slow_before, 0.0, 10.0)
        check_range("strategy.slow_after", self.slow_after, 0.0, 10.0)
        check_range("strategy.hold_after", self.hold_after, 0.0, 10.0)
        return self


def paper_fields(afc: AFCParams) -> dict:
    """The ``StrategyParams`` fields (name -> value) in which the strategy as printed departs from the field
    defaults: lambda identified on every cycle, the one-cycle law (no vault guard), nominal L_Sd from wherever
    the foot is, eq. (6) unbounded, the AFC's own x_fc range ``afc.final_x_min/max`` (span and adjustment
    cycles too), its give-up rule and no slow-down to cross."""
    return dict(hold_lambda=0.0, vault_guard=0.0, realign=0.0, span_x_max=afc.final_x_max, velocity_cap=10.0,
                brake_x_min=afc.final_x_min, give_up=1.0, adjust_com_fraction=10.0, crossing=0.0)


class StrategyState(NamedTuple):
    """Policy memory: the AFC's state, the stance foot's x (m), the cycle about to start (int32),
    the last span cycle's index (int32, ``NO_SPAN`` before any), its end velocity u_f (m/s), and the
    running estimate of the orbital-energy loss per normal cycle (m^2/s^2, ``orbital_energy``)."""

    afc: AFCState
    stance_x: Any
    cycle: Any
    last_span: Any
    span_speed: Any
    loss: Any


def orbital_energy(u, x, y, g):
    """Orbital energy per unit mass of the linear inverted pendulum at height y (m^2/s^2): u^2 - (g / y) x^2.

    u: CoM forward speed (m/s); x: CoM distance from the stance foot (m, either sign); y: CoM height (m).
    At constant height it is conserved over a stance; the CoM passes over the foot iff it is > 0, with
    speed sqrt of it there.
    """
    return u**2 - (g / y) * x**2


def crossing_speed(step_length, height, vault_speed, g):
    """Slowest end velocity u_f (m/s) of a symmetric LIP gait of step ``step_length`` (m) at CoM height ``height``
    (m) whose CoM passes over each foot at ``vault_speed`` (m/s): u_f^2 = v^2 + (g / y) (L_S / 2)^2
    (``orbital_energy`` at x = L_S / 2). 0.54 m/s for 0.18 m steps at 0.4 m with v = 0.3 m/s."""
    return jnp.sqrt(vault_speed**2 + (g / height) * (0.5 * step_length) ** 2)


def vault_floor(energy, loss, step_length, y, vault_speed, g):
    """Least x_fc (m) for which the cycle after the next one carries the CoM over its foot (LIP bound).

    The next cycle starts with orbital energy ``energy`` (E1) and ends, after a loss ``loss`` (D), at
    x_fc with u_f^2 = E1 - D + w^2 x_fc^2 (w^2 = g / y); the cycle after starts x_i = L_S - x_fc behind
    its foot (L_S = ``step_length``, the next cycle's step), so its energy is u_f^2 - w^2 (L_S - x_fc)^2
    and, after another loss D, the speed over its foot is at least ``vault_speed`` (v) iff
    E1 - 2 D + w^2 (2 L_S x_fc - L_S^2) >= v^2, i.e.

        x_fc >= L_S / 2 + (v^2 + 2 D - E1) / (2 w^2 L_S).

    The bound is linear in x_fc because the two quadratic terms cancel. Units: m^2/s^2, m, m/s.
    """
    w2 = g / y
    return 0.5 * step_length + (vault_speed**2 + 2.0 * loss - energy) / (2.0 * w2 * step_length)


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
        return command, StrategyState(afc_state, zero, jnp.int32(0), jnp.int32(NO_SPAN), zero, zero)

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
        # a normal cycle, realigning: to planned foothold n + 1 at (n + 1) L_Sd, at most realign_limit off L_Sd
        planned = jnp.clip((n + 1) * nominal - x_stance, nominal - p.realign_limit, nominal + p.realign_limit)
        normal_step = jnp.where(p.realign > 0.5, planned, nominal)
        step_length = jnp.where(
            is_span,
            far_edge + p.span_landing - x_stance,
            jnp.where(is_adjustment & (p.step_length_control > 0.5), near_edge - p.margin - x_stance, normal_step),
        )
        floor = jnp.where(is_span, p.span_com_fraction * step_length, 0.0)

        # eq. (6): schedule of the desired velocity after the span cycle i.
        finished_was_span = jnp.any(steps - 1 == finished)
        finished_was_special = finished_was_span | jnp.any(steps - 2 == finished)
        last_span = jnp.where(finished_was_span, finished, state.last_span)
        span_speed = jnp.where(finished_was_span, jnp.minimum(record.u_f, p.afc.desired_speed + p.velocity_cap),
                               state.span_speed)
        after = n - last_span
        recovering = (after >= 2) & (after - 1 <= p.hold_after)  # the finished cycle is 1 ... hold_after past a span
        u_nominal = jnp.asarray(p.afc.desired_speed)
        on = p.velocity_control > 0.5
        desired = jnp.where(on & ((after == 1) | (after == 2)), span_speed,
                            jnp.where(on & (after == 3), 0.5 * (record.u_f + u_nominal), u_nominal))
        # slowing down to cross: cycles to the next span cycle (>= 0) or since the last one
        g = params.robot.gravity
        to_span = jnp.min(jnp.where(steps - 1 >= n, steps - 1 - n, 10**6), initial=10**6)  # no potholes: none ahead
        near = (to_span <= p.slow_before) | (after <= p.slow_after)
        slow = crossing_speed(nominal, gait.com_height, p.vault_speed, g)
        desired = jnp.where(near & (p.crossing > 0.5), jnp.minimum(desired, slow), desired)

        # the over-the-foot bound two cycles ahead, with the loss estimated on normal cycles only
        measured_loss = (orbital_energy(record.u_i, record.x_i, record.y_i, g)
                         - orbital_energy(record.u_f, record.x_f, record.y_f, g))
        loss = jnp.where(finished_was_special, state.loss, state.loss + p.loss_rate * (measured_loss - state.loss))
        energy = orbital_energy(record.u_f, record.step_length - record.x_f, record.y_f, g)
        vault = vault_floor(energy, jnp.maximum(loss, p.loss_floor), step_length, record.y_f, p.vault_speed, g)
        floor = jnp.where(p.vault_guard > 0.5, jnp.maximum(floor, vault), floor)

        # the command's x_fc range this cycle; the upper bound wins over the floors above
        upper = jnp.where(is_span, p.span_x_max,
                          jnp.where(is_adjustment, jnp.minimum(p.afc.final_x_max, p.adjust_com_fraction * step_length),
                                    p.afc.final_x_max))
        if self.base == "afc":
            command, afc_state = self.afc.control(p.afc, state.afc, record, step_length, desired, final_x_floor=floor,
                                                  hold_lambda=(finished_was_special | recovering) & (p.hold_lambda > 0.5),
                                                  g=g, give_up=p.give_up > 0.5, keep_step=is_span,
                                                  final_x_bounds=(jnp.minimum(p.brake_x_min, upper), upper))
        else:
            command = Command(
                step_length=step_length,
                final_com_x=jnp.maximum(jnp.asarray(gait.final_com_x), floor),
                desired_speed=jnp.zeros_like(nominal),
                dissipation_ratio=jnp.zeros_like(nominal),
                status=jnp.int32(0),
                no_root=jnp.zeros_like(nominal),
            )
            afc_state = state.afc
        return command, StrategyState(afc_state, x_stance, n, last_span, span_speed, loss)
