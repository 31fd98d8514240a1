"""MJX and plain MuJoCo throughput on the equivalent biped, for comparison with our batch simulator.

``mujoco_steps_per_second`` times the C engine (float64) with ``mujoco.rollout`` over threads, the CPU
engine a user would pick: one model per world (so the ground stiffness varies across the batch) and the
PD posture hold as MuJoCo position servos, so the feedback runs in C with no Python per step.

``mjx_steps_per_second`` builds the same robot on a compliant plane (friction,
condim 3, elliptic cone: the model our walking runs), starts ``batch`` copies
standing with both feet on the ground, holds the posture with PD torques
computed in JAX every step (as a controller would), sweeps the ground
stiffness across the batch through ``geom_solref`` (as
benchmarks/throughput.py sweeps ``unit_stiffness``: k = linspace(3e4, 6e5),
c = 100 N*s/m) and times ``jax.jit(jax.vmap(scan of mjx.step))``. Precision
is whatever JAX is set to (float32 unless x64 is on), like our benchmarks.
"""
from __future__ import annotations

import time

import jax
import mujoco
import jax.numpy as jnp
import numpy as np
from mujoco import mjx
from mujoco import rollout

from afcjax.mjx import drop, mjcf
from afcjax.mjx import solref as sr
from afcjax.physics import terrain as terr
from afcjax.physics.params import uabot


def _standing(robot):
    q, qd = drop.drop_state(robot)
    q[1] -= drop.DROP_HEIGHT + 2e-4  # feet 0.2 mm into the ground
    return q, qd


def mjx_steps_per_second(batch: int, n_steps: int, dt: float = 1e-4, *, repeats: int = 1, vmap: bool = True) -> float:
    """Simulated steps per wall-clock second summed over the batch (batch * n_steps / s), compile excluded.

    batch: parallel worlds (vmapped); n_steps: steps per world in one
    ``lax.scan``; dt: time step (s). Grounds: k = linspace(3e4, 6e5) N/m
    across the batch, c = 100 N*s/m, friction 0.8. The best of ``repeats``
    timed runs is returned. ``vmap=False`` (batch 1 only) times one world
    without ``jax.vmap`` (k = 3e4 N/m), as a single simulation runs.
    """
    robot = uabot()
    terrain = terr.flat(48e4, 100.0)
    built = mjcf.build(robot, terrain, dt=dt, options=mjcf.ContactOptions(condim=3, cone="elliptic"))
    model = mjx.put_model(built.model)
    g = built.ground_geoms[0]
    k = np.linspace(3e4, 6e5, batch)
    refs, imps = sr.contact_params(k, np.full(batch, 100.0), built.invweight, dt)
    dtype = model.geom_solref.dtype
    solref = jnp.broadcast_to(model.geom_solref, (batch,) + model.geom_solref.shape).at[:, g].set(refs.astype(dtype))
    solimp = jnp.broadcast_to(model.geom_solimp, (batch,) + model.geom_solimp.shape).at[:, g].set(imps.astype(dtype))
    q0, qd0 = _standing(robot)
    qpos0, qvel0 = (jnp.asarray(x, dtype) for x in mjcf.to_mujoco(q0, qd0))

    def one(ref, imp):
        m = model.replace(geom_solref=ref, geom_solimp=imp)
        data = mjx.make_data(m).replace(qpos=qpos0, qvel=qvel0)

        def body(d, _):
            d = d.replace(ctrl=drop.hold_torque(qpos0, d.qpos, d.qvel).astype(dtype))
            return drop.mjx_step(m, d), None

        return jax.lax.scan(body, data, None, length=n_steps)[0].qpos

    if vmap:
        run, args = jax.jit(jax.vmap(one)), (solref, solimp)
    elif batch == 1:
        run, args = jax.jit(one), (solref[0], solimp[0])
    else:
        raise ValueError(f"vmap=False times one world; got batch={batch}")
    jax.block_until_ready(run(*args))  # compile
    best = np.inf
    for _ in range(max(1, repeats)):
        t0 = time.perf_counter()
        jax.block_until_ready(run(*args))
        best = min(best, time.perf_counter() - t0)
    return batch * n_steps / best


def _servo_model(built, robot, qpos0):
    """``built.model`` with the three motors turned into PD position servos holding the posture at qpos0
    (tau = HOLD_KP (target - length) - HOLD_KD velocity, ``drop.hold_torque`` in C); returns the targets."""
    m = built.model
    d = mujoco.MjData(m)
    d.qpos[:] = qpos0
    mujoco.mj_forward(m, d)
    m.actuator_gaintype[:] = mujoco.mjtGain.mjGAIN_FIXED
    m.actuator_biastype[:] = mujoco.mjtBias.mjBIAS_AFFINE
    m.actuator_gainprm[:, 0] = drop.HOLD_KP
    m.actuator_biasprm[:, :3] = [0.0, -drop.HOLD_KP, -drop.HOLD_KD]
    m.actuator_ctrlrange[:] = [[-1e3, 1e3]] * m.nu  # the targets (rad) must not be clipped to the torque range
    return m, d.actuator_length.copy()


def mujoco_steps_per_second(batch: int, n_steps: int, dt: float = 1e-4, *, threads: int = 1,
                            repeats: int = 1) -> float:
    """Plain MuJoCo (C, float64) steps per second summed over the batch, ``mujoco.rollout`` on ``threads``.

    The same standing start, grounds (k = linspace(3e4, 6e5) N/m, c = 100 N*s/m) and posture hold as
    ``mjx_steps_per_second``; the best of ``repeats`` timed rollouts of ``n_steps`` steps each.
    """
    robot = uabot()
    built = mjcf.build(robot, terr.flat(48e4, 100.0), dt=dt, options=mjcf.ContactOptions(condim=3, cone="elliptic"))
    q0, qd0 = _standing(robot)
    qpos0, qvel0 = mjcf.to_mujoco(q0, qd0)
    m, target = _servo_model(built, robot, qpos0)
    g = built.ground_geoms[0]
    refs, imps = sr.contact_params(np.linspace(3e4, 6e5, batch), np.full(batch, 100.0), built.invweight, dt)
    models = []
    for i in range(batch):  # one model per world, each with its own ground
        mi = m.__copy__()
        mi.geom_solref[g], mi.geom_solimp[g] = refs[i], imps[i]
        models.append(mi)
    d = mujoco.MjData(m)
    d.qpos[:], d.qvel[:] = qpos0, qvel0
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    x0 = np.zeros(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, d, x0, spec)
    x0 = np.tile(x0, (batch, 1))
    ctrl = np.tile(target, (batch, n_steps, 1))
    datas = [mujoco.MjData(m) for _ in range(threads)]
    best = np.inf
    for _ in range(max(1, repeats)):
        t0 = time.perf_counter()
        state, _ = rollout.rollout(models, datas, x0, ctrl, nstep=n_steps)
        best = min(best, time.perf_counter() - t0)
    final_qpos = state[:, -1, 1:1 + m.nq]
    if not np.all(np.isfinite(final_qpos)) or np.min(final_qpos[:, 1]) < 0.3:
        raise RuntimeError("the MuJoCo benchmark walk fell or diverged: the timing would not be of standing")
    return batch * n_steps / best
