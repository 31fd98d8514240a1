"""``np.random.default_rng(seed)`` for many seeds at once: the draws of ``Generator.integers`` and
``Generator.uniform`` of every seed's own stream, bit for bit, as NumPy arrays (one stream per seed).

A sweep of random terrains seeds one generator per walk (``afcjax.paper.generator.random_scenario``). Drawn one
walk at a time that costs a Python call per draw; ``SeededDraws`` runs all walks' streams side by side
instead, each at its own position, with the algorithms NumPy uses (NumPy >= 1.17; ``tests/test_sweep_columns.py``
compares them with NumPy draw for draw):

- ``SeedSequence(seed)``: the seed's 32-bit words (least significant first) hashed into a pool of 4
  words, then 8 words generated from the pool (``generate_state(4, np.uint64)``);
- ``PCG64``: a 128-bit LCG (state, increment from those words) with the XSL-RR output; a 32-bit draw
  takes the low half of a fresh 64-bit output and keeps the high half for the next 32-bit draw;
- ``integers(low, high)`` (int64, high exclusive): no draw when high - low = 1, else Lemire's bounded
  32-bit method with its rejection loop (ranges of at most 2^32 - 1 values);
- ``uniform(low, high)``: low + (high - low) * (next 64-bit output >> 11) / 2^53.

Each call draws once in every stream where ``active`` is True and leaves the others untouched, so streams
that draw different numbers of values (a walk's count of ground units) stay where NumPy's would be.
"""
from __future__ import annotations

import numpy as np

from afcjax.validation import ParameterError

M32 = 0xFFFFFFFF
M64 = (1 << 64) - 1
POOL_SIZE = 4
INIT_A, MULT_A, INIT_B, MULT_B = 0x43B0D7E5, 0x931E8875, 0x8B51F9DD, 0x58F38DED
MIX_MULT_L, MIX_MULT_R = 0xCA01F9DD, 0x4973F715
PCG_MULTIPLIER = 0x2360ED051FC65DA44385DF649FCCF645
_U32, _U64 = np.uint32, np.uint64


def _hash_constants(init: int, mult: int, count: int) -> list[int]:
    """The hash constant before each of ``count`` hashes: it starts at ``init`` and is multiplied by ``mult``
    (mod 2^32) at every hash, whatever the data, so it is the same for every seed."""
    out, h = [], init
    for _ in range(count):
        out.append(h)
        h = (h * mult) & M32
    return out


def _hashmix(value: np.ndarray, const: int, mult: int) -> np.ndarray:
    """One SeedSequence hash of the uint32 ``value`` with the hash constant ``const`` (before its update)."""
    value = value ^ _U32(const)
    value = value * _U32((const * mult) & M32)
    return value ^ (value >> _U32(16))


def _mix(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    result = _U32(MIX_MULT_L) * x - _U32(MIX_MULT_R) * y
    return result ^ (result >> _U32(16))


def _seed_state(words: np.ndarray) -> np.ndarray:
    """(n, 4) uint64 ``SeedSequence(seed).generate_state(4, np.uint64)`` for seeds given as (n, L) uint32 words."""
    n, length = words.shape
    consts = iter(_hash_constants(INIT_A, MULT_A, POOL_SIZE + POOL_SIZE * (POOL_SIZE - 1)
                                  + POOL_SIZE * max(length - POOL_SIZE, 0)))
    zero = np.zeros(n, _U32)
    pool = [_hashmix(words[:, i] if i < length else zero, next(consts), MULT_A) for i in range(POOL_SIZE)]
    for src in range(POOL_SIZE):
        for dst in range(POOL_SIZE):
            if src != dst:
                pool[dst] = _mix(pool[dst], _hashmix(pool[src], next(consts), MULT_A))
    for src in range(POOL_SIZE, length):
        for dst in range(POOL_SIZE):
            pool[dst] = _mix(pool[dst], _hashmix(words[:, src], next(consts), MULT_A))
    out = [_hashmix(pool[i % POOL_SIZE], c, MULT_B) for i, c in enumerate(_hash_constants(INIT_B, MULT_B, 8))]
    return np.stack([out[2 * j].astype(_U64) | (out[2 * j + 1].astype(_U64) << _U64(32)) for j in range(4)], axis=1)


def _seed_words(seeds) -> list[tuple[np.ndarray, np.ndarray]]:
    """[(positions, (len, L) uint32 words)]: the seeds grouped by their count L of 32-bit words (0 has one)."""
    values = list(seeds)
    if all(v <= M64 for v in values):
        s = np.asarray(values, dtype=_U64)
        lengths = np.where(s > _U64(M32), 2, 1)
        words = np.stack([(s & _U64(M32)).astype(_U32), (s >> _U64(32)).astype(_U32)], axis=1)
        return [(np.flatnonzero(lengths == k), words[lengths == k, :k]) for k in (1, 2) if np.any(lengths == k)]
    lengths = np.array([max(1, -(-int(v).bit_length() // 32)) for v in values])
    return [(pos, np.array([[(int(values[p]) >> (32 * i)) & M32 for i in range(k)] for p in pos], dtype=_U32))
            for k in np.unique(lengths) for pos in [np.flatnonzero(lengths == k)]]


def _mul_hi(a: np.ndarray, b: int) -> np.ndarray:
    """High 64 bits of the 128-bit product of uint64 ``a`` and the constant ``b``."""
    a0, a1 = a & _U64(M32), a >> _U64(32)
    b0, b1 = _U64(b & M32), _U64(b >> 32)
    p00, p01, p10, p11 = a0 * b0, a0 * b1, a1 * b0, a1 * b1
    mid = (p00 >> _U64(32)) + (p01 & _U64(M32)) + (p10 & _U64(M32))
    return p11 + (p01 >> _U64(32)) + (p10 >> _U64(32)) + (mid >> _U64(32))


def _add128(hi, lo, add_hi, add_lo):
    total = lo + add_lo
    return hi + add_hi + (total < lo).astype(_U64), total


class SeededDraws:
    """The streams of ``np.random.default_rng(s)`` for each s of ``seeds`` (non-negative integers), side by side."""

    def __init__(self, seeds):
        n = len(seeds)
        state = np.zeros((n, 4), _U64)
        for pos, words in _seed_words(seeds):
            state[pos] = _seed_state(words)
        # pcg64_set_seed: state = val[0]:val[1], increment (val[2]:val[3]) << 1 | 1; srandom steps twice
        self.inc_hi = (state[:, 2] << _U64(1)) | (state[:, 3] >> _U64(63))
        self.inc_lo = (state[:, 3] << _U64(1)) | _U64(1)
        hi, lo = self._step(np.zeros(n, _U64), np.zeros(n, _U64), slice(None))
        hi, lo = _add128(hi, lo, state[:, 0], state[:, 1])
        self.hi, self.lo = self._step(hi, lo, slice(None))
        self.has32 = np.zeros(n, bool)
        self.buf32 = np.zeros(n, _U32)

    def _step(self, hi, lo, at):
        """The LCG's next state (hi, lo) of the streams ``at``: state * multiplier + increment mod 2^128."""
        m_hi, m_lo = PCG_MULTIPLIER >> 64, PCG_MULTIPLIER & M64
        new_hi = hi * _U64(m_lo) + lo * _U64(m_hi) + _mul_hi(lo, m_lo)
        return _add128(new_hi, lo * _U64(m_lo), self.inc_hi[at], self.inc_lo[at])

    def _next64(self, at: np.ndarray) -> np.ndarray:
        """The next 64-bit output of the streams ``at`` (indices): step, then XSL-RR of the new state."""
        hi, lo = self._step(self.hi[at], self.lo[at], at)
        self.hi[at], self.lo[at] = hi, lo
        x, rot = hi ^ lo, hi >> _U64(58)
        return (x >> rot) | (x << ((_U64(64) - rot) & _U64(63)))

    def _next32(self, at: np.ndarray) -> np.ndarray:
        """The next 32-bit draw of the streams ``at``: a kept high half, else the low half of a fresh output."""
        out = np.empty(at.size, _U32)
        kept = self.has32[at]
        out[kept] = self.buf32[at[kept]]
        fresh = at[~kept]
        full = self._next64(fresh)
        out[~kept] = (full & _U64(M32)).astype(_U32)
        self.buf32[fresh] = (full >> _U64(32)).astype(_U32)
        self.has32[at] = ~kept
        return out

    def integers(self, low, high, active: np.ndarray) -> np.ndarray:
        """int64 ``Generator.integers(low, high)`` (one draw, ``high`` exclusive) in each stream where ``active``
        (0 elsewhere); ``low`` and ``high``: integers or one per stream, low < high where active."""
        n = self.hi.size
        low = np.broadcast_to(np.asarray(low, np.int64), (n,))
        span = (np.broadcast_to(np.asarray(high, np.int64), (n,)) - low - 1).astype(_U64)  # NumPy's rng
        out = np.zeros(n, np.int64)
        out[active] = low[active]
        at = np.flatnonzero(active & (span > 0))
        if np.any(span[at] >= _U64(M32)):
            raise ParameterError(f"integers: ranges of 2^32 values or more are not drawn in columns; got "
                                 f"{int(span[at].max()) + 1} values")
        excl = span[at] + _U64(1)
        m = self._next32(at).astype(_U64) * excl
        threshold = (_U64(M32) - span[at]) % excl
        again = np.flatnonzero((m & _U64(M32)) < threshold)  # Lemire's rejection (about 1 draw in 1e9 here)
        while again.size:
            m[again] = self._next32(at[again]).astype(_U64) * excl[again]
            again = again[(m[again] & _U64(M32)) < threshold[again]]
        out[at] += (m >> _U64(32)).astype(np.int64)
        return out

    def uniform(self, low: float, high: float, active: np.ndarray) -> np.ndarray:
        """float64 ``Generator.uniform(low, high)`` (one draw) in each stream where ``active`` (NaN elsewhere)."""
        out = np.full(self.hi.size, np.nan)
        at = np.flatnonzero(active)
        low, high = float(low), float(high)
        out[at] = low + (high - low) * ((self._next64(at) >> _U64(11)).astype(np.float64) * (1.0 / 9007199254740992.0))
        return out
