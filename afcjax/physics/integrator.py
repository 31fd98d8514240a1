"""Fixed-step integrator: semi-implicit Euler with implicit contact damping.

One step of length dt from (q, qd):

    v_free = qd + dt M^-1 (B tau - h(q, qd))          (explicit forces)
    P      = contact impulses at w+ = J v+ (implicit dampers, see contact.py)
    qd+    = v_free + M^-1 J^T P
    q+     = q + dt qd+                               (symplectic position update)

First order in dt (measured in tests/test_integrator.py, docs/model.md).
Springs and gravity are explicit. With damping and torques off the energy
error is O(dt) but not bounded in general: the mass matrix is taken at the
start of the step (a non-separable Hamiltonian, so the scheme is not exactly
symplectic), and under gravity every step changes the energy by exactly
-m g^2 dt^2 / 2 (the shadow energy E + m g dt v_y / 2 is what is kept), so a
free fall loses 0.031 J/s at dt = 1e-4 s, growing with the fall speed (0.25 J
over 8 s). Without gravity a tumbling robot keeps its energy to 1e-4 over 8 s
at dt = 4e-4 s, an oscillating error without drift (tests/test_dynamics.py).
In walking the speeds are bounded and the error is dominated by contact onsets
between grid points (docs/model.md).

API (like MJX's ``step(model, data)``): ``step(model, state, control) -> state`` with
``Model`` (robot and terrain, traced leaves; the static ``SimConfig``), ``State`` (q, qd and the
diagnostics of the step that produced it) and ``Control`` (torques, each foot's ground coordinate).
A step is split in ``prepare`` (everything that depends on the state only:
mass matrix factor, Jacobians, bias forces, ground state) and ``finish``
(torques -> next state). M has the floating base's arrow pattern (the legs
couple only through the base), so it is factored by 2x2 blocks
(``linalg.arrow_factor``) instead of a dense Cholesky.
"""
from __future__ import annotations

from typing import Any, NamedTuple

import jax.numpy as jnp

from afcjax._struct import pytree_dataclass, static_field
from afcjax.physics import contact
from afcjax.physics import dynamics as dyn
from afcjax.physics import kinematics as kin
from afcjax.physics.config import SimConfig
from afcjax.physics.linalg import arrow_factor, arrow_solve, matmul, matvec
from afcjax.physics.params import RobotParams
from afcjax.physics.terrain import Terrain


@pytree_dataclass
class Model:
    """What a step depends on besides the state: ``robot`` and ``terrain`` (PyTree leaves, sweepable)
    and ``cfg`` (static: a change recompiles)."""

    robot: RobotParams
    terrain: Terrain
    cfg: SimConfig = static_field(default=SimConfig())


class StepInfo(NamedTuple):
    """Diagnostics of one step: ground forces (4,) in N, rows [n_A, t_A, n_B, t_B] (the step's mean,
    impulse / dt); penetration (2,) in m over supported ground at the start of the step; stored spring
    energy (J) at the start of the step."""

    force: Any
    penetration: Any
    spring_energy: Any


class State(NamedTuple):
    """Generalized coordinates q (6,) and velocities qd (6,) (docs/model.md section 2), and the
    ``StepInfo`` of the step that produced them (zeros for a state made by ``State.of``)."""

    q: Any
    qd: Any
    info: StepInfo

    @classmethod
    def of(cls, q, qd) -> "State":
        """A state at (q, qd) with zero step diagnostics."""
        zero = jnp.zeros((), jnp.result_type(q))
        return cls(q, qd, StepInfo(jnp.zeros(4, zero.dtype), jnp.zeros(2, zero.dtype), zero))


class Control(NamedTuple):
    """Joint torques ``tau`` (3,) [hip = theta_B - theta_A, knee A, knee B] in N*m, held over the step,
    and ``foot_coord`` (2,): each foot's ground-unit coordinate, by ``terrain.basis`` its x position
    (m) or the index of its footstep; None = the feet's x positions."""

    tau: Any
    foot_coord: Any = None


class Prepared(NamedTuple):
    """State-only terms of a step (see ``prepare``)."""

    q: Any
    qd: Any
    factor: Any  # block factor of M(q) (``linalg.arrow_factor``)
    free_accel: Any  # (6,) -M^-1 h(q, qd)
    minv_jt: Any  # (6, 4) M^-1 J^T
    jac: Any  # (4, 6) contact Jacobian
    delassus: Any  # (4, 4) J M^-1 J^T
    ground: contact.GroundState


def prepare(model: Model, state: State, foot_coord=None) -> Prepared:
    """Factor M(q) and evaluate the state-dependent terms of a step (``Control.foot_coord``)."""
    robot, q, qd = model.robot, state.q, state.qd
    if foot_coord is None:
        foot_coord = kin.foot_positions(robot, q)[:, 0]
    factor = arrow_factor(dyn.mass_matrix(robot, q))
    jac = contact.foot_jacobian(robot, q)
    rhs = jnp.concatenate([-dyn.bias_forces(robot, q, qd)[:, None], jac.T], axis=1)
    sol = arrow_solve(factor, rhs)  # (6, 5): M^-1 [-h | J^T]
    minv_jt = sol[:, 1:]
    ground = contact.ground_state(robot, model.terrain, model.cfg, q, foot_coord)
    return Prepared(q, qd, factor, sol[:, 0], minv_jt, jac, matmul(jac, minv_jt), ground)


def finish(model: Model, pre: Prepared, tau) -> State:
    """Complete a prepared step with joint torques ``tau`` (3,) (N*m): the next ``State``."""
    dt = model.cfg.dt
    accel = pre.free_accel + arrow_solve(pre.factor, dyn.generalized_actuation(tau))
    v_free = pre.qd + dt * accel
    g = pre.ground
    impulse = contact.contact_impulses(model.cfg, model.terrain, pre.delassus, matvec(pre.jac, v_free), g)
    qd_next = v_free + matvec(pre.minv_jt, impulse)
    q_next = pre.q + dt * qd_next
    info = StepInfo(impulse / dt, g.depth * (g.gate > 0), contact.spring_energy(g.depth, g.gate, g.stiffness))
    return State(q_next, qd_next, info)


def step(model: Model, state: State, control: Control) -> State:
    """Advance ``state`` by one step of ``model.cfg.dt`` under ``control``; the new state carries the
    step's ``StepInfo``. Pure, for one instance (``jax.vmap`` over a batch)."""
    return finish(model, prepare(model, state, control.foot_coord), control.tau)
