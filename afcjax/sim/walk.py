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
"""
from __future__ import annotations

import math
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from afcjax._struct import pytree_dataclass
from afcjax.control import gait as gaitlib
from afcjax.control.policy import Command, FixedGait
from afcjax.physics import integrator
from afcjax.physics import kinematics as kin
from afcjax.physics import terrain as terr
from afcjax.physics.config import SimConfig
from afcjax.physics.params import GaitParams, RobotParams, hip_above_com
from afcjax.physics.terrain import Terrain
from afcjax.sim import status as st

TOUCHDOWN_MIN_PHASE = 0.5


@pytree_dataclass
class WalkParams:
    """Everything a walk depends on that may be swept: robot, terrain, gait, policy parameters."""

    robot: RobotParams
    terrain: Terrain
    gait: GaitParams
    policy: Any = ()

    def validate(self) -> "WalkParams":
        self.robot.validate()
        self.terrain.validate()
        self.gait.validate(self.robot)
        if hasattr(self.policy, "validate"):
            self.policy.validate()
        return self


class CycleRecord(NamedTuple):
    """One walking cycle (paper notation; x measured from the stance foot).

    t: touchdown time ending the cycle (s). u_i, v_i (m/s), x_i, y_i (m): CoM
    velocity, distance behind the stance foot and height at the cycle's start.
    u_f, v_f, x_f, y_f: CoM velocity, distance ahead of the stance foot and
    height at its end. step_length: distance between the cycle's two footholds
    L_S (m). x_fc, u_fd, lam: the command in force (commanded x_f, desired
    end velocity, identified dissipation ratio). no_root: 1 when the policy's
    model had no real solution for this cycle's command (the nearest feasible
    x_fc was taken; ``Command.no_root``). status: walk status after the
    cycle. In ``WalkResult.records`` every field is an array (max_cycles,),
    rows beyond ``WalkResult.cycles`` are zero.
    """

    t: Any
    u_i: Any
    v_i: Any
    x_i: Any
    y_i: Any
    u_f: Any
    v_f: Any
    x_f: Any
    y_f: Any
    step_length: Any
    x_fc: Any
    u_fd: Any
    lam: Any
    no_root: Any
    status: Any


class WalkCarry(NamedTuple):
    q: Any
    qd: Any
    step: Any
    phase: gaitlib.GaitPhase
    start: Any  # (4,) u_i, v_i, x_i, y_i of the current cycle
    cycle_t0: Any
    cycle: Any
    foot_step: Any  # (2,) index of the footstep each foot stands on
    status: Any
    command: Command
    policy_state: Any
    records: Any  # (max_cycles, 15) packed CycleRecord rows (``_pack_record``); written once per chunk
    unwritten: Any  # (UNWRITTEN_SLOTS, 15) finished rows not yet in ``records``
    unwritten_rows: Any  # (UNWRITTEN_SLOTS,) int32 their row indices (max_cycles: empty slot)
    n_unwritten: Any  # int32 filled slots
    max_penetration: Any
    actuator_work: Any  # J, accumulated over accepted steps
    redo: Any  # bool: this iteration redoes the step in which a touchdown was detected
    theta: Any  # event fraction of that step
    tau_event: Any  # (3,) torques before the event in that step (N*m)
    pending: CycleRecord  # scalars: record of the cycle that ended there (status set at the redo)


class WalkResult(NamedTuple):
    """Outcome of one walk (add a leading batch axis under vmap).

    status: final code (``afcjax.status``); cycles: completed cycles; time:
    simulated time at the end or at the fall (s); records: ``CycleRecord`` of
    (max_cycles,) arrays; q, qd: final state; max_penetration: deepest foot
    penetration over supported ground (m); trajectory: (t, q, qd) sampled every
    ``trajectory_every`` steps, or None; actuator_work: positive mechanical
    work of the three motors up to the end or the fall (J),
    sum over steps and joints of |tau_j omega_j| dt with omega_j the joint
    velocity at the end of the step (the one that moves the joint in the
    semi-implicit update), so braking counts as positive work too: the usual
    cost-of-transport numerator, COT = actuator_work / (m g distance);
    distance: CoM x travelled from the start to the end or the fall (m).
    """

    status: Any
    cycles: Any
    time: Any
    records: CycleRecord
    q: Any
    qd: Any
    max_penetration: Any
    trajectory: Any
    actuator_work: Any
    distance: Any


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


def _empty_records(shape, dtype) -> CycleRecord:
    zeros = jnp.zeros(shape, dtype)
    return CycleRecord(*([zeros] * (len(CycleRecord._fields) - 1) + [jnp.zeros(shape, jnp.int32)]))


# Finished cycle records wait in a few slots of the carry and are written into the (max_cycles, 15)
# buffer once per chunk: a scatter per step (under vmap the conditional write runs at every step)
# cost more than the physics step at batch 1 on the CPU. Status codes are small integers, exact in
# any float dtype. A chunk that fills every slot holds its remaining steps for the next chunk.
UNWRITTEN_SLOTS = 2


def _pack_record(record: CycleRecord, dtype):
    return jnp.stack([jnp.asarray(v, dtype) for v in record])


def _unpack_records(rows) -> CycleRecord:
    fields = [rows[:, i] for i in range(rows.shape[1])]
    return CycleRecord(*fields[:-1], fields[-1].astype(jnp.int32))


def _joint_velocities(qd):
    """Joint velocities (3,) [hip = theta_B - theta_A, knee A, knee B] (rad/s): ``ACTUATION.T @ qd``."""
    return jnp.stack([qd[4] - qd[2], qd[3], qd[5]])


def init_carry(params: WalkParams, policy, max_cycles: int) -> WalkCarry:
    """Carry of the scan at t = 0."""
    command, policy_state = policy.init(params)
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
        records=jnp.zeros((max_cycles, len(CycleRecord._fields)), q.dtype),
        unwritten=jnp.zeros((UNWRITTEN_SLOTS, len(CycleRecord._fields)), q.dtype),
        unwritten_rows=jnp.full(UNWRITTEN_SLOTS, max_cycles, jnp.int32),
        n_unwritten=jnp.int32(0),
        max_penetration=zero,
        actuator_work=zero,
        redo=jnp.bool_(False),
        theta=zero,
        tau_event=jnp.zeros(3, q.dtype),
        pending=_empty_records((), q.dtype),
    )


def _foot_coordinates(terrain: Terrain, feet, foot_step):
    if terrain.basis == "step":
        return foot_step.astype(feet.dtype)
    return feet[:, 0]


def _advance(params: WalkParams, policy, cfg: SimConfig, max_cycles: int, c: WalkCarry) -> WalkCarry:
    """One scan iteration (only meaningful while RUNNING): one controller evaluation, one physics step.

    Normally the step is accepted. If it detects a touchdown, the state stays
    put, the event is booked (record, policy update, leg swap) and the next
    iteration (``c.redo``) redoes the same step with the blended torque.
    """
    robot, terrain, gait = params.robot, params.terrain, params.gait
    dt = cfg.dt
    tau_now = gaitlib.joint_torques(robot, gait, c.phase, c.q, c.qd)
    tau = jnp.where(c.redo, c.theta * c.tau_event + (1.0 - c.theta) * tau_now, tau_now)
    feet0 = kin.foot_positions(robot, c.q)
    q1, qd1, info = integrator.step(robot, terrain, cfg, c.q, c.qd, tau, _foot_coordinates(terrain, feet0, c.foot_step))
    feet1 = kin.foot_positions(robot, q1)
    stance, swing = c.phase.stance, 1 - c.phase.stance
    y0, y1 = feet0[swing, 1], feet1[swing, 1]
    supported = ~terr.in_pothole(terrain, feet1[swing, 0])
    touchdown = (
        ~c.redo & (y0 > 0) & (y1 <= 0) & supported & (gaitlib.phase(robot, c.phase, q1) > TOUCHDOWN_MIN_PHASE)
    )

    # Event fraction of the step (linear interpolation of the swing foot's height).
    theta = jnp.clip(y0 / jnp.where(y0 - y1 > 0, y0 - y1, 1.0), 0.0, 1.0)

    def book_touchdown():
        """Event state, the finished cycle's record, the policy update and the swapped gait phase."""
        q_e = c.q + theta * (q1 - c.q)
        qd_e = c.qd + theta * (qd1 - c.qd)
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
        command, policy_state = policy.update(params, c.policy_state, record)
        new_phase = gaitlib.GaitPhase(
            stance=swing,
            stance_x=feet_e[swing, 0],
            swing_x0=feet_e[stance, 0],
            x_i=feet_e[swing, 0] - com_e[0],
            step_length=command.step_length,
            final_com_x=command.final_com_x,
        )
        start = jnp.stack([vcom_e[0], vcom_e[1], new_phase.x_i, com_e[1]])
        return command, policy_state, new_phase, start, t_e, record

    # Only a touchdown iteration pays for the bookkeeping (under vmap the cond is a select of both).
    command, policy_state, phase, start, cycle_t0, pending = jax.lax.cond(
        touchdown,
        book_touchdown,
        lambda: (c.command, c.policy_state, c.phase, c.start, c.cycle_t0, c.pending),
    )

    # Falls and completion of an accepted step, in priority order (the event
    # was booked by the detecting iteration: a redo is the touchdown step).
    _, vcom1 = _com_and_velocity(robot, q1, qd1)
    t1 = (c.step + 1) * dt
    finite = jnp.all(jnp.isfinite(q1)) & jnp.all(jnp.isfinite(qd1))
    conditions = [
        (~finite, st.NONFINITE),
        (jnp.minimum(feet1[0, 1], feet1[1, 1]) < -terrain.pothole_depth, st.FOOT_IN_POTHOLE),
        (q1[1] < gait.min_hip_height, st.HIP_COLLAPSE),
        ((vcom1[0] < 0) & ~c.redo, st.STALL),
        (t1 - c.cycle_t0 > gait.max_cycle_time, st.TIMEOUT),
        (c.redo & (c.command.status != 0), st.POLICY_FAILURE),
        (c.cycle >= max_cycles, st.COMPLETED),
    ]
    status = jnp.int32(st.RUNNING)
    for cond, code in reversed(conditions):
        status = jnp.where(cond, jnp.int32(code), status)
    status = jnp.where(touchdown, jnp.int32(st.RUNNING), status)
    fell = (status != st.RUNNING) & (status != st.COMPLETED)
    accept = ~touchdown & ~fell  # a fall freezes the last good state (a NaN never leaks into the carry)

    # the cycle that ended at this touchdown is complete even when the policy then fails
    write = c.redo & (c.status == st.RUNNING) & (~fell | (status == st.POLICY_FAILURE))
    fill = write & (jnp.arange(UNWRITTEN_SLOTS) == c.n_unwritten)
    done = _pack_record(c.pending._replace(status=status), c.unwritten.dtype)
    power = jnp.abs(tau * _joint_velocities(qd1))
    work = dt * (power[0] + power[1] + power[2])
    return WalkCarry(
        q=jnp.where(accept, q1, c.q),
        qd=jnp.where(accept, qd1, c.qd),
        step=c.step + (~touchdown).astype(jnp.int32),
        phase=phase,
        start=start,
        cycle_t0=cycle_t0,
        cycle=c.cycle + touchdown.astype(jnp.int32),
        foot_step=jnp.where(c.redo, c.foot_step.at[stance].set(c.cycle), c.foot_step),
        status=status,
        command=command,
        policy_state=policy_state,
        records=c.records,
        unwritten=jnp.where(fill[:, None], done[None, :], c.unwritten),
        unwritten_rows=jnp.where(fill, jnp.minimum(c.cycle - 1, max_cycles - 1), c.unwritten_rows),
        n_unwritten=c.n_unwritten + write.astype(jnp.int32),
        max_penetration=jnp.where(accept, jnp.maximum(c.max_penetration, jnp.maximum(info.penetration[0], info.penetration[1])), c.max_penetration),
        actuator_work=jnp.where(accept, c.actuator_work + work, c.actuator_work),
        redo=touchdown,
        theta=theta,
        tau_event=tau,
        pending=pending,
    )


def walk(
    params: WalkParams,
    policy: Any = FixedGait(),
    cfg: SimConfig = SimConfig(),
    *,
    max_cycles: int = 30,
    max_time: float = 20.0,
    trajectory_every: int = 0,
) -> WalkResult:
    """Simulate one walk of up to ``max_cycles`` cycles or ``max_time`` seconds.

    Pure and jittable (``policy``, ``cfg``, ``max_cycles``, ``max_time`` and
    ``trajectory_every`` are static). With ``trajectory_every = n > 0`` the
    result holds (t, q, qd) every n steps. A walk that reaches ``max_time``
    before ``max_cycles`` ends with status TIMEOUT.

    The scan runs in chunks of n (or 250) steps, each chunk n + 1 iterations
    (one spare for a touchdown's redo iteration); a chunk with two touchdowns
    hands its last step to the next chunk, one with more than
    ``UNWRITTEN_SLOTS`` its remaining steps (records are written per chunk).
    """
    chunk = trajectory_every if trajectory_every > 0 else 250
    n_chunks = max(1, math.ceil(max_time / cfg.dt / chunk))

    def run_chunk(carry: WalkCarry, target) -> WalkCarry:
        def body(c, _):
            slots_full = c.redo & (c.n_unwritten >= UNWRITTEN_SLOTS)
            active = (c.status == st.RUNNING) & (c.step < target) & ~slots_full
            new = _advance(params, policy, cfg, max_cycles, c)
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
        sample = (carry.step * cfg.dt, carry.q, carry.qd) if trajectory_every > 0 else None
        return carry, sample

    init = init_carry(params, policy, max_cycles)
    carry, samples = jax.lax.scan(frame, init, jnp.arange(n_chunks, dtype=jnp.int32))
    final_status = jnp.where(carry.status == st.RUNNING, jnp.int32(st.TIMEOUT), carry.status)
    com_x = lambda q: kin.com_position(params.robot, q)[0]
    return WalkResult(
        status=final_status,
        cycles=carry.cycle,
        time=carry.step * cfg.dt,
        records=_unpack_records(carry.records),
        q=carry.q,
        qd=carry.qd,
        max_penetration=carry.max_penetration,
        trajectory=samples,
        actuator_work=carry.actuator_work,
        distance=com_x(carry.q) - com_x(init.q),
    )
