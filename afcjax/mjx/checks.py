"""The cross-check suite: our simulator against MuJoCo (C engine) and MJX.

Each ``*_rows`` function runs one family of checks and returns result rows
(``afcjax.mjx.report.row``); ``run_checks(quick)`` runs them all in float64.
Tolerances and their reasons are in docs/mjx-crosscheck.md:

- multibody (M, h, kinematics, actuation): the models are the same equations,
  so only rounding separates them: 1e-9 relative (M, h), 1e-12 m / N*m.
- contact law, drops: our implicit step and MuJoCo's soft constraint with the
  ``solref`` mapping solve the same linear system (``afcjax.mjx.solref``): 1e-6
  relative (the issue asks for 1 %; anything above 1e-6 means a modelling change).
- walking replay: friction differs while a foot slides and the contact point
  sits half the penetration above the foot, so the open-loop replay drifts;
  the bounds are loose (5 mm over the first cycle; no 1 cm divergence within it).
"""
from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from afcjax.mjx import drop, mjcf, replay
from afcjax.mjx.report import row
from afcjax.physics import dynamics as dyn
from afcjax.physics import integrator
from afcjax.physics import kinematics as kin
from afcjax.physics import terrain as terr
from afcjax.physics.config import float64
from afcjax.physics.params import GaitParams, RobotParams, uabot
from afcjax.sim.types import WalkParams

TOL_MULTIBODY = 1e-9  # relative
TOL_KINEMATICS = 1e-12  # m, N*m
TOL_CONTACT = 1e-6  # relative
TOL_EXPLICIT = 1e-2  # relative: the explicit form carries O(d A / Ahat), d = 1e-4, impedance terms
TOL_SETTLE = 2e-4  # s, two steps
TOL_WALK_COM = 5e-3  # m
TOL_WALK_FOOT = 5e-3  # m
WALK_GROUNDS_FULL = ((48e4, 0.01e4), (3e4, 0.02e4), (12e4, 0.32e4), (48e4, 5.12e4))  # Fig. 5 ground first


def as_float64(robot: RobotParams) -> RobotParams:
    """Robot with float64 array leaves.

    Used for the dynamic comparisons: with Python-float leaves our mass
    matrix's rotational term is rounded to float32 (see docs, "bugs found").
    """
    return jax.tree.map(lambda x: jnp.asarray(x, jnp.float64), robot)


def random_robot(rng: np.random.Generator, with_cage: bool = False) -> RobotParams:
    """UABOT with every mass, length, CoM offset and inertia scaled by U(0.7, 1.3) (Python floats)."""
    base = uabot()
    names = ("hip_mass", "thigh_mass", "shank_mass", "thigh_length", "shank_length", "thigh_inertia", "shank_inertia")
    kw = {n: float(getattr(base, n)) * rng.uniform(0.7, 1.3) for n in names}
    kw["thigh_com"] = kw["thigh_length"] * rng.uniform(0.2, 0.8)
    kw["shank_com"] = kw["shank_length"] * rng.uniform(0.2, 0.8)
    return uabot(with_cage=with_cage, **kw)


def within_torque_limits(robot: RobotParams, tau: np.ndarray) -> np.ndarray:
    """Torques (..., 3) [hip, knee A, knee B] clipped to the robot's limits, the MJCF's ``ctrlrange``: MuJoCo clips
    ``ctrl`` to it, so a torque beyond it would be compared with one MuJoCo never applied."""
    limit = np.array([float(robot.hip_torque_max), float(robot.knee_torque_max), float(robot.knee_torque_max)])
    return np.clip(tau, -limit, limit)


def random_states(rng: np.random.Generator, n: int, robot: RobotParams):
    """(q (n, 6), qd (n, 6), tau (n, 3)): joints over their ranges, speeds ~ N(0, 2), torques ~ N(0, 10) N*m
    clipped to ``robot``'s torque limits (``within_torque_limits``)."""
    lo = np.array([-1.0, 0.2, -1.2, -2.2, -1.2, -2.2])
    hi = np.array([1.0, 0.8, 1.2, 0.0, 1.2, 0.0])
    q, qd, tau = rng.uniform(lo, hi, (n, 6)), rng.normal(0.0, 2.0, (n, 6)), rng.normal(0.0, 10.0, (n, 3))
    return q, qd, within_torque_limits(robot, tau)


def _robots(seed: int):
    """UABOT, UABOT with its cage and 3 random robots (``random_robot``), the second with a cage."""
    rng = np.random.default_rng(seed)
    return [uabot(), uabot(with_cage=True), random_robot(rng), random_robot(rng, with_cage=True), random_robot(rng)]


def multibody_rows(n_states: int, seed: int = 0):
    """Mass matrix (mj_fullM), bias forces (qfrc_bias), feet / CoM, actuation at random states (C engine)."""
    rng = np.random.default_rng(seed)
    robots = _robots(seed)
    per = -(-n_states // len(robots))
    err = {"M": 0.0, "M_entry": 0.0, "M64": 0.0, "h": 0.0, "kin": 0.0, "act": 0.0}
    for robot in robots:
        m = mjcf.build(robot).model
        d = mujoco.MjData(m)
        feet_site = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, f"foot_{s}") for s in "AB"]
        hip = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "hip")
        ours = jax.jit(lambda q, qd, tau: (dyn.mass_matrix(robot, q), dyn.bias_forces(robot, q, qd),
                                           kin.foot_positions(robot, q), kin.com_position(robot, q),
                                           dyn.generalized_actuation(tau)))
        mass64 = jax.jit(lambda q: dyn.mass_matrix(as_float64(robot), q))
        for q, qd, tau in zip(*random_states(rng, per, robot)):
            d.qpos[:], d.qvel[:] = mjcf.to_mujoco(q, qd)
            d.ctrl[:] = tau
            mujoco.mj_forward(m, d)
            M = np.zeros((6, 6))
            mujoco.mj_fullM(m, d, M)
            Mo, ho, fo, co, ao = (np.asarray(x) for x in ours(jnp.asarray(q), jnp.asarray(qd), jnp.asarray(tau)))
            err["M"] = max(err["M"], np.abs(M - Mo).max() / np.abs(M).max())
            nz = np.abs(M) > 1e-12
            err["M_entry"] = max(err["M_entry"], (np.abs(M - Mo)[nz] / np.abs(M)[nz]).max())
            err["M64"] = max(err["M64"], np.abs(M - np.asarray(mass64(jnp.asarray(q)))).max() / np.abs(M).max())
            err["h"] = max(err["h"], np.abs(d.qfrc_bias - ho).max() / np.abs(d.qfrc_bias).max())
            kin_mj = np.concatenate([d.site_xpos[feet_site][:, [0, 2]].ravel(), d.subtree_com[hip][[0, 2]]])
            err["kin"] = max(err["kin"], np.abs(kin_mj - np.concatenate([fo.ravel(), co])).max())
            err["act"] = max(err["act"], np.abs(d.qfrc_actuator - ao).max())
    where = f"{per * len(robots)} random states, {len(robots)} robots (UABOT, UABOT+cage, 3 random)"
    return [
        row("multibody", "mass matrix vs mj_fullM, max|dM|/max|M|", err["M"], TOL_MULTIBODY,
            f"{where}; worst entry-wise relative {err['M_entry']:.2g}"),
        row("multibody", "mass matrix, float64-array robot leaves, max|dM|/max|M|", err["M64"], TOL_MULTIBODY,
            f"{where}; Python-float leaves round the rotational term to float32 (docs: bugs found)"),
        row("multibody", "bias forces vs qfrc_bias, max|dh|/max|h|", err["h"], TOL_MULTIBODY, where),
        row("multibody", "feet (sites) and CoM (subtree_com), m", err["kin"], TOL_KINEMATICS, where),
        row("multibody", "actuation B tau vs qfrc_actuator, N*m", err["act"], TOL_KINEMATICS, where),
    ]


def mjx_multibody_rows(n_states: int, seed: int = 1):
    """Mass matrix and bias forces of MJX (vmapped mjx.forward) against ours, UABOT with cage."""
    robot = uabot(with_cage=True)
    model = mjx.put_model(mjcf.build(robot).model)
    q, qd, _ = (jnp.asarray(x) for x in random_states(np.random.default_rng(seed), n_states, robot))

    def one(q, qd):
        d = mjx.forward(model, mjx.make_data(model).replace(qpos=q, qvel=qd))
        dM = mjx.full_m(model, d) - dyn.mass_matrix(robot, q)
        dh = d.qfrc_bias - dyn.bias_forces(robot, q, qd)
        return jnp.abs(dM).max() / jnp.abs(mjx.full_m(model, d)).max(), jnp.abs(dh).max() / jnp.abs(d.qfrc_bias).max()

    eM, eh = (float(jnp.max(x)) for x in jax.jit(jax.vmap(one))(q, qd))
    where = f"{n_states} random states, UABOT+cage, MJX vmapped mjx.forward"
    return [
        row("multibody-mjx", "mass matrix vs mjx.full_m, max|dM|/max|M|", eM, TOL_MULTIBODY, where),
        row("multibody-mjx", "bias forces vs qfrc_bias, max|dh|/max|h|", eh, TOL_MULTIBODY, where),
    ]


def _contact_state(rng, robot):
    """A random posture pressed into the ground: lowest foot 0.1-3 mm deep, legs roughly mirrored."""
    ta, pa = rng.uniform(-0.6, 0.6), rng.uniform(-1.2, 0.0)
    q = np.array([0.0, 0.6, ta, pa, -ta + rng.normal(0, 0.05), pa + rng.normal(0, 0.05)])
    feet = np.asarray(kin.foot_positions(robot, jnp.asarray(q)))
    q[1] -= feet[:, 1].min() + rng.uniform(1e-4, 3e-3)
    return q, rng.normal(0.0, 0.3, 6), within_torque_limits(robot, rng.normal(0.0, 5.0, 3))


def contact_law_rows(grounds, n_states: int, seed: int = 2):
    """One step from pressed-in states, frictionless (condim 1), C engine, every ground in ``grounds``.

    Compares MuJoCo's normal force with (a) our step's, (b) the Kelvin-Voigt
    law k d + c d_dot+ evaluated on MuJoCo's own end-of-step velocity (the
    solref mapping), (c) for form="explicit", k d + c d_dot at the step start.
    Errors are relative to max(|f|, robot weight).
    """
    rng = np.random.default_rng(seed)
    robot = as_float64(uabot())
    weight = float(robot.total_mass * robot.gravity)
    cfg = mjcf.matching_config()
    step = jax.jit(lambda g, q, qd, tau: integrator.step(integrator.Model(robot, g, cfg), integrator.State.of(q, qd),
                                                         integrator.Control(tau)))
    states = [_contact_state(rng, robot) for _ in range(n_states)]
    err = {"ours": 0.0, "law": 0.0, "explicit": 0.0}
    n_rows = 0
    for k, c in grounds:
        ground = terr.flat(k, c, friction=0.0, tangential_damping=0.0)
        for form in ("implicit", "explicit"):
            built = mjcf.build(robot, dt=cfg.dt, options=mjcf.ContactOptions(form=form), stiffness=k, damping=c)
            m, d = built.model, mujoco.MjData(built.model)
            feet = {mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"foot_{s}"): i for i, s in enumerate("AB")}
            for q, qd, tau in states:
                d.qpos[:], d.qvel[:] = mjcf.to_mujoco(q, qd)
                d.ctrl[:] = tau
                mujoco.mj_step(m, d)
                f_mj = np.zeros(2)
                law = np.zeros(2)
                for i in range(d.ncon):
                    con = d.contact[i]
                    foot = feet.get(int(con.geom[0]), feet.get(int(con.geom[1])))
                    r = con.efc_address
                    J = d.efc_J.reshape(-1, m.nv)[r]
                    rate = -(J @ (d.qvel if form == "implicit" else qd))  # d_dot, sinking positive
                    f_mj[foot] = d.efc_force[r]
                    law[foot] = max(0.0, k * -d.efc_pos[r] + c * rate)
                scale = max(np.abs(f_mj).max(), weight)
                if form == "implicit":
                    _, _, info = step(ground, jnp.asarray(q), jnp.asarray(qd), jnp.asarray(tau))
                    err["ours"] = max(err["ours"], np.abs(f_mj - np.asarray(info.force)[[0, 2]]).max() / scale)
                    err["law"] = max(err["law"], np.abs(f_mj - law).max() / scale)
                    n_rows += int(np.sum(f_mj > 0))
                else:
                    err["explicit"] = max(err["explicit"], np.abs(f_mj - law).max() / scale)
    where = f"{len(grounds)} grounds x {n_states} states, {n_rows} pushing feet"
    return [
        row("contact-law", "normal force, MuJoCo vs our step (relative)", err["ours"], TOL_CONTACT, where),
        row("contact-law", "MuJoCo force vs k d + c d_dot(end of step) (relative)", err["law"], TOL_CONTACT,
            where + "; implicit solref form"),
        row("contact-law", "MuJoCo force vs k d + c d_dot(start of step) (relative)", err["explicit"], TOL_EXPLICIT,
            where + "; explicit solref form (model-notes 8)"),
    ]


def friction_law_rows(grounds, n_states: int, seed: int = 3):
    """Elliptic-cone stick (condim 3, C engine): f_t = -c_t v_t(end of step) on MuJoCo's own contact rows.

    States are pressed in and nearly at rest (speeds ~ 1e-4), so the feet
    stick; rows with |f_t| > 0.9 mu f_n are skipped. Relative to max(|f|, weight).
    """
    rng = np.random.default_rng(seed)
    robot = as_float64(uabot())
    weight = float(robot.total_mass * robot.gravity)
    err, n = 0.0, 0
    for k, c in grounds:
        ground = terr.flat(k, c)
        built = mjcf.build(robot, ground, options=mjcf.ContactOptions(condim=3, cone="elliptic"))
        m, d = built.model, mujoco.MjData(built.model)
        mu, c_t = float(ground.friction), float(ground.tangential_damping)
        for _ in range(n_states):
            q, _, _ = _contact_state(rng, robot)
            d.qpos[:], d.qvel[:] = mjcf.to_mujoco(q, rng.normal(0.0, 1e-4, 6))
            d.ctrl[:] = within_torque_limits(robot, rng.normal(0.0, 0.2, 3))
            mujoco.mj_step(m, d)
            J = d.efc_J.reshape(-1, m.nv)
            for i in range(d.ncon):
                r = d.contact[i].efc_address
                f_n, f_t = d.efc_force[r], d.efc_force[r + 1 : r + 3]
                if f_n <= 0 or np.abs(f_t).max() > 0.9 * mu * f_n:
                    continue
                expected = -c_t * (J[r + 1 : r + 3] @ d.qvel)
                err = max(err, np.abs(f_t - expected).max() / max(abs(f_n), weight))
                n += 1
    return [row("contact-law", "elliptic stick: MuJoCo f_t vs -c_t v_t(end of step) (relative)", err, TOL_CONTACT,
                f"{len(grounds)} grounds, {n} sticking contacts; impratio = c_t / c")]


def drop_rows(grounds, n_steps: int, c_engine_ground: int, dt: float = 1e-4):
    """Drop tests on ``grounds`` ((k, c) pairs): ours vmapped vs MJX vmapped over geom_solref, and on
    ``grounds[c_engine_ground]`` MJX's force series against the MuJoCo C engine's."""
    robot = as_float64(uabot())
    k, c = (np.array(x, dtype=float) for x in zip(*grounds))
    series = drop.mjx_drop(robot, k, c, n_steps, dt)
    a = drop.metrics(drop.ours(robot, k, c, n_steps, dt), dt)
    b = drop.metrics(series, dt)
    v_impact = np.sqrt(2.0 * float(robot.gravity) * drop.DROP_HEIGHT)
    out = []
    spec = [
        ("peak_force", "peak normal force (relative)", "N", None, TOL_CONTACT),
        ("peak_penetration", "peak penetration (relative)", "m", None, TOL_CONTACT),
        ("rebound_velocity", "rebound: max CoM up-velocity after contact (rel. to impact speed)", "m/s", v_impact, TOL_CONTACT),
        ("final_penetration", "penetration at the end (relative)", "m", None, TOL_CONTACT),
        ("settle_time", "settle time (5 % band), s", "s", 1.0, TOL_SETTLE),
    ]
    for key, quantity, unit, scale, tol in spec:
        s = np.abs(b[key]) if scale is None else scale
        e = np.abs(a[key] - b[key]) / s
        i = int(np.argmax(e))
        detail = (f"{len(k)} grounds, {n_steps * dt:g} s; worst k={k[i]:g} c={c[i]:g}: ours {a[key][i]:.6g} "
                  f"MJX {b[key][i]:.6g} {unit}; range {b[key].min():.3g}..{b[key].max():.3g} {unit}")
        out.append(row("drop", quantity, float(e[i]), tol, detail))
    g = c_engine_ground
    f_c = drop.c_drop(robot, float(k[g]), float(c[g]), n_steps, dt).force[0]
    e = np.abs(f_c - series.force[g]).max() / np.abs(f_c).max()
    out.append(row("drop", "force series, MuJoCo C vs MJX, max|dF|/peak", e, TOL_CONTACT,
                   f"k={k[g]:g} c={c[g]:g}, {n_steps * dt:g} s"))
    return out


def walk_rows(grounds, n_steps: int, dt: float = 1e-4):
    """Open-loop replay of our walk's torques in MuJoCo (C, condim 3 elliptic) on each ground: three rows per
    ground, over the first cycle (failing rows when the replay ends before the first touchdown)."""
    robot = as_float64(uabot())
    out = []
    for k, c in grounds:
        params = WalkParams(robot, terr.flat(k, c), GaitParams())
        rec = replay.record_walk(params, n_steps, mjcf.matching_config(dt))
        q_mj, _ = replay.mujoco_replay(params, rec, dt)
        r = replay.compare(robot, rec, q_mj, dt)
        tds = np.nonzero(np.diff(rec.cycle))[0]
        end = int(tds[0]) + 1 if tds.size else n_steps
        cycle = f"first cycle {end * dt:.4g} s" if tds.size else f"no touchdown within the {n_steps * dt:g} s replay"
        t_div = r["divergence_time"]
        at = {t: r["com_error"][min(int(round(t / dt)), n_steps)] for t in (0.1, 0.25, 0.5, 1.0) if t <= n_steps * dt}
        detail = f"k={k:g} c={c:g}; {cycle}; CoM error " + ", ".join(f"{v:.2g} m @ {t:g} s" for t, v in at.items())
        detail += f"; diverges (> {replay.DIVERGENCE:g} m) at {t_div:.4g} s" if np.isfinite(t_div) else f"; no divergence within {n_steps * dt:g} s"
        first = 1.0 if tds.size else float("nan")  # NaN fails: a replay shorter than the first cycle checks nothing
        out.append(row("walk", "CoM error, max over the first cycle, m", first * r["com_error"][: end + 1].max(),
                       TOL_WALK_COM, detail))
        out.append(row("walk", "foot error, max over the first cycle, m", first * r["foot_error"][: end + 1].max(),
                       TOL_WALK_FOOT, f"k={k:g} c={c:g}; {cycle}"))
        out.append(row("walk", "time before CoM error > 1 cm, s (must be >= first cycle)", min(t_div, n_steps * dt),
                       end * dt if tds.size else math.inf, f"k={k:g} c={c:g}; replay {n_steps * dt:g} s, "
                       f"{int(rec.cycle[-1])} touchdowns", at_least=True))
    return out


class Size(NamedTuple):
    """How many samples each family of checks takes. Every size runs the same checks and gives the same rows
    (quantities), so the CI size exercises every row of the full run."""

    states: int  # multibody: random states over the 5 robots (C engine)
    mjx_states: int  # multibody-mjx: states of the vmapped mjx.forward
    grounds: tuple[int, ...]  # indices into drop.table_grounds() for the contact law, friction and drops
    contact_states: int  # contact-law: pressed-in states per ground
    friction_states: int  # contact-law (friction): near-rest states per ground
    drop_steps: int  # drop: steps of dt = 1e-4 s
    walk_steps: int  # walk: replay steps of dt = 1e-4 s on each of WALK_GROUNDS_FULL (>= its first cycle)


C_ENGINE_GROUND = 12  # (12e4, 3200) of Tables 3 x 4: the drop also run in the MuJoCo C engine
FULL = Size(states=120, mjx_states=16, grounds=tuple(range(25)), contact_states=8, friction_states=4,
            drop_steps=5000, walk_steps=10000)
QUICK = Size(states=30, mjx_states=4, grounds=(0, C_ENGINE_GROUND, 24), contact_states=4, friction_states=4,
             drop_steps=1500, walk_steps=4000)


def run_checks(quick: bool = False) -> list:
    """All checks in float64 at the ``FULL`` size, or with ``quick`` the ``QUICK`` (CI) size: the same rows
    from fewer states, 3 grounds (corners and centre of Tables 3 x 4) instead of 25, 0.15 s drops instead of
    0.5 s, 0.4 s walking replays (the first cycle) instead of 1 s; about a minute on 2 CPU cores."""
    size = QUICK if quick else FULL
    k, c = drop.table_grounds()
    table = list(zip(k.tolist(), c.tolist()))
    grounds = [table[i] for i in size.grounds]
    with float64():
        return (multibody_rows(size.states) + mjx_multibody_rows(size.mjx_states)
                + contact_law_rows(grounds, size.contact_states) + friction_law_rows(grounds, size.friction_states)
                + drop_rows(grounds, size.drop_steps, size.grounds.index(C_ENGINE_GROUND))
                + walk_rows(WALK_GROUNDS_FULL, size.walk_steps))
