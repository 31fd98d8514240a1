"""The walking loop: a fixed-length ``lax.scan`` over integration steps.

One function simulates ONE walk (``walk``); batches are a ``vmap`` outside
(``afcjax.sim.batch``). Events are handled inside the scan with fixed shapes:

- touchdown: the swing foot crosses the ground surface (y = 0 over supported
  ground) after mid-swing (phase > 0.5). The crossing time is interpolated
  linearly inside the step (fraction theta in [0, 1]), the cycle record is
  taken from the interpolated state, the legs swap, and the event step is
  redone with the torque theta tau_old + (1 - theta) tau_new, so the
  controller switches at the event time. This makes the outcome continuous
  when an event moves across a step boundary, so event times, and whole
  walks, are differentiable. The redo is the next scan iteration (the
  detecting iteration does not advance the state), so every iteration costs
  one controller evaluation and one physics step, and the rare event costs
  one extra iteration instead of a second solve at every step under ``vmap``.
- falls: status codes (``afcjax.status``); the state freezes at the first
  non-RUNNING code.

One scan iteration (``_advance``) is a chain of named stages: ``_control``
(gait torques), ``_physics`` (one ``afcjax.physics.integrator.step``),
``_touchdown`` (event detection and fraction), ``_book_touchdown`` (record,
policy update, leg swap; only on a touchdown), ``_status`` (falls and
completion in priority order) and ``_book`` (the next carry: accepted state,
records, work). The static run settings are one ``RunConfig``.
"""
from __future__ import annotations

import contextlib
import math
from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp

from afcjax.control import gait as gaitlib
from afcjax.control.policy import Command
from afcjax.physics import integrator
from afcjax.physics import kinematics as kin
from afcjax.physics import terrain as terr
from afcjax.physics.params import hip_above_com
from afcjax.physics.terrain import Terrain
from afcjax.sim import status as st
from afcjax.sim.records import (UNWRITTEN_SLOTS, CycleRecord, WalkResult, empty_records, pack_record,
                                unpack_records)
from afcjax.sim.types import RunConfig, WalkParams

TOUCHDOWN_MIN_PHASE = 0.5
Array = jax.Array
_LISTENERS: list[Callable[[int, int], None]] = []


@contextlib.contextmanager
def reporting(listener: Callable[[int, int], None]):
    """Within the block, walks run with ``RunConfig.report_progress`` call ``listener(chunks_done, n_chunks)``
    on the host after each chunk of steps (once per chunk for a whole vmapped batch)."""
    _LISTENERS.append(listener)
    try:
        yield
    finally:
        _LISTENERS.remove(listener)


def _report(done, total) -> None:
    for listener in list(_LISTENERS):
        listener(int(done), int(total))


class WalkCarry(NamedTuple):
    """The scan carry of one walk (every field for one instance; scalars unless a shape is given)."""

    q: Array  # (6,) generalized coordinates
    qd: Array  # (6,) generalized velocities
    step: Array  # int32 accepted steps so far (time = step * dt)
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
    redo: Array  # bool: this iteration redoes the step in which a touchdown was detected
    theta: Array  # event fraction of that step
    tau_event: Array  # (3,) torques before the event in that step (N*m)
    pending: CycleRecord  # scalars: record of the cycle that ended there (status set at the redo)


class Touchdown(NamedTuple):
    """What a touchdown changes (``_book_touchdown``; the carry's values when there is none)."""

    command: Command
    policy_state: Any
    phase: gaitlib.GaitPhase
    start: Array
    cycle_t0: Array
    pending: CycleRecord


def _com_and_velocity(robot, q, qd):
    return jax.jvp(lambda qq: kin.com_position(robot, qq), (q,), (qd,))


def initial_state(params: WalkParams, command: Command):
    """Touchdown configuration for cycle 0: leg A's foot at x = 0 (stance), leg B's at -L_S.

    The CoM is x_i = L_S - x_fc behind the stance foot at ``gait.com_height``;
    the hip moves forward at ``gait.initial_speed`` with both feet at rest.
    Returns (q, qd).
    """
    robot, gait = params.robot, params.gait
    x_i = command.step_length - command.final_com_x
    target = jnp.stack([-x_i, jnp.asarray(gait.com_height)])
    front = jnp.zeros(2)
    rear = jnp.stack([-command.step_length, jnp.zeros_like(command.step_length)])
    hip = target + jnp.stack([jnp.zeros_like(x_i), hip_above_com(robot)])

    def config(hip):
        ta, pa = kin.leg_inverse_kinematics(robot, front - hip)
        tb, pb = kin.leg_inverse_kinematics(robot, rear - hip)
        return jnp.stack([hip[0], hip[1], ta, pa, tb, pb])

    for _ in range(8):  # fixed-point on the hip so the CoM lands on target
        hip = hip + target - kin.com_position(robot, config(hip))
    q = config(hip)
    hip_velocity = jnp.stack([jnp.asarray(gait.initial_speed), jnp.zeros_like(x_i)])
    jac = jax.jacfwd(lambda qq: kin.foot_positions(robot, qq))(q)  # (2, 2, 6)
    rates_a = jnp.linalg.solve(jac[0][:, 2:4], -hip_velocity)
    rates_b = jnp.linalg.solve(jac[1][:, 4:6], -hip_velocity)
    qd = jnp.concatenate([hip_velocity, rates_a, rates_b])
    return q, qd


def _joint_velocities(qd):
    """Joint velocities (3,) [hip = theta_B - theta_A, knee A, knee B] (rad/s): ``ACTUATION.T @ qd``."""
    return jnp.stack([qd[4] - qd[2], qd[3], qd[5]])


def init_carry(params: WalkParams, run: RunConfig) -> WalkCarry:
    """Carry of the scan at t = 0."""
    command, policy_state = run.policy.init(params)
    q, qd = initial_state(params, command)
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
        step=jnp.int32(0),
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
        redo=jnp.bool_(False),
        theta=zero,
        tau_event=jnp.zeros(3, q.dtype),
        pending=empty_records((), q.dtype),
    )


def _foot_coordinates(terrain: Terrain, feet, foot_step):
    if terrain.basis == "step":
        return foot_step.astype(feet.dtype)
    return feet[:, 0]


# ------------------------------------------------------------------------------------ loop stages


def _control(params: WalkParams, c: WalkCarry):
    """Gait torques (3,) for this step; a redo blends theta tau_event + (1 - theta) tau_now."""
    tau_now = gaitlib.joint_torques(params.robot, params.gait, c.phase, c.q, c.qd)
    return jnp.where(c.redo, c.theta * c.tau_event + (1.0 - c.theta) * tau_now, tau_now)


def _physics(params: WalkParams, run: RunConfig, c: WalkCarry, tau, feet0) -> integrator.State:
    """One integration step from the carry's state (feet0 (2, 2): the feet at its start)."""
    model = integrator.Model(params.robot, params.terrain, run.sim)
    control = integrator.Control(tau, _foot_coordinates(params.terrain, feet0, c.foot_step))
    return integrator.step(model, integrator.State.of(c.q, c.qd), control)


def _touchdown(params: WalkParams, c: WalkCarry, new: integrator.State, feet0, feet1):
    """(touchdown, theta): the swing foot crossed supported ground after mid-swing in this step (never in
    a redo), and the event fraction of the step by linear interpolation of its height."""
    swing = 1 - c.phase.stance
    y0, y1 = feet0[swing, 1], feet1[swing, 1]
    supported = ~terr.in_pothole(params.terrain, feet1[swing, 0])
    touchdown = (
        ~c.redo & (y0 > 0) & (y1 <= 0) & supported
        & (gaitlib.phase(params.robot, c.phase, new.q) > TOUCHDOWN_MIN_PHASE)
    )
    theta = jnp.clip(y0 / jnp.where(y0 - y1 > 0, y0 - y1, 1.0), 0.0, 1.0)
    return touchdown, theta


def _book_touchdown(params: WalkParams, run: RunConfig, c: WalkCarry, new: integrator.State, theta) -> Touchdown:
    """Event state, the finished cycle's record, the policy update and the swapped gait phase."""
    robot, dt = params.robot, run.sim.dt
    stance, swing = c.phase.stance, 1 - c.phase.stance
    q_e = c.q + theta * (new.q - c.q)
    qd_e = c.qd + theta * (new.qd - c.qd)
    com_e, vcom_e = _com_and_velocity(robot, q_e, qd_e)
    feet_e = kin.foot_positions(robot, q_e)
    t_e = (c.step + theta) * dt
    record = CycleRecord(
        t=t_e,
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
    return Touchdown(command, policy_state, new_phase, start, t_e, record)


def _status(params: WalkParams, run: RunConfig, c: WalkCarry, new: integrator.State, feet1, touchdown):
    """Status after an accepted step: falls and completion in priority order (the event was booked by
    the detecting iteration: a redo is the touchdown step); RUNNING while a touchdown is detected."""
    gait = params.gait
    _, vcom1 = _com_and_velocity(params.robot, new.q, new.qd)
    t1 = (c.step + 1) * run.sim.dt
    finite = jnp.all(jnp.isfinite(new.q)) & jnp.all(jnp.isfinite(new.qd))
    conditions = [
        (~finite, st.NONFINITE),
        (jnp.minimum(feet1[0, 1], feet1[1, 1]) < -params.terrain.pothole_depth, st.FOOT_IN_POTHOLE),
        (new.q[1] < gait.min_hip_height, st.HIP_COLLAPSE),
        ((vcom1[0] < 0) & ~c.redo, st.STALL),
        (t1 - c.cycle_t0 > gait.max_cycle_time, st.TIMEOUT),
        (c.redo & (c.command.status != 0), st.POLICY_FAILURE),
        (c.cycle >= run.max_cycles, st.COMPLETED),
    ]
    status = jnp.int32(st.RUNNING)
    for cond, code in reversed(conditions):
        status = jnp.where(cond, jnp.int32(code), status)
    return jnp.where(touchdown, jnp.int32(st.RUNNING), status)


def _book(run: RunConfig, c: WalkCarry, new: integrator.State, tau, touchdown, theta, event: Touchdown,
          status) -> WalkCarry:
    """The next carry: the step accepted unless a touchdown was detected or the walk fell (a fall freezes
    the last good state, so a NaN never leaks into the carry); the finished cycle's row into a slot; work."""
    max_cycles = run.max_cycles
    stance = c.phase.stance
    fell = (status != st.RUNNING) & (status != st.COMPLETED)
    accept = ~touchdown & ~fell
    # the cycle that ended at this touchdown is complete even when the policy then fails
    write = c.redo & (c.status == st.RUNNING) & (~fell | (status == st.POLICY_FAILURE))
    fill = write & (jnp.arange(UNWRITTEN_SLOTS) == c.n_unwritten)
    done = pack_record(c.pending._replace(status=status), c.unwritten.dtype)
    power = jnp.abs(tau * _joint_velocities(new.qd))
    work = run.sim.dt * (power[0] + power[1] + power[2])
    deepest = jnp.maximum(c.max_penetration, jnp.maximum(new.info.penetration[0], new.info.penetration[1]))
    return WalkCarry(
        q=jnp.where(accept, new.q, c.q),
        qd=jnp.where(accept, new.qd, c.qd),
        step=c.step + (~touchdown).astype(jnp.int32),
        phase=event.phase,
        start=event.start,
        cycle_t0=event.cycle_t0,
        cycle=c.cycle + touchdown.astype(jnp.int32),
        foot_step=jnp.where(c.redo, c.foot_step.at[stance].set(c.cycle), c.foot_step),
        status=status,
        command=event.command,
        policy_state=event.policy_state,
        records=c.records,
        unwritten=jnp.where(fill[:, None], done[None, :], c.unwritten),
        unwritten_rows=jnp.where(fill, jnp.minimum(c.cycle - 1, max_cycles - 1), c.unwritten_rows),
        n_unwritten=c.n_unwritten + write.astype(jnp.int32),
        max_penetration=jnp.where(accept, deepest, c.max_penetration),
        actuator_work=jnp.where(accept, c.actuator_work + work, c.actuator_work),
        redo=touchdown,
        theta=theta,
        tau_event=tau,
        pending=event.pending,
    )


def _advance(params: WalkParams, run: RunConfig, c: WalkCarry) -> WalkCarry:
    """One scan iteration (only meaningful while RUNNING): one controller evaluation, one physics step.

    Normally the step is accepted. If it detects a touchdown, the state stays
    put, the event is booked (record, policy update, leg swap) and the next
    iteration (``c.redo``) redoes the same step with the blended torque.
    """
    tau = _control(params, c)
    feet0 = kin.foot_positions(params.robot, c.q)
    new = _physics(params, run, c, tau, feet0)
    feet1 = kin.foot_positions(params.robot, new.q)
    touchdown, theta = _touchdown(params, c, new, feet0, feet1)
    # Only a touchdown iteration pays for the bookkeeping (under vmap the cond is a select of both).
    event = jax.lax.cond(
        touchdown,
        lambda: _book_touchdown(params, run, c, new, theta),
        lambda: Touchdown(c.command, c.policy_state, c.phase, c.start, c.cycle_t0, c.pending),
    )
    status = _status(params, run, c, new, feet1, touchdown)
    return _book(run, c, new, tau, touchdown, theta, event, status)


def walk(params: WalkParams, run: RunConfig = RunConfig()) -> WalkResult:
    """Simulate one walk of up to ``run.max_cycles`` cycles or ``run.max_time`` seconds.

    Pure and jittable (``run`` is static). With ``run.trajectory_every = n > 0``
    the result holds (t, q, qd) every n steps. A walk that reaches
    ``max_time`` before ``max_cycles`` ends with status TIMEOUT.

    The scan runs in chunks of n (or 250) steps, each chunk n + 1 iterations
    (one spare for a touchdown's redo iteration); a chunk with two touchdowns
    hands its last step to the next chunk, one with more than
    ``UNWRITTEN_SLOTS`` its remaining steps (records are written per chunk).
    """
    max_cycles, dt = run.max_cycles, run.sim.dt
    chunk = run.trajectory_every if run.trajectory_every > 0 else 250
    n_chunks = max(1, math.ceil(run.max_time / dt / chunk))

    def run_chunk(carry: WalkCarry, target) -> WalkCarry:
        def body(c, _):
            slots_full = c.redo & (c.n_unwritten >= UNWRITTEN_SLOTS)
            active = (c.status == st.RUNNING) & (c.step < target) & ~slots_full
            new = _advance(params, run, c)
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
        sample = (carry.step * dt, carry.q, carry.qd) if run.trajectory_every > 0 else None
        if run.report_progress:
            jax.debug.callback(_report, index + 1, n_chunks)
        return carry, sample

    init = init_carry(params, run)
    carry, samples = jax.lax.scan(frame, init, jnp.arange(n_chunks, dtype=jnp.int32))
    final_status = jnp.where(carry.status == st.RUNNING, jnp.int32(st.TIMEOUT), carry.status)
    com_x = lambda q: kin.com_position(params.robot, q)[0]
    return WalkResult(
        status=final_status,
        cycles=carry.cycle,
        time=carry.step * dt,
        records=unpack_records(carry.records),
        q=carry.q,
        qd=carry.qd,
        max_penetration=carry.max_penetration,
        trajectory=samples,
        actuator_work=carry.actuator_work,
        distance=com_x(carry.q) - com_x(init.q),
    )
