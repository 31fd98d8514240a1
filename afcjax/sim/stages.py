"""The stages of one walk's loop iteration, for one walk (``afcjax.sim.walk`` maps them over a batch).

``WalkCarry`` is the loop's state and ``init_carry`` its value at t = 0. One
iteration: ``step_and_detect`` (``_control``: gait torques; ``_physics``: one
``integrator.step``; ``_touchdown``: detection), then on a touchdown
``book_touchdown`` (event location on the dense output, the cycle's
record, the policy update, the leg swap; ``no_touchdown`` otherwise),
``status_of`` (falls and completion in priority order) and ``next_carry``.
"""
from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from afcjax.control import gait as gaitlib
from afcjax.control.policy import Command
from afcjax.physics import integrator
from afcjax.physics import kinematics as kin
from afcjax.physics import terrain as terr
from afcjax.physics.terrain import Terrain
from afcjax.sim import events
from afcjax.sim import status as st
from afcjax.sim.initial import initial_state
from afcjax.sim.records import UNWRITTEN_SLOTS, CycleRecord, empty_records, pack_record
from afcjax.sim.types import RunConfig, WalkParams

TOUCHDOWN_MIN_PHASE = 0.5
Array = jax.Array
class WalkCarry(NamedTuple):
    """The scan carry of one walk (every field for one instance; scalars unless a shape is given)."""

    q: Array  # (6,) generalized coordinates
    qd: Array  # (6,) generalized velocities
    accel: Array  # (6,) slope of qd at this node for the dense output (backward difference, 1/s * qd units)
    step: Array  # int32 full steps so far (the chunks' and the trajectory's step count)
    since: Array  # int32 full steps since the last touchdown (time = cycle_t0 + since * dt)
    phase: gaitlib.GaitPhase  # the low-level gait's cycle constants
    start: Array  # (4,) u_i, v_i, x_i, y_i of the current cycle (m/s, m)
    cycle_t0: Array  # s, time of the touchdown that started the current cycle
    cycle: Array  # int32 completed cycles
    foot_step: Array  # (2,) int32 index of the footstep each foot stands on
    status: Array  # int32 ``afcjax.sim.status`` code
    command: Command  # the command in force
    policy_state: Any  # the policy's own state (a PyTree)
    records: Array  # (max_cycles, 15) packed CycleRecord rows (``pack_record``); written once per chunk
    unwritten: Array  # (UNWRITTEN_SLOTS, 15) finished rows not yet in ``records``
    unwritten_rows: Array  # (UNWRITTEN_SLOTS,) int32 their row indices (max_cycles: empty slot)
    n_unwritten: Array  # int32 filled slots
    max_penetration: Array  # m, deepest foot penetration over supported ground so far
    actuator_work: Array  # J, accumulated over accepted steps


class Touchdown(NamedTuple):
    """What a touchdown changes (``book_touchdown``); without one, the step's end and the carry's values."""

    q: Array  # (6,) state accepted by this iteration: the event state on a touchdown
    qd: Array
    accel: Array  # (6,) its dense-output slope of qd
    fraction: Array  # part of the step advanced (theta on a touchdown, else 1)
    command: Command
    policy_state: Any
    phase: gaitlib.GaitPhase
    start: Array
    record: CycleRecord  # the record of the cycle that ended (scalars; empty without a touchdown)


def _com_and_velocity(robot, q, qd):
    return jax.jvp(lambda qq: kin.com_position(robot, qq), (q,), (qd,))


def _joint_velocities(qd):
    """Joint velocities (3,) [hip = theta_B - theta_A, knee A, knee B] (rad/s): ``ACTUATION.T @ qd``."""
    return jnp.stack([qd[4] - qd[2], qd[3], qd[5]])


def init_carry(params: WalkParams, run: RunConfig, start=None) -> WalkCarry:
    """Carry of the scan at t = 0 (``start``: see ``walk``)."""
    command, policy_state = run.policy.init(params)
    if start is None:
        q, qd = initial_state(params, command)
    else:
        q, qd, *memory = start
        command, policy_state = memory or (command, policy_state)
    robot = params.robot
    feet = kin.foot_positions(robot, q)
    com, vcom = _com_and_velocity(robot, q, qd)
    phase = gaitlib.GaitPhase(
        stance=jnp.int32(kin.LEG_A),
        stance_x=feet[0, 0],
        swing_x0=feet[1, 0],
        x_i=feet[0, 0] - com[0],
        step_length=command.step_length,
        final_com_x=command.final_com_x,
    )
    zero = jnp.zeros((), q.dtype)
    return WalkCarry(
        q=q,
        qd=qd,
        accel=jnp.zeros_like(qd),
        step=jnp.int32(0),
        since=jnp.int32(0),
        phase=phase,
        start=jnp.stack([vcom[0], vcom[1], phase.x_i, com[1]]),
        cycle_t0=zero,
        cycle=jnp.int32(0),
        foot_step=jnp.array([0, -1], jnp.int32),
        status=jnp.int32(st.RUNNING),
        command=command,
        policy_state=policy_state,
        records=jnp.zeros((run.max_cycles, len(CycleRecord._fields)), q.dtype),
        unwritten=jnp.zeros((UNWRITTEN_SLOTS, len(CycleRecord._fields)), q.dtype),
        unwritten_rows=jnp.full(UNWRITTEN_SLOTS, run.max_cycles, jnp.int32),
        n_unwritten=jnp.int32(0),
        max_penetration=zero,
        actuator_work=zero,
    )


def carry_time(run: RunConfig, c: WalkCarry):
    """Simulated time of the carry's state (s): the last touchdown's time plus the full steps since."""
    return c.cycle_t0 + c.since * run.sim.dt


def _foot_coordinates(terrain: Terrain, feet, foot_step):
    if terrain.basis == "step":
        return foot_step.astype(feet.dtype)
    return feet[:, 0]


# ------------------------------------------------------------------------------------ loop stages


def _control(params: WalkParams, c: WalkCarry):
    """Gait torques (3,) for this step (N*m), held over it."""
    return gaitlib.joint_torques(params.robot, params.gait, c.phase, c.q, c.qd)


def _physics(params: WalkParams, run: RunConfig, c: WalkCarry, tau, feet0) -> integrator.State:
    """One integration step from the carry's state (feet0 (2, 2): the feet at its start)."""
    model = integrator.Model(params.robot, params.terrain, run.sim)
    control = integrator.Control(tau, _foot_coordinates(params.terrain, feet0, c.foot_step))
    return integrator.step(model, integrator.State.of(c.q, c.qd), control)


def _touchdown(params: WalkParams, c: WalkCarry, new: integrator.State, feet0, feet1):
    """The swing foot crossed supported ground after mid-swing in this step."""
    swing = 1 - c.phase.stance
    supported = ~terr.in_pothole(params.terrain, feet1[swing, 0])
    return ((feet0[swing, 1] > 0) & (feet1[swing, 1] <= 0) & supported
            & (gaitlib.phase(params.robot, c.phase, new.q) > TOUCHDOWN_MIN_PHASE))


def _event_state(params: WalkParams, run: RunConfig, c: WalkCarry, new: integrator.State):
    """(theta, q_e, qd_e, accel_e): where in the step the swing foot reaches y = 0, and the state there,
    on the Hermite dense output (``afcjax.sim.events``; node slopes qd for q, the backward difference
    for qd, the foot's vertical velocity for its height)."""
    robot, dt = params.robot, run.sim.dt
    swing = 1 - c.phase.stance
    height = lambda q: kin.foot_positions(robot, q)[swing, 1]
    y0, s0 = jax.jvp(height, (c.q,), (c.qd,))
    y1, s1 = jax.jvp(height, (new.q,), (new.qd,))
    theta = events.crossing_fraction(y0, s0, y1, s1, dt)
    accel1 = (new.qd - c.qd) / dt
    q_e, _ = events.hermite(c.q, c.qd, new.q, new.qd, theta, dt)
    qd_e, qd_slope = events.hermite(c.qd, c.accel, new.qd, accel1, theta, dt)
    return theta, q_e, qd_e, qd_slope / dt


def book_touchdown(params: WalkParams, run: RunConfig, c: WalkCarry, new: integrator.State) -> Touchdown:
    """Event state, the finished cycle's record, the policy update and the swapped gait phase."""
    robot = params.robot
    stance, swing = c.phase.stance, 1 - c.phase.stance
    theta, q_e, qd_e, accel_e = _event_state(params, run, c, new)
    com_e, vcom_e = _com_and_velocity(robot, q_e, qd_e)
    feet_e = kin.foot_positions(robot, q_e)
    record = CycleRecord(
        t=carry_time(run, c) + theta * run.sim.dt,
        u_i=c.start[0],
        v_i=c.start[1],
        x_i=c.start[2],
        y_i=c.start[3],
        u_f=vcom_e[0],
        v_f=vcom_e[1],
        x_f=com_e[0] - c.phase.stance_x,
        y_f=com_e[1],
        step_length=feet_e[swing, 0] - c.phase.stance_x,
        x_fc=c.command.final_com_x,
        u_fd=c.command.desired_speed,
        lam=c.command.dissipation_ratio,
        no_root=c.command.no_root,
        status=jnp.int32(st.RUNNING),
    )
    command, policy_state = run.policy.update(params, c.policy_state, record)
    new_phase = gaitlib.GaitPhase(
        stance=swing,
        stance_x=feet_e[swing, 0],
        swing_x0=feet_e[stance, 0],
        x_i=feet_e[swing, 0] - com_e[0],
        step_length=command.step_length,
        final_com_x=command.final_com_x,
    )
    start = jnp.stack([vcom_e[0], vcom_e[1], new_phase.x_i, com_e[1]])
    return Touchdown(q_e, qd_e, accel_e, theta, command, policy_state, new_phase, start, record)


def no_touchdown(run: RunConfig, c: WalkCarry, new: integrator.State) -> Touchdown:
    """The ``Touchdown`` of an ordinary step: its end state, the carry's cycle values."""
    return Touchdown(new.q, new.qd, (new.qd - c.qd) / run.sim.dt, jnp.ones((), c.q.dtype), c.command,
                     c.policy_state, c.phase, c.start, empty_records((), c.q.dtype))


def status_of(params: WalkParams, run: RunConfig, c: WalkCarry, event: Touchdown, touchdown):
    """Status of the state this iteration accepts (the event state on a touchdown): falls and completion
    in priority order; a touchdown is not checked for a stall (its next step is)."""
    gait, robot = params.gait, params.robot
    q, qd = event.q, event.qd
    _, vcom = _com_and_velocity(robot, q, qd)
    feet = kin.foot_positions(robot, q)
    t = carry_time(run, c) + event.fraction * run.sim.dt
    finite = jnp.all(jnp.isfinite(q)) & jnp.all(jnp.isfinite(qd))
    cycles = c.cycle + touchdown.astype(jnp.int32)
    conditions = [
        (~finite, st.NONFINITE),
        (jnp.minimum(feet[0, 1], feet[1, 1]) < -params.terrain.pothole_depth, st.FOOT_IN_POTHOLE),
        (q[1] < gait.min_hip_height, st.HIP_COLLAPSE),
        ((vcom[0] < 0) & ~touchdown, st.STALL),
        (t - c.cycle_t0 > gait.max_cycle_time, st.TIMEOUT),
        (touchdown & (event.command.status != 0), st.POLICY_FAILURE),
        (cycles >= run.max_cycles, st.COMPLETED),
    ]
    status = jnp.int32(st.RUNNING)
    for cond, code in reversed(conditions):
        status = jnp.where(cond, jnp.int32(code), status)
    return status


def next_carry(run: RunConfig, c: WalkCarry, new: integrator.State, tau, touchdown, event: Touchdown,
          status) -> WalkCarry:
    """The next carry: the accepted state (the step's end, or the event state on a touchdown) unless
    the walk fell (a fall freezes the last good state, so a NaN never leaks into the carry); the
    finished cycle's row into a slot; work over the part of the step advanced."""
    max_cycles = run.max_cycles
    swing = 1 - c.phase.stance
    fell = (status != st.RUNNING) & (status != st.COMPLETED)
    accept = ~fell
    # the cycle that ended at this touchdown is complete even when the policy then fails
    write = touchdown & (~fell | (status == st.POLICY_FAILURE))
    fill = write & (jnp.arange(UNWRITTEN_SLOTS) == c.n_unwritten)
    done = pack_record(event.record._replace(status=status), c.unwritten.dtype)
    power = jnp.abs(tau * _joint_velocities(new.qd))
    work = event.fraction * run.sim.dt * (power[0] + power[1] + power[2])
    deepest = jnp.maximum(c.max_penetration, jnp.maximum(new.info.penetration[0], new.info.penetration[1]))
    keep = lambda a, b: jnp.where(accept, a, b)
    return WalkCarry(
        q=keep(event.q, c.q),
        qd=keep(event.qd, c.qd),
        accel=keep(event.accel, c.accel),
        step=c.step + (~touchdown).astype(jnp.int32),
        since=jnp.where(touchdown, 0, c.since + 1),
        phase=event.phase,
        start=event.start,
        cycle_t0=jnp.where(touchdown, event.record.t, c.cycle_t0),
        cycle=c.cycle + touchdown.astype(jnp.int32),
        foot_step=jnp.where(touchdown, c.foot_step.at[swing].set(c.cycle + 1), c.foot_step),
        status=status,
        command=event.command,
        policy_state=event.policy_state,
        records=c.records,
        unwritten=jnp.where(fill[:, None], done[None, :], c.unwritten),
        unwritten_rows=jnp.where(fill, jnp.minimum(c.cycle, max_cycles - 1), c.unwritten_rows),
        n_unwritten=c.n_unwritten + write.astype(jnp.int32),
        max_penetration=keep(deepest, c.max_penetration),
        actuator_work=keep(c.actuator_work + work, c.actuator_work),
    )


def step_and_detect(params: WalkParams, run: RunConfig, c: WalkCarry):
    """Gait torques, one physics step, and whether the swing foot lands in it."""
    tau = _control(params, c)
    feet0 = kin.foot_positions(params.robot, c.q)
    new = _physics(params, run, c, tau, feet0)
    feet1 = kin.foot_positions(params.robot, new.q)
    return tau, new, _touchdown(params, c, new, feet0, feet1)
