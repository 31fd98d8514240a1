"""Split values and what each kind of operation does to them: the rules of ``afcjax.unroll``'s interpreter.

A split value is a NumPy object array whose entries are scalars (JAX tracers or known numbers), one per
entry of the array it stands for (``Split``). Element-wise operations are bound once per entry
(``elementwise``), sums and products written out (``reduce``, ``dot_general``), and data movement only
rearranges the entries (``move`` for indices known at trace time, ``move_by_cases`` for indices known at
run time). ``afcjax.unroll`` decides which rule an operation gets.
"""
from __future__ import annotations

import functools
import itertools

import jax
import jax.numpy as jnp
import numpy as np


class Split:
    """An interpreter value held as a NumPy object array of scalars."""

    __slots__ = ("a",)

    def __init__(self, a: np.ndarray):
        self.a = a


def objects(items, shape) -> np.ndarray:
    """A NumPy object array of ``shape`` holding ``items`` (row-major) as they are."""
    out = np.empty(len(items), dtype=object)
    for i, item in enumerate(items):
        out[i] = item
    return out.reshape(shape)


def concrete(value) -> bool:
    """Known at trace time (a NumPy or Python value, or a JAX array that is not a tracer)."""
    return isinstance(value, (np.ndarray, np.generic, int, float, bool)) or (
        isinstance(value, jax.Array) and not isinstance(value, jax.core.Tracer))


def as_split(value) -> Split:
    if isinstance(value, Split):
        return value
    x = np.asarray(value) if concrete(value) else value
    if np.ndim(x) == 0:
        return Split(objects([x], ()))
    flat = x.reshape(-1)
    return Split(objects([flat[i] for i in range(flat.shape[0])], np.shape(x)))


def as_plain(value):
    if not isinstance(value, Split):
        return value
    a = value.a
    if a.size == 1:  # one entry: reshaped, not stacked (a kernel may have no stack of one)
        return jnp.reshape(a.reshape(-1)[0], a.shape)
    return jnp.stack(list(a.reshape(-1))).reshape(a.shape)


def bind(prim, params, ins) -> list:
    """``prim`` on ``ins``, evaluated at trace time if every input is known (so constants stay known, e.g.
    scatter indices and the products of known entries)."""
    if all(concrete(x) for x in ins):
        with jax.ensure_compile_time_eval():
            out = prim.bind(*ins, **params)
    else:  # known scalars as NumPy scalars: literals of the traced program, not captured arrays
        out = prim.bind(*[np.asarray(x)[()] if concrete(x) and np.ndim(x) == 0 else x for x in ins], **params)
    return list(out) if prim.multiple_results else [out]


def elementwise(prim, params, ins) -> list:
    split = [as_split(x).a for x in ins]
    shape = np.broadcast_shapes(*[a.shape for a in split])  # lax broadcasts dimensions of size 1
    cols = [np.broadcast_to(a, shape).reshape(-1) for a in split]
    return [Split(objects([bind(prim, params, [c[i] for c in cols])[0] for i in range(int(np.prod(shape)))],
                            shape))]


def fold(op, terms):
    total = terms[0]
    for t in terms[1:]:
        total = op(total, t)
    return total


def reduce(op, a: np.ndarray, axes) -> Split:
    keep = [d for d in range(a.ndim) if d not in axes]
    moved = np.transpose(a, keep + sorted(axes))
    out_shape = moved.shape[:len(keep)]
    moved = moved.reshape(out_shape + (-1,))
    return Split(objects([fold(op, list(moved[i])) for i in np.ndindex(*out_shape)], out_shape))


def dot_general(lhs: np.ndarray, rhs: np.ndarray, dimension_numbers, dtype) -> Split:
    """``lax.dot_general`` written out entry by entry, each product and sum in ``dtype`` (the equation's
    result type: its ``preferred_element_type`` where one is given)."""
    def cast(a):
        entries = [e if jnp.result_type(e) == dtype else jax.lax.convert_element_type(e, dtype) for e in a.flat]
        return objects(entries, a.shape)

    lhs, rhs = cast(lhs), cast(rhs)
    (lc, rc), (lb, rb) = dimension_numbers
    lf = [d for d in range(lhs.ndim) if d not in lc and d not in lb]
    rf = [d for d in range(rhs.ndim) if d not in rc and d not in rb]
    nb, k = len(lb), int(np.prod([lhs.shape[d] for d in lc], dtype=int))
    l = np.transpose(lhs, list(lb) + lf + list(lc))
    r = np.transpose(rhs, list(rb) + rf + list(rc))
    batch, lfs, rfs = l.shape[:nb], l.shape[nb:nb + len(lf)], r.shape[nb:nb + len(rf)]
    l = l.reshape(batch + (int(np.prod(lfs, dtype=int)), k))
    r = r.reshape(batch + (int(np.prod(rfs, dtype=int)), k))
    out = [fold(jax.lax.add, [l[b + (m, j)] * r[b + (n, j)] for j in range(k)])
           for b in np.ndindex(*batch) for m in range(l.shape[-2]) for n in range(r.shape[-2])]
    return Split(objects(out, batch + lfs + rfs))


def _positions(operands: list, arrays: dict) -> tuple:
    """``operands`` with each data operand (``arrays``: operand index -> its split entries) replaced by the
    integer positions of its entries among all data operands' entries, and the number of those entries."""
    positions, start = list(operands), 0
    for i, a in arrays.items():
        positions[i] = np.arange(start, start + a.size, dtype=np.int32).reshape(a.shape)
        start += a.size
    return positions, start


def move(prim, params, ins, data, out_shapes) -> list:
    """Data movement on split values: ``prim`` applied to integer positions tells where each scalar goes.
    One ``Split`` per result (``out_shapes``: several for ``unstack``, which ``for x in array`` and
    ``a, b = array`` emit from jax 0.11 on)."""
    arrays = {i: as_split(ins[i]).a for i in data}
    wheres = bind(prim, params, _positions(ins, arrays)[0])  # known positions: at trace time
    pieces = np.concatenate([a.reshape(-1) for a in arrays.values()])
    return [Split(pieces[np.asarray(w).reshape(-1)].reshape(shape)) for w, shape in zip(wheres, out_shapes)]


MAX_CASES = 64  # a move indexed at run time is selected among at most this many index values per entry


def move_by_cases(prim, params, ins, data, out_shape, max_elements: int):
    """Data movement on small values indexed by values known only at run time (a leg's row, a terrain unit):
    each result entry selected among the entries it can be, or None (the fallback) when a data operand is
    larger than ``max_elements`` or an entry would have more than ``MAX_CASES`` cases.

    Every integer index scalar i takes the cases v = -1 .. D (D the largest data dimension): the operation
    behaves the same for every index below -1 as at -1 and above D as at D, since it clamps or drops
    out-of-range indices and no window starts beyond D. ``move`` at each case tells where each result entry
    comes from; an entry that depends on one index scalar t is the last of its sources whose case is <= t
    (one select per change of source), one that depends on several is selected by equality with the clamped
    scalars."""
    arrays = {i: as_split(ins[i]).a for i in data}
    indices = {i: as_split(x).a for i, x in enumerate(ins) if i not in data}
    dtypes = {i: jnp.result_type(*a.reshape(-1)) for i, a in indices.items() if a.size}
    if any(a.size > max_elements for a in arrays.values()) or not all(
            jnp.issubdtype(d, jnp.integer) for d in dtypes.values()):
        return None
    scalars = [(i, j) for i, a in indices.items() for j in range(a.size) if not concrete(a.reshape(-1)[j])]
    top = max(max(a.shape, default=1) for a in arrays.values())
    cases = range(-1, top + 1)

    def sources(values: dict) -> np.ndarray:
        """Where each result entry comes from (positions in the data operands) at these index values."""
        known = list(ins)
        for i, a in indices.items():
            flat = np.array([values.get((i, j), e) for j, e in enumerate(a.reshape(-1))], dtype=object)
            known[i] = np.asarray([np.asarray(e) for e in flat], dtype=dtypes.get(i, np.int32)).reshape(a.shape)
        positions, start = _positions(known, arrays)
        where = np.asarray(bind(prim, params, positions)[0]).reshape(-1)
        return where if ((where >= 0) & (where < start)).all() else None

    base = {s: -1 for s in scalars}
    first = sources(base)
    if first is None:
        return None
    varied = {}
    for s in scalars:
        varied[s] = [sources({**base, s: v}) for v in cases]
        if any(w is None for w in varied[s]):
            return None
    depends = [[s for s in scalars if any(w[e] != first[e] for w in varied[s])] for e in range(first.size)]
    if any(len(cases) ** len(d) > MAX_CASES for d in depends):
        return None
    pieces = np.concatenate([a.reshape(-1) for a in arrays.values()])
    traced = {s: indices[s[0]].reshape(-1)[s[1]] for s in scalars}
    out = []
    for e, dep in enumerate(depends):
        if not dep:
            out.append(pieces[first[e]])
        elif len(dep) == 1:
            t, value, source = traced[dep[0]], None, None
            for v, w in zip(cases, varied[dep[0]]):
                if value is None:
                    value, source = pieces[w[e]], w[e]
                elif w[e] != source:
                    value, source = jax.lax.select(t >= v, like(pieces[w[e]], value), value), w[e]
            out.append(value)
        else:
            clamped = {s: jnp.clip(traced[s], cases[0], cases[-1]) for s in dep}
            value = None
            for combo in itertools.product(cases, repeat=len(dep)):
                w = sources({**base, **dict(zip(dep, combo))})
                if w is None:
                    return None
                if value is None:
                    value = pieces[w[e]]
                    continue
                hit = functools.reduce(jnp.logical_and, [clamped[s] == v for s, v in zip(dep, combo)])
                value = jax.lax.select(hit, like(pieces[w[e]], value), value)
            out.append(value)
    return Split(objects(out, out_shape))


def like(x, ref):
    """``x`` with the dtype of ``ref`` (entries of several data operands may differ in weak type)."""
    return jnp.asarray(x, dtype=jnp.result_type(ref))
