"""Compliant point-foot contact: Kelvin-Voigt normal law, regularised Coulomb friction.

Per foot, with penetration d = -y_foot (m, ground surface at y = 0) and
normal velocity w_n = ydot_foot (m/s, up positive; d_dot = -w_n):

    normal:      f_n = max(0, k d + c d_dot)        if supported and d > 0, else 0
    tangential:  f_t = clip(-c_t w_t, -mu f_n, mu f_n)

Support is 0 over a pothole. The tangential law is a very stiff viscous stick
(c_t ~ 2e4 N*s/m: a foot under 20 N of shear creeps 1 mm/s) capped by the
Coulomb cone, i.e. a regularised Coulomb law.

Time discretisation (``afcjax.physics.integrator``): damping is implicit. With the
contact-space velocities after the step w+ = w_free + W P (W = J M^-1 J^T, P
the impulses f*dt), the laws above with the spring explicit and the dampers
evaluated at w+ give, per active row r,

    P_r = a_r - G_r w+_r,   a_n = dt k d,  G_n = dt c,  a_t = 0,  G_t = dt c_t

i.e. the linear system (I + G W) P = a - G w_free, solved exactly (4x4).
This is unconditionally stable in c: every (k, c) of Tables 2-8 at dt = 1e-4.
The active set (which feet push, which slide) is found in
``SimConfig.contact_passes`` passes; the smooth variant replaces every switch
by a logistic blend and the clamps by softplus / tanh.

Contact onset (``SimConfig.contact_onset``). The damper impulse over any
interval of contact is exactly c times the penetration gained in it, and
dt c (-w+_n) = d+ - d is that gain over a step that begins in contact. A foot
that begins the step above the surface (d < 0) but ends it below (d+ > 0)
gains only d+ after the crossing, so with ``crossing`` onset its damper row
is a_n = c d (d < 0), G_n = dt c: P_n = c (d - dt w+_n) = c d+, the damper
impulse of the part of the step after the crossing, without locating the
crossing time explicitly. Its spring starts from zero at the crossing and,
being explicit, gives no impulse in that step (an error of at most
k dt d+ / 2). With this, a damper alone brings a foot of approach speed v0 to
rest at exactly m_eff v0 / c for any dt (the momentum the dampers remove is c
times the total penetration); with ``step_start`` onset (MuJoCo's rule) the
foot first sinks up to dt v0 unresisted, which on (48e4, 51200) at
dt = 1e-4 was a peak penetration 23 % too deep (docs/mjx-crosscheck.md
section 5). The candidate feet of a step are those over supported ground
that begin in penetration or would end in it at the free velocity; the
frictionless pass keeps those whose normal impulse is positive.
"""
from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from afcjax.physics import kinematics as kin
from afcjax.physics import terrain as terr
from afcjax.physics import trig
from afcjax.physics.config import SimConfig
from afcjax.physics.linalg import lu_solve_nopivot
from afcjax.physics.params import RobotParams
from afcjax.physics.terrain import Terrain


class GroundState(NamedTuple):
    """Each foot's ground at the start of a step, every field (2,) [foot A, foot B].

    depth: penetration d = -y_foot (m; negative above the surface; the smooth
    model's softplus of it); support: 1 over supported ground, 0 over a
    pothole (smooth: a logistic blend); gate: support times (d > 0) (smooth:
    times a logistic of d); stiffness k (N/m) and damping c (N*s/m) of the
    unit under the foot.
    """

    depth: Any
    support: Any
    gate: Any
    stiffness: Any
    damping: Any


def foot_jacobian(robot: RobotParams, q):
    """Contact Jacobian (4, 6): rows [normal A, tangential A, normal B, tangential B] = [y_A, x_A, y_B, x_B].

    Closed form of d(foot)/dq for foot = hip + l1 u(theta) + l2 u(theta + psi),
    u(phi) = (sin phi, -cos phi): d/dtheta = l1 u'(theta) + l2 u'(phi), d/dpsi = l2 u'(phi).
    """
    zero = jnp.zeros_like(q[0])
    one = jnp.ones_like(q[0])
    rows = []
    for leg in (kin.LEG_A, kin.LEG_B):
        theta, psi = q[2 + 2 * leg], q[3 + 2 * leg]
        phi = theta + psi
        for along, base in ((trig.sin, [zero, one]), (trig.cos, [one, zero])):  # y row (normal), then x row
            shank = robot.shank_length * along(phi)
            thigh = robot.thigh_length * along(theta) + shank
            legs = [zero] * 4
            legs[2 * leg], legs[2 * leg + 1] = thigh, shank
            rows.append(jnp.stack(base + legs))
    return jnp.stack(rows)


def ground_state(robot: RobotParams, terrain: Terrain, cfg: SimConfig, q, foot_coord) -> GroundState:
    """Each foot's ``GroundState`` at configuration ``q`` (6,).

    ``foot_coord`` (2,) is each foot's coordinate for the unit lookup (its x
    position or the index of its footstep, by ``terrain.basis``).
    """
    feet = kin.foot_positions(robot, q)
    d = -feet[:, 1]
    props = jax.vmap(lambda z: terr.unit_properties(terrain, z, cfg.smooth))(foot_coord)
    sup = jax.vmap(lambda x: terr.support(terrain, x, cfg.smooth))(feet[:, 0])
    if cfg.smooth:
        ell = smooth_contact_length(terrain.smooth_length, props[1])
        gate = sup * jax.nn.sigmoid(d / ell)
        d = ell * jax.nn.softplus(d / ell)
    else:
        gate = sup * (d > 0).astype(d.dtype)
    return GroundState(d, sup, gate, props[0], props[1])


# The smoothed damper pushes a foot before it reaches the surface: c times the smoothing length of
# impulse (c ell ln 2 by d = 0). SMOOTH_DAMPER_IMPULSE (N*s) caps that, a third of a landing foot's
# momentum (~0.5 kg at 0.3 m/s); docs/model.md section 8.
SMOOTH_DAMPER_IMPULSE = 0.05


def smooth_contact_length(smooth_length, damping):
    """Smooth model's contact smoothing length (m): the 4-norm soft minimum of ``smooth_length`` and
    SMOOTH_DAMPER_IMPULSE / c, so that on stiffly damped ground (c ~ 1e4 N*s/m, where a landing foot
    stops within ~1e-5 m) the cushion above the surface shrinks with 1 / c, and on lightly damped
    ground (c = 100: 1.99e-4 m for 2e-4 m) it is ``smooth_length``."""
    return (smooth_length ** -4 + (damping / SMOOTH_DAMPER_IMPULSE) ** 4) ** -0.25


def spring_energy(d, gate, k):
    """Elastic energy (J) stored in the ground springs under the feet."""
    return jnp.sum(gate * 0.5 * k * jnp.maximum(d, 0.0) ** 2)


# _TANGENT_TO_NORMAL[t, n] = 1 for each foot's (tangential row, normal column).
_TANGENT_TO_NORMAL = np.zeros((4, 4))
_TANGENT_TO_NORMAL[1, 0] = _TANGENT_TO_NORMAL[3, 2] = 1.0


def _solve(W, w_free, a, G, slide=None, mu=None):
    """P solving (I + diag(G) W) P = a - G w_free (4,).

    Tangential rows of sliding feet (``slide`` (2,) in {-1, 0, +1}, the slip
    direction of the friction impulse) are replaced by P_t = slide mu P_n, so
    the Coulomb impulse stays consistent with the normal impulse it depends on.
    """
    eye = jnp.eye(4, dtype=W.dtype)
    system = eye + G[:, None] * W
    rhs = a - G * w_free
    if slide is not None:
        # Whole-matrix selects: the per-foot row scatters were ~300 of the step's ~2,000 element-ops
        # per instance at batch 64 (benchmarks/RESULTS.md, session 4).
        sliding = _interleave(jnp.zeros_like(slide, bool), slide != 0)
        coupling = _interleave(jnp.zeros_like(slide), slide * mu)  # row t's entry in column n
        cone_rows = eye - coupling[:, None] * jnp.asarray(_TANGENT_TO_NORMAL, W.dtype)
        system = jnp.where(sliding[:, None], cone_rows, system)
        rhs = jnp.where(sliding, 0.0, rhs)
    return lu_solve_nopivot(system, rhs)


def _normal_solve(W, w_free, a, G):
    """Normal impulses (2,) of the frictionless solve: ``_solve`` with G_t = a_t = 0 reduces to the
    normal rows, (I + G_n W_nn) P_n = a_n - G_n w_n, solved in closed form (determinant >= 1)."""
    g0, g1 = G[0], G[2]
    a00, a01 = 1.0 + g0 * W[0, 0], g0 * W[0, 2]
    a10, a11 = g1 * W[2, 0], 1.0 + g1 * W[2, 2]
    r0, r1 = a[0] - g0 * w_free[0], a[2] - g1 * w_free[2]
    inv_det = 1.0 / (a00 * a11 - a01 * a10)
    return jnp.stack([(r0 * a11 - a01 * r1) * inv_det, (a00 * r1 - a10 * r0) * inv_det])


def _interleave(normal, tangential):
    return jnp.stack([normal[0], tangential[0], normal[1], tangential[1]])


def contact_impulses(cfg: SimConfig, terrain: Terrain, W, w_free, ground: GroundState):
    """Implicit contact impulses P (4,) in N*s, rows as ``foot_jacobian``.

    W: Delassus matrix J M^-1 J^T (4, 4); w_free: contact velocities (4,) the
    step would give without contact forces; ground: ``ground_state``.

    Sharp model, ``cfg.contact_passes`` passes: (1) frictionless normal solve,
    which decides which candidate feet push; (2) the pushing feet stick; (3)
    feet whose stick impulse leaves the friction cone slide, with
    P_t = +-mu P_n inside the solve. Finally P_n >= 0 and |P_t| <= mu P_n are
    enforced. Candidates: feet in penetration, and with ``crossing`` onset
    also feet over supported ground whose free motion crosses the surface in
    this step (module docstring). Smooth model: one stick solve, then
    softplus / tanh clamps.
    """
    dt = cfg.dt
    mu = terrain.friction
    d, k, c = ground.depth, ground.stiffness, ground.damping
    zero = jnp.zeros_like(d)
    if cfg.smooth:
        gate = ground.gate
        a = _interleave(dt * gate * k * d, zero)
        P = _solve(W, w_free, a, _interleave(dt * gate * c, dt * gate * terrain.tangential_damping))
        scale = dt * cfg.smooth_force
        pn = scale * jax.nn.softplus(P[0::2] / scale)
        cone = mu * pn + dt * 1e-6
        pt = cone * jnp.tanh(P[1::2] / cone)
        return _interleave(pn, pt)
    if cfg.contact_onset == "crossing":
        crossing = (d <= 0) & (d - dt * w_free[0::2] > 0)
        gate = ground.support * ((d > 0) | crossing).astype(d.dtype)
    else:
        gate = ground.gate
    # Spring explicit at the start-of-step penetration; a foot still above the surface carries the
    # damper offset c d (< 0), so its damper impulse is c times the penetration after the crossing.
    a = _interleave(gate * (dt * k * jnp.maximum(d, 0.0) + c * jnp.minimum(d, 0.0)), zero)
    G_normal = _interleave(dt * gate * c, zero)  # frictionless pass: tangential rows idle
    G_stick = _interleave(dt * gate * c, dt * gate * terrain.tangential_damping)
    active = gate > 0
    if cfg.contact_passes >= 2:
        # ~(P_n <= 0) rather than P_n > 0: the same for every number, but a NaN impulse (a NaN parameter)
        # keeps its foot active, so the NaN reaches the state and the walk ends NONFINITE instead of the
        # foot silently losing its ground (tests/test_integrator.py).
        active = active & ~(_normal_solve(W, w_free, a, G_normal) <= 0)
        on = active.astype(d.dtype)
        a = a * _interleave(on, on)
        G_stick = G_stick * _interleave(on, on)
    P = _solve(W, w_free, a, G_stick)
    if cfg.contact_passes >= 3:
        pn, pt = P[0::2], P[1::2]
        slide = jnp.where(active & (jnp.abs(pt) > mu * jnp.maximum(pn, 0.0)), jnp.sign(pt), 0.0)
        P = _solve(W, w_free, a, G_stick, slide, mu)
    pn = jnp.maximum(P[0::2], 0.0) * active
    pt = jnp.clip(P[1::2], -mu * pn, mu * pn)
    return _interleave(pn, pt)
