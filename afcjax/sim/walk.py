"""The walking loop: a fixed-length ``lax.scan`` over integration steps.

``walk`` simulates one walk and ``walk_batch`` a batch, with one loop
(``_simulate``) over the per-walk stages of ``afcjax.sim.stages``: for a
batch each stage runs under ``jax.vmap``, and the loop's branches are taken
at the batch level (``Walks``). Events are handled inside the scan with fixed shapes:

- touchdown: the swing foot crosses the ground surface (y = 0 over supported
  ground) after mid-swing (phase > 0.5). The crossing is located inside the
  step on the C^1 cubic Hermite dense output of the trajectory
  (``afcjax.sim.events``): fraction theta of the step, event state (q_e, qd_e)
  and time t_e. The walk restarts there: the cycle record is taken at the
  event state, the legs swap, and the following steps run from (q_e, qd_e) on
  a grid that starts at t_e, with the new cycle's controller. So the
  controller switches exactly at the event, and a touchdown that moves across
  a step boundary moves the walk C^1 (not only continuously): whole walks are
  differentiable in every parameter with the smooth contact model
  (docs/model.md section 8). The event iteration advances by theta dt.
- falls: status codes (``afcjax.status``); the state freezes at the first
  non-RUNNING code.

One scan iteration is ``_advance``; the static run settings are one ``RunConfig``.
"""
from __future__ import annotations

import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp

from afcjax import unroll
from afcjax.fused import fused_scan
from afcjax.physics import kinematics as kin
from afcjax.physics import trig
from afcjax.sim import status as st
from afcjax.sim.records import UNWRITTEN_SLOTS, WalkResult, unpack_records
from afcjax.sim.reporting import report
from afcjax.sim.stages import (WalkCarry, book_touchdown, carry_time, init_carry, next_carry, no_touchdown, status_of,
                               step_and_detect)
from afcjax.sim.types import RunConfig, WalkParams
from afcjax.validation import ParameterError


class Walks(NamedTuple):
    """How the loop maps its per-walk stages: over one walk (``batched=False``: each stage as written) or
    over a batch with a leading axis on every leaf (``batched=True``: each stage under ``jax.vmap``, and
    the branches of the loop decided at the batch level, ``_advance``). ``unrolled=True`` (a batch only):
    inside a chunk the carry's small arrays are held as their entries and the stages of one iteration run
    as ``afcjax.unroll.unrolled`` (structure of arrays: twelve (B,) arrays for q and qd instead of two (B, 6)
    ones). ``fused=True`` (a batch only): each chunk's ordinary steps run in GPU kernels (``_fused_chunk``)."""

    batched: bool
    unrolled: bool = False
    fused: bool = False

    def map(self, fn):
        """``fn`` (one walk) over the walks, outside the chunk loop."""
        return jax.vmap(fn) if self.batched else fn

    def map_step(self, fn):
        """``fn`` (one walk) over the walks inside the chunk loop, on the carry's layout there."""
        return jax.vmap(unroll.unrolled(fn)) if self.unrolled else self.map(fn)

    def any(self, flags):
        return jnp.any(flags) if self.batched else flags


def _running(c: WalkCarry, target):
    """The walk is running and below ``target`` full steps: it takes this chunk's next iteration."""
    return (c.status == st.RUNNING) & (c.step < target)


def _accepted(params: WalkParams, run: RunConfig, c: WalkCarry, new, tau, landing: bool) -> WalkCarry:
    """The next carry of one walk if its step is an ordinary one (``landing`` False) or a touchdown (True)."""
    flag = jnp.asarray(landing)
    event = book_touchdown(params, run, c, new) if landing else no_touchdown(run, c, new)
    return next_carry(run, c, new, tau, flag, event, status_of(params, run, c, event, flag))


def _advance(params: WalkParams, run: RunConfig, c: WalkCarry, target, walks: Walks, active=True) -> WalkCarry:
    """One scan iteration: one controller evaluation and one physics step for each walk that is running,
    below ``target`` full steps and ``active`` (the others keep their carry).

    The step is first accepted as an ordinary one (``no_touchdown``), which changes only the motion fields
    of the carry. A walk whose swing foot lands in it advances only to the event inside the step instead,
    where the event is booked (``book_touchdown``: record, policy update, leg swap); that branch runs only
    in iterations where some walk lands, and a landing with every record slot full waits in place for the
    next chunk (whose flush empties the slots). For a batch the branch is taken at the batch level: one
    ``lax.cond`` for the whole batch, then a per-walk select, instead of ``jax.vmap`` of a cond, which
    would run both branches in every step.
    """
    tau, new, touchdown = walks.map_step(lambda p, cc: step_and_detect(p, run, cc))(params, c)
    accepted = lambda landing: walks.map_step(lambda p, cc, nn, t: _accepted(p, run, cc, nn, t, landing))(
        params, c, new, tau)
    running = active & _running(c, target)
    lands = running & touchdown & (c.n_unwritten < UNWRITTEN_SLOTS)
    moved = walks.map_step(_hold)(running & ~touchdown, accepted(False), c)
    landed = lambda m: walks.map_step(_hold)(lands, accepted(True), m)
    return jax.lax.cond(walks.any(lands), landed, lambda m: m, moved)


def _ordinary(run: RunConfig, budget: int, fixed, state):
    """One iteration of one walk inside a fused kernel (``_fused_chunk``): ``((carry, used), stop)``, an
    ordinary step, or a stop where the walk needs what the kernel leaves to XLA (a touchdown: the event and
    its bookkeeping) or is done with this chunk (not running, at ``target``, or out of the chunk's
    ``budget`` of iterations; ``used`` counts them)."""
    params, target = fixed
    c, used = state
    tau, new, touchdown = step_and_detect(params, run, c)
    moved = _accepted(params, run, c, new, tau, landing=False)
    moved = moved._replace(records=c.records, unwritten=c.unwritten, unwritten_rows=c.unwritten_rows,
                           n_unwritten=c.n_unwritten)  # an ordinary step writes no record: kept out of the kernel
    going = _running(c, target) & (used < budget)
    return (moved, used + 1), ~going | touchdown


def _fused_chunk(params: WalkParams, run: RunConfig, c: WalkCarry, target, budget: int) -> WalkCarry:
    """A chunk's ``budget`` iterations of a batch with the ordinary steps in GPU kernels (``afcjax.fused``).

    Each walk takes ordinary steps in a kernel until it needs a touchdown, reaches ``target`` or stops
    running; then the walks that stopped at a touchdown take their iteration in XLA (``_advance``: the
    event, its record and the policy update, or an ordinary step if XLA's rounding finds no touchdown),
    and the kernel continues. A chunk has at most ``UNWRITTEN_SLOTS`` landings (the slots), so
    ``UNWRITTEN_SLOTS + 1`` kernel rounds give every walk the iterations it would take in ``_advance``'s
    loop; a touchdown found after its last round waits for the next chunk, as one with full slots does.
    """
    fixed = (params, jnp.broadcast_to(target, c.step.shape))

    def book(state):
        c, used, pending = state
        c = _advance(params, run, c, target, Walks(batched=True), active=pending)
        return c, used + pending.astype(used.dtype)

    def kernel_round(state, last):
        (c, used), stopped = fused_scan(functools.partial(_ordinary, run, budget), fixed, state, budget, stops=True)
        pending = stopped & ~last & _running(c, target) & (used < budget)
        return jax.lax.cond(jnp.any(pending), book, lambda s: s[:2], (c, used, pending)), None

    last = jnp.arange(UNWRITTEN_SLOTS + 1) == UNWRITTEN_SLOTS  # one loop: the kernel is compiled once
    return jax.lax.scan(kernel_round, (c, jnp.zeros_like(c.step)), last)[0][0]


def _hold(active, new: WalkCarry, old: WalkCarry) -> WalkCarry:
    """``new`` where the walk is ``active``, else ``old``; the record buffer stays the old one (``_advance``
    leaves it alone: no per-step select of it). Leaves that ``new`` passes through from ``old`` cost no
    select (XLA folds ``where(p, x, x)``)."""
    held = jax.tree.map(lambda a, b: jnp.where(active, a, b), new._replace(records=()), old._replace(records=()))
    return held._replace(records=old.records)


def _flush(max_cycles: int, c: WalkCarry) -> WalkCarry:
    """Write a chunk's finished rows into the record buffer and empty the slots."""
    return c._replace(
        records=c.records.at[c.unwritten_rows].set(c.unwritten, mode="drop"),
        unwritten_rows=jnp.full(UNWRITTEN_SLOTS, max_cycles, jnp.int32),
        n_unwritten=jnp.int32(0),
    )


def _result(params: WalkParams, run: RunConfig, init: WalkCarry, carry: WalkCarry) -> WalkResult:
    """The ``WalkResult`` of one walk from its first and last carry (a walk still running is out of time);
    the trajectory samples are added by ``_simulate``."""
    final_status = jnp.where(carry.status == st.RUNNING, jnp.int32(st.TIMEOUT), carry.status)
    com_x = lambda q: kin.com_position(params.robot, q)[0]
    return WalkResult(
        status=final_status,
        cycles=carry.cycle,
        time=carry_time(run, carry),
        records=unpack_records(carry.records),
        q=carry.q,
        qd=carry.qd,
        max_penetration=carry.max_penetration,
        trajectory=None,
        actuator_work=carry.actuator_work,
        distance=com_x(carry.q) - com_x(init.q),
        command=carry.command,
        policy_state=carry.policy_state,
    )


def _simulate(params: WalkParams, run: RunConfig, start, walks: Walks) -> WalkResult:
    """The chunked loop of ``walk`` (one walk) and ``walk_batch`` (a batch), one implementation."""
    max_cycles, dt = run.max_cycles, run.sim.dt
    chunk = run.trajectory_every if run.trajectory_every > 0 else 250
    n_chunks = max(1, math.ceil(run.max_time / dt / chunk))
    advance = jax.checkpoint(_advance, static_argnums=(1, 4))  # reverse mode keeps only the carries

    def run_chunk(carry: WalkCarry, target) -> WalkCarry:
        def body(c, _):
            return advance(params, run, c, target, walks), None

        if walks.fused:
            c = _fused_chunk(params, run, carry, target, chunk + 1)
        else:
            if walks.unrolled:  # the stacks are here, outside the loop, never inside its body
                carry = jax.vmap(unroll.split_small)(carry)
            c = jax.lax.scan(body, carry, None, length=chunk + 1)[0]
            if walks.unrolled:
                c = jax.vmap(unroll.join)(c)
        return walks.map(lambda cc: _flush(max_cycles, cc))(c)

    def frame(carry: WalkCarry, index):
        target = (index + 1) * chunk
        carry = jax.lax.cond(walks.any(carry.status == st.RUNNING), jax.checkpoint(run_chunk), lambda c, _: c,
                             carry, target)
        sample = (walks.map(lambda c: carry_time(run, c))(carry), carry.q, carry.qd) if run.trajectory_every > 0 else None
        if run.report_progress:
            jax.debug.callback(report, index + 1, n_chunks)
        return carry, sample

    if start is None:
        init = walks.map(lambda p: init_carry(p, run))(params)
    else:
        init = walks.map(lambda p, s: init_carry(p, run, s))(params, start)
    carry, samples = jax.lax.scan(frame, init, jnp.arange(n_chunks, dtype=jnp.int32))
    if walks.batched and samples is not None:  # (chunks, walks, ...) -> (walks, chunks, ...), as vmap gives
        samples = jax.tree.map(lambda x: jnp.swapaxes(x, 0, 1), samples)
    result = walks.map(lambda p, i, c: _result(p, run, i, c))(params, init, carry)
    return result._replace(trajectory=samples)


def vector_batch(params: WalkParams) -> bool:
    """Whether a batch is traced for the CPU's vector units: sine and cosine as vectorising polynomials
    (``afcjax.physics.trig``) and the loop on split arrays (``Walks.unrolled``, ``afcjax.unroll``). For
    float32 batches of at least ``trig.POLYNOMIAL_MIN_BATCH`` walks (on this device) compiled for the CPU."""
    leaf = jax.tree.leaves(params)[0]
    return jax.default_backend() == "cpu" and leaf.dtype == jnp.float32 and leaf.shape[0] >= trig.POLYNOMIAL_MIN_BATCH


def walk(params: WalkParams, run: RunConfig = RunConfig(), start=None) -> WalkResult:
    """Simulate one walk of up to ``run.max_cycles`` cycles or ``run.max_time`` seconds.

    Pure and jittable (``run`` is static). With ``run.trajectory_every = n > 0``
    the result holds (t, q, qd) every n steps. A walk that reaches
    ``max_time`` before ``max_cycles`` ends with status TIMEOUT. ``start`` = (q, qd) or (q, qd, command,
    policy_state): a touchdown state with leg A in stance to start from instead of ``initial_state``, and
    optionally the controller's command and memory (``afcjax.tune.floquet``; else ``run.policy.init``).

    The scan runs in chunks of n (or 250) full steps, each chunk n + 1
    iterations (one spare for a touchdown's partial step); a chunk with two
    touchdowns hands its last step to the next chunk, and one whose record
    slots (``UNWRITTEN_SLOTS``) are full holds its next touchdown and the
    remaining steps for the next chunk (records are written per chunk).
    """
    if run.fused_kernels:
        raise ParameterError("fused_kernels: the fused kernels run batches (walk_batch, simulate_batch), not one walk")
    return _simulate(params, run, start, Walks(batched=False))


def walk_batch(params: WalkParams, run: RunConfig = RunConfig(), start=None) -> WalkResult:
    """``jax.vmap(walk)`` over the leading axis of every leaf of ``params`` (and of ``start``), each walk the
    same as alone (to rounding), but with the loop's branches taken at the batch level: the touchdown
    bookkeeping (event location, record, policy update) runs only in the steps where some walk of the
    batch lands, instead of in every step as ``vmap`` of ``walk``'s cond would, and a chunk runs only
    while some walk is running. A float32 batch of at least ``trig.POLYNOMIAL_MIN_BATCH`` walks on the CPU
    (``vector_batch``) evaluates sine and cosine as vectorising polynomials (``afcjax.physics.trig``) and
    runs its loop on split arrays (``afcjax.unroll``), so its walks differ from the same walks alone by
    rounding. With ``run.fused_kernels`` each chunk's ordinary steps run in GPU kernels (``_fused_chunk``),
    the same walks to rounding. Benchmarks: benchmarks/RESULTS.md (sessions 11, 13 and 18)."""
    vector = vector_batch(params)
    with trig.polynomial(vector):
        walks = Walks(batched=True, unrolled=vector and not run.fused_kernels, fused=run.fused_kernels)
        return _simulate(params, run, start, walks)
