"""Structure of arrays by transformation: a function re-traced with its small arrays split into scalars.

``unrolled(fn)`` evaluates ``fn``, a function of one instance, with every array of 2..``MAX_ELEMENTS``
entries held as its entries, one scalar each. Under ``jax.vmap`` each entry is then its own batch-wide
array (structure of arrays, issue 16 item 2) instead of a column of a (B, n) array. Arguments and results may
hold ``Unrolled`` leaves: an array kept as its entries, a PyTree of scalars, so that ``vmap``, ``lax.scan``
and ``lax.cond`` carry it as n arrays. A loop that carries its state ``Unrolled`` (``split_small`` before,
``join`` after) and steps it with ``unrolled(step)`` stacks nothing inside its body.

**Why a transformation and not a second implementation.** The package's physics is written with small
vectors and matrices (``jnp.stack``, products, slices), which runs fast without a batch: few and larger
kernels. At a CPU batch of a few hundred walks per device, XLA:CPU evaluates that formulation's
concatenations one element at a time and recomputes their fused producers for every element
(benchmarks/RESULTS.md, sessions 13, 16 and 17); there the same arithmetic on separate scalars is faster.
Written by hand, the scalar form was a second copy of the physics (``benchmarks/prototypes/unrolled_state.diff``).
Here it is derived from the one source at trace time, so both layouts compute the same operations.

**How.** ``fn`` is traced to a jaxpr at the instance's shapes. An interpreter then evaluates the jaxpr. Its
values are either ordinary arrays ("plain") or NumPy object arrays of scalars ("split"):

- an operation with only plain inputs is bound as it is, so large arrays such as a terrain's units stay
  arrays, and so do index computations; with only known inputs it is evaluated at trace time;
- an element-wise operation on split values is bound once per entry (broadcasting size-1 dimensions as
  ``lax`` does);
- data movement only rearranges the scalars: slice, squeeze, reshape, broadcast, transpose, concatenate,
  stack, unstack (what ``a, b = array`` traces to from jax 0.11 on), and gather, scatter, dynamic slices and
  pads whose indices are known at trace time. The map of positions is found by applying the operation to an
  integer array of positions;
- ``dot_general`` and the ``reduce_*`` sums, products, maxima and minima are written out entry by entry,
  as left-to-right sums in index order;
- calls (``jit``, ``custom_jvp_call``, ``custom_vjp_call``) are evaluated through their bodies. A
  ``jax.custom_jvp`` rule inside ``fn`` is therefore not used: derivatives of the result are those of the
  rule's primal implementation (for ``afcjax.physics.trig``'s sine and cosine, the same to rounding);
- data movement indexed by values known only at run time (a leg's row of a 2x2 matrix, a ground unit) is
  a selection among the entries each result entry can be (``afcjax._split.move_by_cases``), when the data has at most
  ``MAX_ELEMENTS`` entries;
- an operation on an empty array (a ground without potholes) that has an empty result is not computed, and
  a reduction of one is its identity, known at trace time;
- anything else (loops, indexing at run time into more entries) gets its split inputs stacked back into
  arrays and is bound as it is ("fallback", counted in ``fallback_counts`` at trace time).

**One value, one computation.** XLA:CPU fuses an element-wise producer into each of its consumers and,
when they are separate kernels, computes it once per consumer. Among scalars nearly every consumer is a
separate kernel, so a shared intermediate (a Jacobian entry, a contact impulse) would be recomputed many
times over: in the physics step, the six velocity updates each recomputed the contact solve. So every
floating-point value that the jaxpr uses more than once is divided by a traced one (``1 + 0 * x``, with x
one of the split inputs made finite). The division is exact, so values and derivatives do not change, and
XLA does not duplicate a division into its consumers: the value is computed once. This made the unrolled
physics step about 3x faster at 512 walks per CPU device (3.0-3.5e6 -> 1.01e7 steps/s; benchmarks/RESULTS.md,
session 18).

The results equal ``fn``'s up to the order of the sums in ``dot_general`` and the reductions. Used by
``afcjax.sim.walk.walk_batch`` for large CPU batches (``walk.vector_batch``) and by ``afcjax.fused`` for
the body of a GPU kernel (without the divisions: ``unrolled(fn, computed_once=False)``), where a value with
only its entries as (block,) vectors is what Triton can hold.
"""
from __future__ import annotations

import collections
from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np
from jax.extend import core as jcore

from afcjax._split import (Split, as_plain, as_split, bind, concrete, dot_general, elementwise, move, move_by_cases,
                           objects, reduce)

MAX_ELEMENTS = 16  # arrays of 2..MAX_ELEMENTS entries are split: state vectors, 4x4 contact matrices, ...

_ELEMENTWISE = frozenset("""
    abs acos acosh add add_any and asin asinh atan atan2 atanh cbrt ceil clamp conj convert_element_type copy
    copy_p cos cosh div eq erf erf_inv erfc exp exp2 expm1 floor ge gt imag integer_pow is_finite le lgamma
    log log1p logistic lt max min mul ne neg nextafter not or pow real reduce_precision rem round rsqrt
    select_n shift_left shift_right_arithmetic shift_right_logical sign sin sinh sqrt square stop_gradient
    sub tan tanh xor
""".split())
_REDUCTIONS = {"reduce_sum": jax.lax.add, "reduce_max": jax.lax.max, "reduce_min": jax.lax.min,
               "reduce_or": jax.lax.bitwise_or, "reduce_and": jax.lax.bitwise_and, "reduce_prod": jax.lax.mul}
# data movement: the operands that carry data (None: all); the others are indices, which must be known
_DATA_OPERANDS = {
    "slice": (0,), "squeeze": (0,), "reshape": (0,), "broadcast_in_dim": (0,), "expand_dims": (0,),
    "transpose": (0,), "rev": (0,), "concatenate": None, "stack": None, "unstack": (0,), "pad": (0, 1),
    "gather": (0,), "dynamic_slice": (0,), "dynamic_update_slice": (0, 1), "scatter": (0, 2), "copy": (0,),
    "copy_p": (0,),
}
_CALLS = {"jit": "jaxpr", "pjit": "jaxpr", "closed_call": "call_jaxpr", "core_call": "call_jaxpr",
          "custom_jvp_call": "call_jaxpr", "custom_vjp_call": "call_jaxpr", "custom_vjp_call_jaxpr": "fun_jaxpr",
          "remat": "jaxpr", "checkpoint": "jaxpr"}

fallback_counts: collections.Counter = collections.Counter()  # primitive name -> split inputs stacked (trace time)


@jax.tree_util.register_pytree_node_class
class Unrolled:
    """An array of shape ``shape`` held as its entries (row-major), one scalar leaf each."""

    def __init__(self, shape: tuple, entries: tuple):
        self.shape, self.entries = tuple(shape), tuple(entries)

    def tree_flatten(self):
        return self.entries, self.shape

    @classmethod
    def tree_unflatten(cls, shape, entries):
        return cls(shape, entries)

    @classmethod
    def of(cls, x) -> "Unrolled":
        """``x`` (an array of one instance) as its entries."""
        flat = jnp.asarray(x).reshape(-1)
        return cls(jnp.shape(x), tuple(flat[i] for i in range(flat.shape[0])))

    def array(self):
        """The entries stacked back into one array of ``shape``."""
        return jnp.stack(self.entries).reshape(self.shape)


def _is_unrolled(x) -> bool:
    return isinstance(x, Unrolled)


def split_small(tree):
    """``tree`` (one instance) with every array leaf of 2..``MAX_ELEMENTS`` entries as ``Unrolled``."""
    return jax.tree.map(lambda x: Unrolled.of(x) if 1 < np.size(x) <= MAX_ELEMENTS else x, tree)


def join(tree):
    """``tree`` (one instance) with every ``Unrolled`` leaf stacked back into an array."""
    return jax.tree.map(lambda x: x.array() if _is_unrolled(x) else x, tree, is_leaf=_is_unrolled)


def unrolled(fn: Callable, computed_once: bool = True) -> Callable:
    """``fn`` evaluated on split arrays (module docstring). The returned function takes and returns PyTrees
    that may hold ``Unrolled`` leaves; its results of 2..``MAX_ELEMENTS`` entries are ``Unrolled``, the others
    arrays. For one instance: apply ``jax.vmap`` outside. ``computed_once=False`` leaves out the divisions
    that keep XLA from recomputing shared values (module docstring), for a compiler that computes every value
    once anyway: the body of one GPU kernel (``afcjax.fused``)."""

    def wrapped(*args):
        leaves, treedef = jax.tree.flatten(args, is_leaf=_is_unrolled)
        avals = [jax.ShapeDtypeStruct(x.shape, jnp.result_type(*x.entries)) if _is_unrolled(x)
                 else jax.ShapeDtypeStruct(jnp.shape(x), jnp.result_type(x)) for x in leaves]
        closed, out_shapes = jax.make_jaxpr(lambda *xs: fn(*jax.tree.unflatten(treedef, xs)),
                                            return_shape=True)(*avals)
        values = [Split(objects(x.entries, x.shape)) if _is_unrolled(x) else x for x in leaves]
        outs = _Interpreter(values, computed_once).eval(closed.jaxpr, closed.consts, values)
        out_leaves, out_def = jax.tree.flatten(out_shapes)
        return jax.tree.unflatten(out_def, [_result(v, s.shape) for v, s in zip(outs, out_leaves)])

    return wrapped


def _result(value, shape):
    """An interpreter value as ``unrolled``'s result: ``Unrolled`` for 2..MAX_ELEMENTS entries, else an array."""
    if 1 < int(np.prod(shape)) <= MAX_ELEMENTS:
        return Unrolled(shape, tuple(as_split(value).a.reshape(-1)))
    return jnp.asarray(as_plain(value)).reshape(shape)


class _Interpreter:
    """Evaluates a jaxpr on plain and split values (module docstring); holds the traced one by which
    shared values are divided."""

    def __init__(self, inputs, computed_once: bool = True):
        traced = (e for v in inputs if isinstance(v, Split) for e in v.a.reshape(-1)
                  if not concrete(e) and jnp.issubdtype(e.dtype, jnp.floating))
        first = next(traced, None) if computed_once else None
        self.one = None if first is None else jnp.where(jnp.isfinite(first), first, 0) * 0 + 1
        self.ones: dict = {}  # dtype -> the one in that dtype
        self.kept: dict = {}  # id of a scalar computed once -> the scalar (kept alive, so ids stay unique)

    def eval(self, jaxpr, consts, args) -> list:
        env: dict = dict(zip(jaxpr.constvars, consts))
        env.update(zip(jaxpr.invars, args))
        read = lambda v: v.val if isinstance(v, jcore.Literal) else env[v]
        uses = collections.Counter()
        for e in jaxpr.eqns:
            for v in e.invars:
                if not isinstance(v, jcore.Literal):
                    uses[v] += 2 if e.primitive.name == "broadcast_in_dim" else 1
        uses.update(v for v in jaxpr.outvars if not isinstance(v, jcore.Literal))
        for eqn in jaxpr.eqns:
            outs = self.apply(eqn, [read(v) for v in eqn.invars])
            for v, x in zip(eqn.outvars, outs):
                if isinstance(x, Split) and x.a.size == 0:  # nothing to split: an empty array
                    x = jnp.zeros(v.aval.shape, v.aval.dtype)
                elif isinstance(x, Split) and uses[v] > 1 and eqn.primitive.name not in _DATA_OPERANDS:
                    x = self.computed_once(x)
                env[v] = x
        return [read(v) for v in jaxpr.outvars]

    def computed_once(self, x: Split) -> Split:
        """``x`` with each of its floating-point scalars divided by the traced one (module docstring)."""
        if self.one is None:
            return x
        out = []
        for e in x.a.reshape(-1):
            if not concrete(e) and jnp.issubdtype(e.dtype, jnp.floating) and id(e) not in self.kept:
                one = self.ones.setdefault(e.dtype, self.one.astype(e.dtype))
                e = e / one
                self.kept[id(e)] = e
            out.append(e)
        return Split(objects(out, x.a.shape))

    def apply(self, eqn, ins) -> list:
        prim, params, name = eqn.primitive, eqn.params, eqn.primitive.name
        if name in _CALLS and _CALLS[name] in params:
            sub = params[_CALLS[name]]
            jaxpr, consts = (sub.jaxpr, sub.consts) if hasattr(sub, "consts") else (sub, ())
            return self.eval(jaxpr, consts, ins)
        if any(not isinstance(x, Split) and 0 in np.shape(x) for x in ins):  # an empty operand: nothing to split
            if all(0 in v.aval.shape for v in eqn.outvars):  # nor to compute (e.g. a comparison with no potholes)
                return [jnp.zeros(v.aval.shape, v.aval.dtype) for v in eqn.outvars]
            if name in _REDUCTIONS:  # of nothing: the identity, known at trace time
                return bind(prim, params, [np.zeros(np.shape(ins[0]), jnp.result_type(ins[0]))])
            return bind(prim, params, [as_plain(x) for x in ins])
        if not any(isinstance(x, Split) for x in ins):
            return bind(prim, params, ins)
        if name in _ELEMENTWISE:
            return elementwise(prim, params, ins)
        if name in _REDUCTIONS:
            return [reduce(_REDUCTIONS[name], as_split(ins[0]).a, params["axes"])]
        if name == "dot_general":
            return [dot_general(as_split(ins[0]).a, as_split(ins[1]).a, params["dimension_numbers"],
                                eqn.outvars[0].aval.dtype)]
        if name in _DATA_OPERANDS:
            data = _DATA_OPERANDS[name] or tuple(range(len(ins)))
            if all(concrete(x) for i, x in enumerate(ins) if i not in data):
                return move(prim, params, ins, data, [v.aval.shape for v in eqn.outvars])
            moved = move_by_cases(prim, params, ins, data, eqn.outvars[0].aval.shape, MAX_ELEMENTS)
            if moved is not None:
                return [moved]
        if any(isinstance(x, Split) and x.a.ndim for x in ins):  # a scalar is passed as it is: no stack
            fallback_counts[name] += 1
        return bind(prim, params, [as_plain(x) for x in ins])
