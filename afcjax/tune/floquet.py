"""Stability of the walking cycle by Floquet analysis of the stride-to-stride (Poincare) map.

The section is the touchdown event. A touchdown state is reduced to the 11
numbers that the next stride depends on (horizontal translation dropped, the
stance foot at x = 0; leg A in stance):

    r = [y_hip, theta_st, psi_st, theta_sw, psi_sw, xdot_hip, ydot_hip,
         thetadot_st, psidot_st, thetadot_sw, psidot_sw]

``stride_map(params, run)(r)`` walks one cycle from r (``walk(..., start=)``,
``max_cycles = 1``: the walk ends exactly at the next touchdown, the event
state of ``afcjax.sim.events``) and mirrors the legs back, so a period-1 gait
is a fixed point r* = P(r*). ``fixed_point`` finds it by Newton's method on
P(r) - r with J = dP/dr from ``jax.jacfwd``; the Floquet multipliers are the
eigenvalues of J at r*. The gait is locally stable when every |multiplier| < 1
(beyond the paper, which has no stability analysis).

A policy with memory (the AFC) is part of the loop: its continuous memory
(dotted paths into the pair (command, policy_state), ``AFC_MEMORY``) is appended
to r, so the map is that of the closed loop, robot plus controller. For the AFC
these are the commanded x_fc of the next cycle and the relaxation's last
model-level x_fc (m). Its lambda and its tracking offset x_fc - x_f are computed
anew from every cycle's record, and its no-root counter is an integer, so none
of them is a state of the map.
"""
from __future__ import annotations

from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp

from afcjax.physics import kinematics as kin
from afcjax.sim import status as st
from afcjax.sim.types import RunConfig, WalkParams
from afcjax.sim.walk import walk
from afcjax.tune.space import leaf_at, replace_at

STATE_NAMES = ("y_hip", "theta_st", "psi_st", "theta_sw", "psi_sw", "xdot_hip", "ydot_hip",
               "thetadot_st", "psidot_st", "thetadot_sw", "psidot_sw")
N_ROBOT = len(STATE_NAMES)


def reduce(q, qd, stance: int):
    """The reduced state r (11,) of (q, qd) with leg ``stance`` (0 = A, 1 = B) in stance."""
    st_, sw = (slice(2, 4), slice(4, 6)) if stance == kin.LEG_A else (slice(4, 6), slice(2, 4))
    return jnp.concatenate([q[1:2], q[st_], q[sw], qd[0:2], qd[st_], qd[sw]])


def expand(robot, r):
    """(q, qd) with leg A in stance, its foot at x = 0, from the reduced state r."""
    q = jnp.concatenate([jnp.zeros(1, r.dtype), r[0:5]])
    q = q.at[0].set(-kin.foot_positions(robot, q)[kin.LEG_A, 0])
    return q, jnp.concatenate([r[5:7], r[7:11]])


AFC_MEMORY = ("command.final_com_x", "policy_state.final_x")


class Memory(NamedTuple):
    """What a controller carries from one touchdown to the next (the root of the ``memory`` paths)."""

    command: object
    policy_state: object


def memory_of(memory: tuple[str, ...], command, policy_state):
    """The controller's memory (len(memory),) at the given paths of (command, policy_state)."""
    root = Memory(command, policy_state)
    return jnp.stack([jnp.asarray(leaf_at(root, path.split("."), path)) for path in memory]) if memory else jnp.zeros(0)


def stride_map(params: WalkParams, run: RunConfig, memory: tuple[str, ...] = ()) -> Callable:
    """r -> (P(r), status of the stride); r is (11 + len(memory),): the reduced robot state, then the
    controller's memory at the paths ``memory`` (``AFC_MEMORY`` for the AFC, () for the fixed gait).
    ``run.max_cycles`` must be 1."""
    if run.max_cycles != 1:
        raise ValueError(f"stride_map needs a RunConfig with max_cycles = 1; got {run.max_cycles}")
    template = Memory(*run.policy.init(params))

    def one(r):
        q, qd = expand(params.robot, r[:N_ROBOT])
        root = template
        for i, path in enumerate(memory):
            root = replace_at(root, path.split("."), r[N_ROBOT + i])
        result = walk(params, run, start=(q, qd, root.command, root.policy_state))
        after = memory_of(memory, result.command, result.policy_state).astype(r.dtype)
        return jnp.concatenate([reduce(result.q, result.qd, kin.LEG_B), after]), result.status

    return one


class FixedPoint(NamedTuple):
    """Newton's result: r* (n,), the residual |P(r*) - r*| (inf-norm), J (n, n) at r*, its
    eigenvalues (the Floquet multipliers, complex), the largest |multiplier|, and whether every
    Newton stride completed."""

    state: jax.Array
    residual: jax.Array
    jacobian: jax.Array
    multipliers: jax.Array
    largest: jax.Array
    ok: jax.Array


def fixed_point(params: WalkParams, run: RunConfig, r0, iterations: int = 8, max_step: float = 1.0,
                memory: tuple[str, ...] = ()) -> FixedPoint:
    """Damped Newton on P(r) - r from r0: a fixed number of iterations (jittable; vmap over grounds),
    each step scaled down to at most ``max_step`` in every component (m, rad, m/s, rad/s)."""
    P = stride_map(params, run, memory)

    def with_aux(x):
        value, code = P(x)
        return value, (value, code)

    def with_jacobian(r):
        jac, (value, code) = jax.jacfwd(with_aux, has_aux=True)(r)
        return value, code, jac

    def newton(carry, _):
        r, ok = carry
        value, code, jac = with_jacobian(r)
        step = jnp.linalg.solve(jac - jnp.eye(r.shape[0], dtype=r.dtype), value - r)
        step = step * jnp.minimum(1.0, max_step / jnp.maximum(jnp.max(jnp.abs(step)), 1e-30))
        ok = ok & (code == st.COMPLETED)
        return (jnp.where(ok, r - step, r), ok), None

    (r, ok), _ = jax.lax.scan(newton, (r0, jnp.bool_(True)), None, length=iterations)
    value, code, jac = with_jacobian(r)
    multipliers = jnp.linalg.eigvals(jac)
    return FixedPoint(r, jnp.max(jnp.abs(value - r)), jac, multipliers, jnp.max(jnp.abs(multipliers)),
                      ok & (code == st.COMPLETED))


def iterate(params: WalkParams, run: RunConfig, r0, strides: int, memory: tuple[str, ...] = ()):
    """(strides + 1, 11 + len(memory)) states r0, P(r0), P(P(r0)), ... (a perturbed walk, stride by stride)."""
    P = stride_map(params, run, memory)

    def body(r, _):
        nxt = P(r)[0]
        return nxt, nxt

    return jnp.concatenate([r0[None], jax.lax.scan(body, r0, None, length=strides)[1]])
