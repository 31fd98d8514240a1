"""What a walk returns: one ``CycleRecord`` per walking cycle and the ``WalkResult``, and the record
buffer of the walking loop (finished rows wait in a few carry slots and are written once per scan chunk)."""
from __future__ import annotations

from typing import Any, NamedTuple

import jax.numpy as jnp
import numpy as np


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
    distance: CoM x travelled from the start to the end or the fall (m);
    command, policy_state: the controller's command and memory in force at the end (after a last
    touchdown: those for the next cycle), so a walk can be continued (``walk(..., start=)``).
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
    command: Any
    policy_state: Any


def trajectory_until_end(result: WalkResult):
    """(t (n,) s, q (n, 6), qd (n, 6)) of one walk's trajectory samples up to its end or fall, as NumPy
    arrays (the loop keeps sampling the final state until ``max_time``); ValueError without a trajectory."""
    if result.trajectory is None:
        raise ValueError("the walk was simulated without a trajectory (trajectory_every = 0)")
    t, q, qd = (np.asarray(a) for a in result.trajectory)
    alive = np.concatenate([[True], np.diff(t) > 0])  # after the end every sample repeats the final time and state
    return t[alive], q[alive], qd[alive]


def empty_records(shape, dtype) -> CycleRecord:
    zeros = jnp.zeros(shape, dtype)
    return CycleRecord(*([zeros] * (len(CycleRecord._fields) - 1) + [jnp.zeros(shape, jnp.int32)]))


# Finished cycle records wait in a few slots of the carry and are written into the (max_cycles, 15)
# buffer once per chunk: a scatter per step (under vmap the conditional write runs at every step)
# cost more than the physics step at batch 1 on the CPU. Status codes are small integers, exact in
# any float dtype. A chunk that fills every slot holds its remaining steps for the next chunk.
UNWRITTEN_SLOTS = 2


def pack_record(record: CycleRecord, dtype):
    return jnp.stack([jnp.asarray(v, dtype) for v in record])


def unpack_records(rows) -> CycleRecord:
    fields = [rows[:, i] for i in range(rows.shape[1])]
    return CycleRecord(*fields[:-1], fields[-1].astype(jnp.int32))
