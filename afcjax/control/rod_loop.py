"""The AFC closed on the rod model itself (no full-order plant): eq. (3), then eq. (1) as the plant, then eq. (2).

Used by the paper's claims checks (``afcjax.paper.rod_claims``) and the rod-model sweeps. One instance per call
(batch with ``jax.vmap``); units m, m/s; lambda dimensionless. docs/rod-model.md section 7.
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from afcjax.control.rod import (G, Y_FLOOR, same_float, identify_lambda, rod_velocity, touchdown_position)

class RodAFCState(NamedTuple):
    """Start-of-cycle state of the AFC closed on the rod model; every leaf is a () array."""

    x_i: jax.Array  # m, CoM behind the new stance foot
    u_i: jax.Array  # m/s, horizontal CoM velocity (the last cycle's u_f)
    v_i: jax.Array  # m/s, vertical CoM velocity (the last cycle's v_f)
    lam_hat: jax.Array  # lambda identified from the last cycle


def rod_afc_cycle(state, L_S, u_fd, lam_true, y_i, *, mode="paper", g=G, x_min=0.0, x_max=0.25,
                  lam_min=-1.0, lam_max=1.0):
    """One AFC cycle whose plant is the rod model itself, eq. (1) with a constant true lambda.

    x_fc = eq. (3) from (lam_hat, v_i, u_i, x_i, L_S, u_fd); the plant lands exactly there with
    u_f = U(lam_true, ..., x_fc); lam_hat' = eq. (2) from that cycle; then x_i' = L_S - x_fc
    (eq. A.1), u_i' = u_f, v_i' = -u_f x_fc / y_i (rod rotation). Returns (next state, record),
    record = dict of () arrays x_i, x_fc, u_f, lam_hat (= lam_hat'), status_touchdown, status_identify.
    """
    x_fc, st_td = touchdown_position(state.lam_hat, state.v_i, state.u_i, state.x_i, y_i, L_S, u_fd,
                                     mode=mode, g=g, x_min=x_min, x_max=x_max)
    u_f = rod_velocity(lam_true, state.v_i, state.u_i, state.x_i, x_fc, y_i, g=g)
    lam_hat, st_id = identify_lambda(u_f, state.v_i, state.u_i, state.x_i, x_fc, y_i,
                                     mode=mode, g=g, lam_min=lam_min, lam_max=lam_max)
    record = dict(x_i=state.x_i, x_fc=x_fc, u_f=u_f, lam_hat=lam_hat,
                  status_touchdown=st_td, status_identify=st_id)
    v_f = -u_f * x_fc / jnp.maximum(y_i, Y_FLOOR)
    return RodAFCState(L_S - x_fc, u_f, v_f, lam_hat), record


def rod_afc_walk(state0, L_S, u_fd, lam_true, y_i, **options):
    """n cycles of ``rod_afc_cycle`` by ``lax.scan``: (final state, records of (n,) arrays).

    L_S: (n,) step lengths (m); u_fd: () or (n,) desired end velocities (m/s); the dtype
    is that of ``state0``; ``options`` go to ``rod_afc_cycle``.
    """
    dtype = jnp.result_type(state0.x_i)
    steps = jnp.asarray(L_S, dtype)
    targets = jnp.broadcast_to(jnp.asarray(u_fd, dtype), steps.shape)
    lam_true, y_i = jnp.asarray(lam_true, dtype), jnp.asarray(y_i, dtype)

    def body(state, inputs):
        return rod_afc_cycle(state, inputs[0], inputs[1], lam_true, y_i, **options)

    return jax.lax.scan(body, state0, (steps, targets))


def rod_afc_periodic_state(L_S, u_fd, lam_true, y_i, *, n_newton=30, **options):
    """Period-1 gait of the rod-model AFC at constant (L_S, u_fd, lam_true): (state*, residual, multiplier).

    Newton on cycle(z) - z, z = (x_i, u_i, v_i, lam_hat), from the symmetric guess x_i = L_S / 2.
    residual: max |cycle(z*) - z*|; multiplier: spectral radius of the cycle map's Jacobian
    at z* (< 1: the gait is stable). ``options`` go to ``rod_afc_cycle``.
    """
    L_S, u_fd, lam_true, y_i = same_float(L_S, u_fd, lam_true, y_i)
    y = jnp.maximum(y_i, Y_FLOOR)

    def cycle_map(z):
        return jnp.stack(rod_afc_cycle(RodAFCState(*z), L_S, u_fd, lam_true, y_i, **options)[0])

    def newton(_, z):
        jac = jax.jacfwd(cycle_map)(z) - jnp.eye(4, dtype=z.dtype)
        step = jnp.linalg.solve(jac, cycle_map(z) - z)
        return z - jnp.where(jnp.all(jnp.isfinite(step)), step, 0.0)  # singular (clipped) map: stop

    z0 = jnp.stack([0.5 * L_S, u_fd, -u_fd * 0.5 * L_S / y, lam_true])
    z = jax.lax.fori_loop(0, n_newton, newton, z0)
    residual = jnp.max(jnp.abs(cycle_map(z) - z))
    multiplier = jnp.max(jnp.abs(jnp.linalg.eigvals(jax.jacfwd(cycle_map)(z))))
    return RodAFCState(*z), residual, multiplier
