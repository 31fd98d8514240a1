"""Walking replay: our walk's joint torques, replayed open loop in MuJoCo.

``record_walk`` runs the nominal gait controller step by step with our
integrator and keeps every step's torque. ``mujoco_replay`` starts MuJoCo (C engine, condim 3, elliptic cone,
impratio = c_t / c so sticking feet see our tangential damper) from the same
state and applies the same torque sequence as ``ctrl``. ``compare`` gives the
CoM and foot trajectory errors over time and the divergence time.
"""
from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from afcjax.control import gait as gaitlib
from afcjax.control.policy import FixedGait
from afcjax.mjx import mjcf
from afcjax.physics import integrator
from afcjax.physics import kinematics as kin
from afcjax.physics.config import SimConfig
from afcjax.sim.types import WalkParams
from afcjax.sim.initial import initial_state

DIVERGENCE = 0.01  # m, CoM distance defining divergence


class Recording(NamedTuple):
    """q, qd (T+1, 6) from t = 0; tau (T, 3) N*m applied in step i; cycle (T+1,) completed cycles."""

    q: np.ndarray
    qd: np.ndarray
    tau: np.ndarray
    cycle: np.ndarray


def _phase_at(robot, command, q, stance):
    """Gait phase of a cycle starting at ``q`` with ``stance`` leg on the ground (as ``walk.init_carry``)."""
    feet = kin.foot_positions(robot, q)
    com = kin.com_position(robot, q)
    return gaitlib.GaitPhase(
        stance=stance,
        stance_x=feet[stance, 0],
        swing_x0=feet[1 - stance, 0],
        x_i=feet[stance, 0] - com[0],
        step_length=command.step_length,
        final_com_x=command.final_com_x,
    )


def record_walk(params: WalkParams, n_steps: int, cfg: SimConfig | None = None) -> Recording:
    """Our walk (nominal gait) for ``n_steps`` steps, keeping every step's torques (float64 expected on).

    A small loop of its own: ``gait.joint_torques`` with a ``GaitPhase`` built
    like ``walk.init_carry``; at a touchdown (swing foot crossing y = 0 after
    phase 0.5) the legs swap from the end-of-step state. Unlike ``walk`` it
    does not interpolate the event inside the step: any torque sequence will
    do for an open-loop replay, as long as both engines get the same one.
    One compiled loop serves every ``params`` of one structure (grounds of one size).
    """
    cfg = mjcf.matching_config() if cfg is None else cfg
    command = FixedGait().init(params)[0]
    q0, qd0 = initial_state(params, command)
    q, qd, tau, cycle = _record(params, command, q0, qd0, n_steps, cfg)
    if np.min(np.asarray(q)[:, 1]) < float(params.gait.min_hip_height):
        raise RuntimeError("the recorded walk fell (hip below gait.min_hip_height); pick another gait or ground")
    cat = lambda x0, xs: np.concatenate([np.asarray(x0)[None], np.asarray(xs)])
    return Recording(cat(q0, q), cat(qd0, qd), np.asarray(tau), cat(0, cycle))


@functools.partial(jax.jit, static_argnames=("n_steps", "cfg"))
def _record(params: WalkParams, command, q0, qd0, n_steps: int, cfg: SimConfig):
    """``record_walk``'s loop: (q, qd, tau, completed cycles) after each of ``n_steps`` steps."""
    robot, gait, terrain = params.robot, params.gait, params.terrain

    def body(carry, _):
        q, qd, phase, cycle = carry
        tau = gaitlib.joint_torques(robot, gait, phase, q, qd)
        feet0 = kin.foot_positions(robot, q)
        q1, qd1, _ = integrator.step(integrator.Model(robot, terrain, cfg), integrator.State.of(q, qd),
                                      integrator.Control(tau, feet0[:, 0]))
        feet1 = kin.foot_positions(robot, q1)
        swing = 1 - phase.stance
        touchdown = (feet0[swing, 1] > 0) & (feet1[swing, 1] <= 0) & (gaitlib.phase(robot, phase, q1) > 0.5)
        new = _phase_at(robot, command, q1, swing)
        phase = jax.tree.map(lambda a, b: jnp.where(touchdown, a, b), new, phase)
        cycle = cycle + touchdown.astype(jnp.int32)
        return (q1, qd1, phase, cycle), (q1, qd1, tau, cycle)

    init = (q0, qd0, _phase_at(robot, command, q0, jnp.int32(kin.LEG_A)), jnp.int32(0))
    return jax.lax.scan(body, init, None, length=n_steps)[1]


def mujoco_replay(params: WalkParams, rec: Recording, dt: float = 1e-4):
    """(q, qd) (T+1, 6) of MuJoCo driven open loop by ``rec.tau`` from ``rec``'s initial state."""
    built = mjcf.build(params.robot, params.terrain, dt=dt, options=mjcf.ContactOptions(condim=3, cone="elliptic"))
    m = built.model
    d = mujoco.MjData(m)
    d.qpos[:], d.qvel[:] = mjcf.to_mujoco(rec.q[0], rec.qd[0])
    qs, qds = [rec.q[0]], [rec.qd[0]]
    for tau in rec.tau:
        d.ctrl[:] = tau
        mujoco.mj_step(m, d)
        q, qd = mjcf.from_mujoco(d.qpos, d.qvel)
        qs.append(q)
        qds.append(qd)
    return np.array(qs), np.array(qds)


def compare(robot, rec: Recording, q_mj, dt: float = 1e-4) -> dict:
    """CoM error (T+1,) m, foot error (T+1,) m (worse foot), divergence time (s, inf if none), time (T+1,) s."""
    com = jax.vmap(lambda q: kin.com_position(robot, q))
    feet = jax.vmap(lambda q: kin.foot_positions(robot, q))
    q_ours, q_mj = jnp.asarray(rec.q), jnp.asarray(q_mj)
    com_err = np.linalg.norm(np.asarray(com(q_ours) - com(q_mj)), axis=-1)
    foot_err = np.linalg.norm(np.asarray(feet(q_ours) - feet(q_mj)), axis=-1).max(axis=-1)
    t = np.arange(len(com_err)) * dt
    over = com_err > DIVERGENCE
    t_div = float(t[np.argmax(over)]) if over.any() else float("inf")
    return {"time": t, "com_error": com_err, "foot_error": foot_err, "divergence_time": t_div}
