"""Many steps per GPU kernel, the state in registers: a Pallas kernel written from a one-instance step function.

``fused_scan(step, params, carry, n_steps)`` computes what

    jax.vmap(lambda p, c: lax.fori_loop(0, n_steps, lambda _, c: step(p, c), c))(params, carry)

computes (issue 16 item 3), as one Pallas kernel over blocks of ``block`` instances. Inside the kernel,
every per-instance array of 1..``unroll.MAX_ELEMENTS`` entries is held as its entries, one (block,) vector
each (``afcjax.unroll``, structure of arrays), and ``step`` runs as ``jax.vmap(unroll.unrolled(step))`` on
them: every operation is then element-wise on (block,) vectors, one instance per GPU thread, and the
``n_steps`` steps run in a loop inside the kernel, so the state is read from memory once and written once
instead of once per step. The kernel is compiled with Triton on a GPU and interpreted elsewhere
(``interpret=True``: the same kernel discharged to ordinary JAX operations, for tests on the CPU; not a
fast path).

Requirements on ``step(params, carry) -> carry`` (one instance; the carry's structure, shapes and dtypes
unchanged): every operation must be expressible on split values (``unroll``'s interpreter: element-wise,
products, reductions, data movement, indexing into arrays of up to ``MAX_ELEMENTS`` entries; a loop or a
``cond`` whose operands are scalars is kept as it is). Anything that would need stacked arrays (indexing at
run time into more entries, a loop carrying a small array) is rejected at trace time with the operations
named, since a Triton kernel cannot hold them. Per-instance leaves with more than ``MAX_ELEMENTS`` entries
are passed as (block, ...) tiles and must have power-of-two dimensions on a GPU. Only what changes is the
kernel's state: carry leaves that ``step`` returns as they came are left out of it, and inputs that no
result needs (a record buffer passed along) are left out of the kernel.

``stops=True`` lets an instance leave the loop early, ``step(params, carry) -> (carry, stop)``: the walking
loop's ordinary steps run this way until a walk's foot lands, and XLA takes the landing
(``afcjax.sim.walk._fused_chunk``, ``RunConfig.fused_kernels``).

The results equal the ``fori_loop``'s to rounding: the sums of ``dot_general`` and the reductions are
written out in index order, as ``unroll`` does (tests/test_fused.py: 1,000 random physics states; walks with
touchdowns, a fall and a NaN). A kernel has no derivative rule: this path is forward only.
"""
from __future__ import annotations

import math
from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp
from jax.experimental import pallas as pl
from jax.experimental.pallas import triton as pl_triton
from jax.extend import core as jcore

from afcjax import unroll

BLOCK = 128  # instances per kernel program: one per thread of 4 warps


class _Leaf(NamedTuple):
    """How one per-instance leaf travels through the kernel: as ``size`` (B,) columns ("split"), as one
    (B, ...) tile ("tile"), or not at all ("empty": no entries)."""

    kind: str
    shape: tuple
    dtype: Any

    @property
    def size(self) -> int:
        return math.prod(self.shape)

    @property
    def columns(self) -> range:
        """One per kernel operand of the leaf."""
        return range(self.size if self.kind == "split" else 1 if self.kind == "tile" else 0)


def _leaf(x) -> _Leaf:
    """How a per-instance leaf of ``x``'s shape (without the batch axis) travels."""
    shape, n = tuple(x.shape[1:]), math.prod(x.shape[1:])
    return _Leaf("empty" if n == 0 else "split" if n <= unroll.MAX_ELEMENTS else "tile", shape, x.dtype)


def _columns(x, leaf: _Leaf) -> list:
    """A batch leaf as the kernel's operands: (B,) columns if split, one (B, ...) tile, or nothing."""
    if leaf.kind == "split":
        flat = x.reshape(x.shape[0], leaf.size)
        return [flat[:, i] for i in range(leaf.size)]
    return [x] if leaf.kind == "tile" else []


def _instance(values, leaf: _Leaf, block: int):
    """A leaf of the block's instances from its loaded columns: ``Unrolled`` if split (``jax.vmap`` over it
    gives one instance per entry of each column), the tile, or zeros."""
    if leaf.kind == "split":
        return unroll.Unrolled(leaf.shape, tuple(values))
    return values[0] if leaf.kind == "tile" else jnp.zeros((block,) + leaf.shape, leaf.dtype)


def _entries(x, leaf: _Leaf) -> list:
    """The inverse of ``_instance`` on ``unrolled``'s results (split results come back ``Unrolled`` when
    they have 2.. entries and as arrays when they have one)."""
    if leaf.kind == "split":
        entries = x.entries if isinstance(x, unroll.Unrolled) else (x.reshape(x.shape[0]),)
        return [e.astype(leaf.dtype) for e in entries]
    return [x.astype(leaf.dtype)] if leaf.kind == "tile" else []


def _joined(columns, leaf: _Leaf, like):
    """Columns of one leaf as a (B, ...) array again (``like`` for an empty one)."""
    if leaf.kind == "split":
        return jnp.stack(columns, axis=1).reshape((-1,) + leaf.shape)
    return columns[0] if leaf.kind == "tile" else like


def _pruned(closed, outputs: list):
    """``closed`` restricted to the results ``outputs`` (indices): (a jaxpr of only the inputs those results
    use, and those inputs' indices). Equations no such result depends on are dropped, so an input that
    only they read (a record buffer the step passes along) never enters the kernel."""
    jaxpr = closed.jaxpr
    live = {v for v in (jaxpr.outvars[i] for i in outputs) if isinstance(v, jcore.Var)}
    eqns = []
    for eqn in reversed(jaxpr.eqns):
        if any(v in live for v in eqn.outvars):
            eqns.append(eqn)
            live.update(v for v in eqn.invars if isinstance(v, jcore.Var))
    used = [i for i, v in enumerate(jaxpr.invars) if v in live]
    info = jaxpr.debug_info
    info = info._replace(arg_names=tuple(info.arg_names[i] for i in used) if info.arg_names else None,
                         result_paths=tuple(info.result_paths[i] for i in outputs) if info.result_paths else None)
    pruned = jcore.Jaxpr(jaxpr.constvars, [jaxpr.invars[i] for i in used], [jaxpr.outvars[i] for i in outputs],
                         eqns[::-1], jaxpr.effects, info)
    return jcore.ClosedJaxpr(pruned, closed.consts), used


def fused_scan(step: Callable, params, carry, n_steps: int, *, stops: bool = False, block: int = BLOCK,
               interpret: bool | None = None):
    """``carry`` after ``n_steps`` applications of ``step(params, carry)``, for a batch, as one Pallas kernel.

    Args:
      step: one instance's step, ``step(params, carry) -> carry`` (module docstring for what it may hold);
        with ``stops``, ``step(params, carry) -> (carry, stop)``: an instance whose ``stop`` is true keeps
        the carry it had (that step's result is dropped) and takes no more steps.
      params: PyTree of arrays, leading axis B on every leaf: what stays fixed (model, ground, gains).
      carry: PyTree of arrays, leading axis B on every leaf: the state. Leaves that ``step`` returns as they
        came in stay out of the kernel's state, and leaves that no result needs stay out of it entirely.
      n_steps: steps per instance (static: the loop inside the kernel). With ``stops``, a block's loop ends
        as soon as all its instances have stopped.
      block: instances per kernel program (a power of two; the batch is padded to a multiple of it with
        copies of the first instance, whose results are dropped).
      interpret: run the kernel interpreted; default: on every backend but the GPU.

    Returns ``carry``'s structure after the steps; with ``stops``, ``(carry, stopped)``, ``stopped`` (B,)
    bool: the instances that stopped (before ``n_steps``).
    """
    batch = jax.tree.leaves(carry)[0].shape[0]
    if block <= 0 or block & (block - 1):
        raise ValueError(f"block: expected a power of two, got {block}")
    if interpret is None:
        interpret = jax.default_backend() != "gpu"
    padded = -(-batch // block) * block
    pad = lambda x: jnp.concatenate([x, jnp.broadcast_to(x[:1], (padded - batch,) + x.shape[1:])])
    p_leaves, c_leaves = jax.tree.leaves(params), jax.tree.leaves(carry)
    c_def, n_p = jax.tree.structure(carry), len(p_leaves)
    inputs = [pad(x) for x in p_leaves + c_leaves] if padded > batch else p_leaves + c_leaves
    leaves = [_leaf(x) for x in inputs]

    def flat_step(*xs):
        out = step(jax.tree.unflatten(jax.tree.structure(params), xs[:n_p]), jax.tree.unflatten(c_def, xs[n_p:]))
        new, stop = out if stops else (out, jnp.bool_(False))
        return (*jax.tree.leaves(new), stop)

    closed = jax.make_jaxpr(flat_step)(*[jax.ShapeDtypeStruct(x.shape[1:], x.dtype) for x in inputs])
    invars, outvars = closed.jaxpr.invars, closed.jaxpr.outvars
    state = [i for i in range(len(c_leaves)) if outvars[i] is not invars[n_p + i]]  # carry leaves that change
    pruned, used = _pruned(closed, state + [len(c_leaves)])
    state_in = [n_p + i for i in state]
    read = [i for i in used if i not in state_in]  # inputs the kernel only reads
    order = read + state_in  # the kernel's operands, by input index
    one = jax.vmap(unroll.unrolled(jcore.jaxpr_as_fun(pruned), computed_once=False))  # one kernel: computed once
    operands = [_columns(inputs[i], leaves[i]) for i in order]
    n_read = sum(len(o) for o in operands[:len(read)])
    n_state = sum(len(o) for o in operands[len(read):])

    def kernel(*refs):
        loaded = iter([r[...] for r in refs[:n_read]])
        fixed = {i: _instance([next(loaded) for _ in leaves[i].columns], leaves[i], block) for i in read}

        def advance(columns):
            it = iter(columns)
            values = {**fixed, **{i: _instance([next(it) for _ in leaves[i].columns], leaves[i], block)
                                  for i in state_in}}
            outs = one(*[values[i] for i in used])
            new = [c for i, x in zip(state, outs) for c in _entries(x, leaves[n_p + i])]
            return new, outs[-1]

        before = dict(unroll.fallback_counts)
        start = tuple(r[...] for r in refs[n_read:n_read + n_state])
        if stops:
            def body(loop):
                k, columns, stopped = loop
                new, stop = advance(columns)
                stopped = stopped | stop
                held = lambda a, b: jnp.where(stopped.reshape((-1,) + (1,) * (a.ndim - 1)), a, b)
                return k + 1, tuple(held(a, b) for a, b in zip(columns, new)), stopped
            going = lambda loop: (loop[0] < n_steps) & (jnp.sum((~loop[2]).astype(jnp.int32)) > 0)
            _, final, stopped = jax.lax.while_loop(going, body, (0, start, jnp.zeros(block, bool)))
            refs[-1][...] = stopped.astype(jnp.int32)
        else:
            final = jax.lax.fori_loop(0, n_steps, lambda _, columns: tuple(advance(columns)[0]), start)
        stacked = {k: n - before.get(k, 0) for k, n in unroll.fallback_counts.items() if n > before.get(k, 0)}
        if stacked:
            raise ValueError(f"fused_scan: step has operations that need stacked arrays (not in a kernel): {stacked}")
        for r, v in zip(refs[n_read + n_state:], final):
            r[...] = v

    flat = [c for o in operands for c in o]
    state_cols = flat[n_read:]
    out_shape = [jax.ShapeDtypeStruct(x.shape, x.dtype) for x in state_cols]
    if stops:
        out_shape.append(jax.ShapeDtypeStruct((padded,), jnp.int32))
    spec = lambda x: pl.BlockSpec((block,) + x.shape[1:], lambda i, nd=len(x.shape): (i,) + (0,) * (nd - 1))
    out = pl.pallas_call(
        kernel, grid=(padded // block,),
        in_specs=[spec(x) for x in flat], out_specs=[spec(x) for x in out_shape], out_shape=out_shape,
        interpret=interpret,
        compiler_params=None if interpret else pl_triton.CompilerParams(num_warps=max(1, block // 32), num_stages=1),
        name="fused_scan",
    )(*flat)
    it = iter(out)
    new_leaves = list(inputs[n_p:])
    for i in state:
        leaf = leaves[n_p + i]
        new_leaves[i] = _joined([next(it) for _ in leaf.columns], leaf, inputs[n_p + i])
    result = jax.tree.map(lambda x: x[:batch], jax.tree.unflatten(c_def, new_leaves))
    return (result, next(it)[:batch].astype(bool)) if stops else result

