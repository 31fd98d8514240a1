"""Fixed-step integrator: semi-implicit Euler with implicit contact damping.

One step of length dt from (q, qd):

    v_free = qd + dt M^-1 (B tau - h(q, qd))          (explicit forces)
    P      = contact impulses at w+ = J v+ (implicit dampers, see contact.py)
    qd+    = v_free + M^-1 J^T P
    q+     = q + dt qd+                               (symplectic position update)

First order in dt (measured in tests/test_integrator.py and docs/model.md).
The spring and gravity forces are explicit, so with damping off the scheme is
symplectic Euler and energy shows a bounded O(dt) oscillation instead of drift.
"""
from __future__ import annotations

from typing import Any, NamedTuple

import jax.numpy as jnp

from afcjax import contact
from afcjax import dynamics as dyn
from afcjax.config import SimConfig
from afcjax.linalg import cholesky, cholesky_solve
from afcjax.params import RobotParams
from afcjax.terrain import Terrain


class StepInfo(NamedTuple):
    """Diagnostics of one step: ground forces (4,) in N, rows [n_A, t_A, n_B, t_B];
    penetration (2,) in m; stored spring energy (J) at the start of the step."""

    force: Any
    penetration: Any
    spring_energy: Any


def step(robot: RobotParams, terrain: Terrain, cfg: SimConfig, q, qd, tau, foot_coord):
    """Advance one step. ``tau`` (3,) joint torques [hip, knee A, knee B] in N*m;
    ``foot_coord`` (2,) ground-unit coordinates of the feet. Returns (q+, qd+, StepInfo)."""
    dt = cfg.dt
    mass = dyn.mass_matrix(robot, q)
    chol = cholesky(mass)
    jac = contact.foot_jacobian(robot, q)
    rhs = jnp.concatenate([(dyn.generalized_actuation(tau) - dyn.bias_forces(robot, q, qd))[:, None], jac.T], axis=1)
    sol = cholesky_solve(chol, rhs)  # (6, 5): M^-1 [force | J^T]
    v_free = qd + dt * sol[:, 0]
    minv_jt = sol[:, 1:]
    delassus = jac @ minv_jt
    d, gate, k, c = contact.ground_state(robot, terrain, cfg, q, foot_coord)
    impulse = contact.contact_impulses(cfg, terrain, delassus, jac @ v_free, d, gate, k, c)
    qd_next = v_free + minv_jt @ impulse
    q_next = q + dt * qd_next
    return q_next, qd_next, StepInfo(impulse / dt, d * (gate > 0), contact.spring_energy(d, gate, k))
