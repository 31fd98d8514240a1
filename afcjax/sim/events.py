"""Locating an event inside an integration step on a C^1 dense output of the discrete trajectory.

Between the nodes k and k+1 of a step of length dt, a quantity z with node
values z_k, z_{k+1} and node slopes z'_k, z'_{k+1} (per second) is
interpolated by the cubic Hermite polynomial, tau in [0, 1] the fraction of
the step:

    z(tau) = h00 z_k + h10 dt z'_k + h01 z_{k+1} + h11 dt z'_{k+1}
    h00 = 2 tau^3 - 3 tau^2 + 1,  h10 = tau^3 - 2 tau^2 + tau,
    h01 = -2 tau^3 + 3 tau^2,     h11 = tau^3 - tau^2.

The walking loop (``afcjax.sim.walk``) takes as node slopes: for q the node's
velocity qd; for qd the backward difference (qd_k - qd_{k-1}) / dt (after an
event, the slope of the dense output there); for a foot height the foot's
vertical velocity J_y(q) qd. Each node's slope is the same for the step
before it and the step after it, so the dense output is C^1 across nodes.
An event time found on it (``crossing_fraction``), and the state there, then
move C^1 with the parameters when the event moves across a step boundary;
with a linear interpolation they only move C^0 (a kink per boundary
crossing: docs/model.md section 8).
"""
from __future__ import annotations

import jax
import jax.numpy as jnp

NEWTON_ITERATIONS = 6


def hermite(z0, s0, z1, s1, tau, dt):
    """(z(tau), dz/dtau) of the cubic Hermite interpolant on one step (any matching shapes; s0, s1 per
    second, dz/dtau per unit fraction of the step)."""
    t2, t3 = tau * tau, tau * tau * tau
    value = (2 * t3 - 3 * t2 + 1) * z0 + (t3 - 2 * t2 + tau) * dt * s0 + (3 * t2 - 2 * t3) * z1 + (t3 - t2) * dt * s1
    slope = (6 * t2 - 6 * tau) * (z0 - z1) + (3 * t2 - 4 * tau + 1) * dt * s0 + (3 * t2 - 2 * tau) * dt * s1
    return value, slope


def crossing_fraction(y0, s0, y1, s1, dt):
    """Fraction tau in [0, 1] of the step at which the interpolant of a height falls through zero.

    y0 > 0 >= y1 (m), s0, s1 the height's rates at the nodes (m/s). Newton from
    the linear estimate y0 / (y0 - y1), clipped to [0, 1]; the iterations carry
    no derivative and a last Newton step carries it, so d tau = -dz / z'(tau)
    (the implicit-function derivative at the root).
    """
    def newton(tau):
        value, slope = hermite(y0, s0, y1, s1, tau, dt)
        secant = y1 - y0  # < 0: the fallback where the cubic is not descending
        slope = jnp.where(slope < 0.5 * secant, slope, secant)
        return jnp.clip(tau - value / slope, 0.0, 1.0)

    gap = y0 - y1
    tau = jnp.clip(y0 / jnp.where(gap > 0, gap, 1.0), 0.0, 1.0)
    tau = jax.lax.stop_gradient(jax.lax.fori_loop(0, NEWTON_ITERATIONS, lambda _, t: newton(t),
                                                  jax.lax.stop_gradient(tau)))
    return newton(tau)
