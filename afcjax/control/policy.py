"""High-level policies: per-cycle commands for the low-level gait.

A policy is a static (hashable) object with two pure methods::

    init(params) -> (Command, state)             # command for cycle 0, initial policy state
    update(params, state, record) -> (Command, state)   # at each touchdown

``record`` is the ``CycleRecord`` of the cycle that just ended (one row, all
scalars); ``params`` is the whole ``WalkParams`` PyTree, so a policy's own
parameters live in ``params.policy``. Methods run inside the jitted walk loop
and must use traced values only. The AFC and pothole strategies implement the
same interface.
"""
from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple, Protocol, runtime_checkable

import jax.numpy as jnp


class Command(NamedTuple):
    """One cycle's command: step length L_S (m), final CoM position x_fc (m),
    desired end velocity u_fd (m/s, informative for policies that have one),
    identified dissipation ratio lam (policies that identify it, else 0), a
    policy status code (0 = ok, otherwise the walk stops with POLICY_FAILURE),
    and ``no_root``: 1.0 when the policy's model had no real solution for this
    cycle and it took the nearest feasible x_fc instead (0.0 otherwise)."""

    step_length: Any
    final_com_x: Any
    desired_speed: Any
    dissipation_ratio: Any
    status: Any
    no_root: Any


@runtime_checkable
class Policy(Protocol):
    """What the walking loop needs of a high-level policy (module docstring). Implementations are
    hashable (frozen dataclasses): a policy is a static argument of the compiled walk."""

    def init(self, params) -> tuple[Command, Any]: ...

    def update(self, params, state, record) -> tuple[Command, Any]: ...


@dataclasses.dataclass(frozen=True)
class FixedGait:
    """The nominal gait: every cycle uses ``gait.step_length`` and ``gait.final_com_x``."""

    def _command(self, params):
        g = params.gait
        zero = jnp.zeros_like(jnp.asarray(g.step_length))
        return Command(
            step_length=jnp.asarray(g.step_length),
            final_com_x=jnp.asarray(g.final_com_x),
            desired_speed=zero,
            dissipation_ratio=zero,
            status=jnp.int32(0),
            no_root=zero,
        )

    def init(self, params):
        return self._command(params), ()

    def update(self, params, state, record):
        return self._command(params), state
