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

A step is split in ``prepare`` (everything that depends on the state only:
mass matrix factor, Jacobians, bias forces, ground state) and ``finish``
(torques -> next state). M has the floating base's arrow pattern (the legs
couple only through the base), so it is factored by 2x2 blocks
(``linalg.arrow_factor``) instead of a dense Cholesky.
"""
from __future__ import annotations

from typing import Any, NamedTuple

import jax.numpy as jnp

from afcjax.physics import contact
from afcjax.physics import dynamics as dyn
from afcjax.physics.config import SimConfig
from afcjax.physics.linalg import arrow_factor, arrow_solve, matmul, matvec
from afcjax.physics.params import RobotParams
from afcjax.physics.terrain import Terrain


class StepInfo(NamedTuple):
    """Diagnostics of one step: ground forces (4,) in N, rows [n_A, t_A, n_B, t_B];
    penetration (2,) in m over supported ground; stored spring energy (J) at the start of the step."""

    force: Any
    penetration: Any
    spring_energy: Any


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


def prepare(robot: RobotParams, terrain: Terrain, cfg: SimConfig, q, qd, foot_coord) -> Prepared:
    """Factor M(q) and evaluate the state-dependent terms of a step.

    ``foot_coord`` (2,): ground-unit coordinate of each foot (x or step index).
    """
    factor = arrow_factor(dyn.mass_matrix(robot, q))
    jac = contact.foot_jacobian(robot, q)
    rhs = jnp.concatenate([-dyn.bias_forces(robot, q, qd)[:, None], jac.T], axis=1)
    sol = arrow_solve(factor, rhs)  # (6, 5): M^-1 [-h | J^T]
    minv_jt = sol[:, 1:]
    ground = contact.ground_state(robot, terrain, cfg, q, foot_coord)
    return Prepared(q, qd, factor, sol[:, 0], minv_jt, jac, matmul(jac, minv_jt), ground)


def finish(terrain: Terrain, cfg: SimConfig, pre: Prepared, tau):
    """Complete a prepared step with joint torques ``tau`` (3,) [hip, knee A, knee B] (N*m).

    Returns (q+, qd+, StepInfo).
    """
    dt = cfg.dt
    accel = pre.free_accel + arrow_solve(pre.factor, dyn.generalized_actuation(tau))
    v_free = pre.qd + dt * accel
    g = pre.ground
    impulse = contact.contact_impulses(cfg, terrain, pre.delassus, matvec(pre.jac, v_free), g)
    qd_next = v_free + matvec(pre.minv_jt, impulse)
    q_next = pre.q + dt * qd_next
    return q_next, qd_next, StepInfo(impulse / dt, g.depth * (g.gate > 0), contact.spring_energy(g.depth, g.gate, g.stiffness))


def step(robot: RobotParams, terrain: Terrain, cfg: SimConfig, q, qd, tau, foot_coord):
    """Advance one step with joint torques ``tau`` (3,). Returns (q+, qd+, StepInfo)."""
    return finish(terrain, cfg, prepare(robot, terrain, cfg, q, qd, foot_coord), tau)
