"""Passive drop tests on a sweep of grounds: ours (vmapped) against MJX (vmapped solref).

The robot starts in the walking touchdown posture (both feet level, from
``afcjax.sim.initial.initial_state``) with its feet ``DROP_HEIGHT`` above the ground
and at rest, and falls onto a frictionless ground (condim 1). The posture is
held by PD torques on the actuated coordinates B^T q = [theta_B - theta_A,
psi_A, psi_B] (gains ``HOLD_KP`` N*m/rad, ``HOLD_KD`` N*m*s/rad), evaluated
from the start-of-step state identically on both sides. Each side returns, per
ground, the time series of total normal force (N, MuJoCo: qfrc_constraint on
the vertical slide), foot penetrations (m) and CoM height and vertical
velocity (m, m/s).
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from afcjax.control.policy import FixedGait
from afcjax.mjx import mjcf
from afcjax.mjx import solref as sr
from afcjax.physics import dynamics as dyn
from afcjax.physics import integrator
from afcjax.physics import kinematics as kin
from afcjax.physics import terrain as terr
from afcjax.physics.config import SimConfig
from afcjax.physics.params import GaitParams, RobotParams
from afcjax.sim.types import WalkParams
from afcjax.sim.initial import initial_state

DROP_HEIGHT = 0.01  # m, feet above the ground at release
HOLD_KP, HOLD_KD = 300.0, 6.0
# Tables 3 and 4 of the paper.
TABLE_STIFFNESS = (3e4, 6e4, 12e4, 24e4, 48e4)  # N/m
TABLE_DAMPING = (0.02e4, 0.08e4, 0.32e4, 1.28e4, 5.12e4)  # N*s/m


class Series(NamedTuple):
    """Time series (G, T) per ground G and step T: total normal force (N),
    penetration (G, T, 2) (m), CoM height (m), CoM vertical velocity (m/s)."""

    force: np.ndarray
    penetration: np.ndarray
    com_y: np.ndarray
    com_vy: np.ndarray


def table_grounds():
    """(k, c) arrays (25,) of every pair of Tables 3 x 4."""
    k, c = np.meshgrid(TABLE_STIFFNESS, TABLE_DAMPING, indexing="ij")
    return k.ravel(), c.ravel()


def drop_state(robot: RobotParams):
    """Release state (q (6,), qd (6,)): touchdown posture, feet DROP_HEIGHT up, at rest."""
    params = WalkParams(robot, terr.flat(1e5, 1e3), GaitParams())
    q, _ = initial_state(params, FixedGait().init(params)[0])
    q = np.array(q, np.float64)
    q[1] += DROP_HEIGHT - float(np.min(np.asarray(kin.foot_positions(robot, jnp.asarray(q)))[:, 1]))
    return q, np.zeros(6)


def hold_torque(q_ref, q, qd):
    """PD torques (3,) holding the actuated coordinates B^T q at B^T q_ref (N*m)."""
    bt = dyn.ACTUATION.T.astype(q.dtype)
    return HOLD_KP * (bt @ (q_ref - q)) - HOLD_KD * (bt @ qd)


def _com_y(robot, q, qd):
    pos, vel = jax.jvp(lambda qq: kin.com_position(robot, qq), (q,), (qd,))
    return pos[1], vel[1]


def ours(robot: RobotParams, k, c, n_steps: int, dt: float = 1e-4, onset: str = "step_start") -> Series:
    """Our simulator, vmapped over grounds (k (G,), c (G,)); float64 expected on.

    ``onset``: ``SimConfig.contact_onset``; ``step_start`` (the default here) is MuJoCo's rule, which the
    cross-check compares against; ``crossing`` is the walking default.
    """
    q0, qd0 = (jnp.asarray(x) for x in drop_state(robot))
    cfg = SimConfig(dt=dt, contact_onset=onset)

    base = terr.flat(1e5, 1e3, friction=0.0, tangential_damping=0.0)

    def one(k1, c1):
        ground = base.replace(unit_stiffness=k1[None], unit_damping=c1[None])

        def body(state, _):
            q, qd = state
            tau = hold_torque(q0, q, qd)
            feet = kin.foot_positions(robot, q)
            q1, qd1, info = integrator.step(integrator.Model(robot, ground, cfg), integrator.State.of(q, qd),
                                             integrator.Control(tau, feet[:, 0]))
            y, vy = _com_y(robot, q1, qd1)
            pen = -kin.foot_positions(robot, q1)[:, 1]
            return (q1, qd1), (info.force[0] + info.force[2], pen, y, vy)

        return jax.lax.scan(body, (q0, qd0), None, length=n_steps)[1]

    out = jax.jit(jax.vmap(one))(jnp.asarray(k), jnp.asarray(c))
    return Series(*(np.asarray(x) for x in out))


def mjx_drop(robot: RobotParams, k, c, n_steps: int, dt: float = 1e-4, form: str = "implicit") -> Series:
    """MJX, vmapped over grounds by batching geom_solref / geom_solimp of one mjx.Model."""
    built = mjcf.build(robot, dt=dt, options=mjcf.ContactOptions(condim=1, cone="pyramidal", form=form))
    model = mjx.put_model(built.model)
    g = built.ground_geoms[0]
    refs, imps = sr.contact_params(np.asarray(k), np.asarray(c), built.invweight, dt, form)
    solref = jnp.broadcast_to(model.geom_solref, (len(refs),) + model.geom_solref.shape).at[:, g].set(refs)
    solimp = jnp.broadcast_to(model.geom_solimp, (len(imps),) + model.geom_solimp.shape).at[:, g].set(imps)
    q0, qd0 = drop_state(robot)
    qpos0, qvel0 = (jnp.asarray(x) for x in mjcf.to_mujoco(q0, qd0))
    q_ref = jnp.asarray(q0)

    def one(ref, imp):
        m = model.replace(geom_solref=ref, geom_solimp=imp)
        data = mjx.make_data(m).replace(qpos=qpos0, qvel=qvel0)

        def body(d, _):
            d = mjx_step(m, d.replace(ctrl=hold_torque(q_ref, d.qpos, d.qvel)))
            y, vy = _com_y(robot, d.qpos, d.qvel)
            pen = -kin.foot_positions(robot, d.qpos)[:, 1]
            return d, (d.qfrc_constraint[1], pen, y, vy)

        return jax.lax.scan(body, data, None, length=n_steps)[1]

    out = jax.jit(jax.vmap(one))(solref, solimp)
    return Series(*(np.asarray(x) for x in out))


def c_drop(robot: RobotParams, k: float, c: float, n_steps: int, dt: float = 1e-4, form: str = "implicit") -> Series:
    """The same drop on one ground in the MuJoCo C engine (a Series with G = 1)."""
    built = mjcf.build(robot, dt=dt, options=mjcf.ContactOptions(condim=1, cone="pyramidal", form=form),
                       stiffness=k, damping=c)
    m = built.model
    d = mujoco.MjData(m)
    q0, qd0 = drop_state(robot)
    d.qpos[:], d.qvel[:] = mjcf.to_mujoco(q0, qd0)
    bt = np.asarray(dyn.ACTUATION, np.float64).T
    com = jax.jit(lambda q, qd: (_com_y(robot, q, qd), -kin.foot_positions(robot, q)[:, 1]))
    force, qs, qds = [], [], []
    for _ in range(n_steps):
        d.ctrl[:] = HOLD_KP * (bt @ (q0 - d.qpos)) - HOLD_KD * (bt @ d.qvel)
        mujoco.mj_step(m, d)
        force.append(d.qfrc_constraint[1])
        qs.append(d.qpos.copy())
        qds.append(d.qvel.copy())
    (y, vy), pen = jax.vmap(com)(jnp.asarray(np.array(qs)), jnp.asarray(np.array(qds)))
    return Series(np.array(force)[None], np.asarray(pen)[None], np.asarray(y)[None], np.asarray(vy)[None])


def mjx_step(m, d):
    """``mjx.step`` with the carry's dtypes kept (x64 turns some int32 tendon fields into int64)."""
    return jax.tree.map(lambda new, old: new.astype(old.dtype), mjx.step(m, d), d)


def metrics(s: Series, dt: float) -> dict:
    """Per-ground summary arrays (G,): peak force (N), peak penetration (m),
    rebound velocity = max CoM upward velocity after first contact (m/s),
    final penetration = mean foot penetration at the end (m), settle time =
    last time the mean penetration is more than 5 % away from its final value (s)."""
    pen = s.penetration.mean(axis=-1)
    touching = np.max(s.penetration, axis=-1) > 0
    first = np.argmax(touching, axis=1)
    t = np.arange(s.force.shape[1])
    after = t[None, :] >= first[:, None]
    final = pen[:, -1]
    outside = np.abs(pen - final[:, None]) > 0.05 * np.abs(final[:, None])
    last_out = np.where(outside.any(axis=1), s.force.shape[1] - 1 - np.argmax(outside[:, ::-1], axis=1), 0)
    return {
        "peak_force": s.force.max(axis=1),
        "peak_penetration": s.penetration.max(axis=(1, 2)),
        "rebound_velocity": np.where(after, s.com_vy, -np.inf).max(axis=1),
        "final_penetration": final,
        "settle_time": (last_out + 1) * dt,
    }
