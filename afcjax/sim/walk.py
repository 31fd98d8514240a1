"""The walking loop: a fixed-length ``lax.scan`` over integration steps.

One function simulates ONE walk (``walk``); batches are a ``vmap`` outside
(``afcjax.sim.batch``). Events are handled inside the scan with fixed shapes:

- touchdown: the swing foot crosses the ground surface (y = 0 over supported
  ground) after mid-swing (phase > 0.5). The crossing is located inside the
  step on the C^1 cubic Hermite dense output of the trajectory
  (``afcjax.sim.events``): fraction theta of the step, event state (q_e, qd_e)
  and time t_e. The walk restarts there: the cycle record is taken at the
  event state, the legs swap, and the following steps run from (q_e, qd_e) on
  a grid that starts at t_e, with the new cycle's controller. So the
  controller switches exactly at the event, and a touchdown that moves across
  a step boundary moves the walk C^1 (not only continuously): whole walks are
  differentiable in every parameter with the smooth contact model
  (docs/model.md section 8). The event iteration advances by theta dt.
- falls: status codes (``afcjax.status``); the state freezes at the first
  non-RUNNING code.

One scan iteration (``_advance``): ``_control`` (gait torques), ``_physics``
(one ``integrator.step``), ``_touchdown`` (detection), ``_book_touchdown``
(event location, record, policy update, leg swap), ``_status`` (falls and
completion in priority order), ``_book`` (the next carry). The static run
settings are one ``RunConfig``.
"""
from __future__ import annotations

import math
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
from afcjax.sim.records import (UNWRITTEN_SLOTS, CycleRecord, WalkResult, empty_records, pack_record,
                                unpack_records)
from afcjax.sim.reporting import report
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
    """What a touchdown changes (``_book_touchdown``); without one, the step's end and the carry's values."""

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


def _time(run: RunConfig, c: WalkCarry):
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


def _book_touchdown(params: WalkParams, run: RunConfig, c: WalkCarry, new: integrator.State) -> Touchdown:
    """Event state, the finished cycle's record, the policy update and the swapped gait phase."""
    robot = params.robot
    stance, swing = c.phase.stance, 1 - c.phase.stance
    theta, q_e, qd_e, accel_e = _event_state(params, run, c, new)
    com_e, vcom_e = _com_and_velocity(robot, q_e, qd_e)
    feet_e = kin.foot_positions(robot, q_e)
    record = CycleRecord(
        t=_time(run, c) + theta * run.sim.dt,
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


def _no_touchdown(run: RunConfig, c: WalkCarry, new: integrator.State) -> Touchdown:
    """The ``Touchdown`` of an ordinary step: its end state, the carry's cycle values."""
    return Touchdown(new.q, new.qd, (new.qd - c.qd) / run.sim.dt, jnp.ones((), c.q.dtype), c.command,
                     c.policy_state, c.phase, c.start, empty_records((), c.q.dtype))


def _status(params: WalkParams, run: RunConfig, c: WalkCarry, event: Touchdown, touchdown):
    """Status of the state this iteration accepts (the event state on a touchdown): falls and completion
    in priority order; a touchdown is not checked for a stall (its next step is)."""
    gait, robot = params.gait, params.robot
    q, qd = event.q, event.qd
    _, vcom = _com_and_velocity(robot, q, qd)
    feet = kin.foot_positions(robot, q)
    t = _time(run, c) + event.fraction * run.sim.dt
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


def _book(run: RunConfig, c: WalkCarry, new: integrator.State, tau, touchdown, event: Touchdown,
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


def _advance(params: WalkParams, run: RunConfig, c: WalkCarry) -> WalkCarry:
    """One scan iteration (only meaningful while RUNNING): one controller evaluation, one physics step.

    Normally the step is accepted. If the swing foot lands in it, the walk
    advances only to the event inside the step, where the event is booked
    (record, policy update, leg swap); the next iteration starts from there.
    """
    tau = _control(params, c)
    feet0 = kin.foot_positions(params.robot, c.q)
    new = _physics(params, run, c, tau, feet0)
    feet1 = kin.foot_positions(params.robot, new.q)
    touchdown = _touchdown(params, c, new, feet0, feet1)
    # Only a touchdown iteration pays for the bookkeeping (under vmap the cond is a select of both).
    event = jax.lax.cond(touchdown, lambda: _book_touchdown(params, run, c, new),
                         lambda: _no_touchdown(run, c, new))
    status = _status(params, run, c, event, touchdown)
    return _book(run, c, new, tau, touchdown, event, status)


def walk(params: WalkParams, run: RunConfig = RunConfig(), start=None) -> WalkResult:
    """Simulate one walk of up to ``run.max_cycles`` cycles or ``run.max_time`` seconds.

    Pure and jittable (``run`` is static). With ``run.trajectory_every = n > 0``
    the result holds (t, q, qd) every n steps. A walk that reaches
    ``max_time`` before ``max_cycles`` ends with status TIMEOUT. ``start`` = (q, qd) or (q, qd, command,
    policy_state): a touchdown state with leg A in stance to start from instead of ``initial_state``, and
    optionally the controller's command and memory (``afcjax.tune.floquet``; else ``run.policy.init``).

    The scan runs in chunks of n (or 250) full steps, each chunk n + 1
    iterations (one spare for a touchdown's partial step); a chunk with two
    touchdowns hands its last step to the next chunk, and one whose record
    slots (``UNWRITTEN_SLOTS``) are full holds its next touchdown and the
    remaining steps for the next chunk (records are written per chunk).
    """
    max_cycles, dt = run.max_cycles, run.sim.dt
    chunk = run.trajectory_every if run.trajectory_every > 0 else 250
    n_chunks = max(1, math.ceil(run.max_time / dt / chunk))

    def run_chunk(carry: WalkCarry, target) -> WalkCarry:
        def body(c, _):
            new = jax.checkpoint(_advance, static_argnums=(1,))(params, run, c)  # reverse mode keeps only carries
            blocked = (new.cycle > c.cycle) & (c.n_unwritten >= UNWRITTEN_SLOTS)
            active = (c.status == st.RUNNING) & (c.step < target) & ~blocked
            # _advance leaves the record buffer alone: no per-step select of it.
            held = jax.tree.map(lambda a, b: jnp.where(active, a, b), new._replace(records=()), c._replace(records=()))
            return held._replace(records=c.records), None

        c = jax.lax.scan(body, carry, None, length=chunk + 1)[0]
        return c._replace(
            records=c.records.at[c.unwritten_rows].set(c.unwritten, mode="drop"),
            unwritten_rows=jnp.full(UNWRITTEN_SLOTS, max_cycles, jnp.int32),
            n_unwritten=jnp.int32(0),
        )

    def frame(carry: WalkCarry, index):
        target = (index + 1) * chunk
        carry = jax.lax.cond(carry.status == st.RUNNING, jax.checkpoint(run_chunk), lambda c, _: c, carry, target)
        sample = (_time(run, carry), carry.q, carry.qd) if run.trajectory_every > 0 else None
        if run.report_progress:
            jax.debug.callback(report, index + 1, n_chunks)
        return carry, sample

    init = init_carry(params, run, start)
    carry, samples = jax.lax.scan(frame, init, jnp.arange(n_chunks, dtype=jnp.int32))
    final_status = jnp.where(carry.status == st.RUNNING, jnp.int32(st.TIMEOUT), carry.status)
    com_x = lambda q: kin.com_position(params.robot, q)[0]
    return WalkResult(
        status=final_status,
        cycles=carry.cycle,
        time=_time(run, carry),
        records=unpack_records(carry.records),
        q=carry.q,
        qd=carry.qd,
        max_penetration=carry.max_penetration,
        trajectory=samples,
        actuator_work=carry.actuator_work,
        distance=com_x(carry.q) - com_x(init.q),
        command=carry.command,
        policy_state=carry.policy_state,
    )
