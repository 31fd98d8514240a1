"""Sine and cosine: ``jnp.sin``/``jnp.cos``, or for large float32 batches on the CPU polynomials that XLA vectorises.

Why: XLA:CPU evaluates ``sin`` and ``cos`` one element at a time (about 2.8 ns per element on the
development CPU, against 0.015 ns for a vectorised multiply-add; benchmarks/RESULTS.md, session 13),
and one walk step of this model evaluates 134 of them. Written with multiplies, adds and selects they
vectorise across the batch like the rest of the step.

The method (Cephes ``sinf``/``cosf``, S. L. Moshier): the quadrant n = round(x * 2/pi), the reduced
argument r = x - n pi/2 in three parts of pi/2 (Cody-Waite: exact products for |n| < 2^12, so
|x| < 6400 rad keeps full accuracy; angles here are a few radians), r in [-pi/4, pi/4], then the
minimax polynomials of sin r (degree 7) and cos r (degree 8), the pair chosen and signed by n mod 4.
Accuracy: within 3 ulp of the correctly rounded value for |x| <= 100 rad and 1e-7 absolute up to 6400
(tests/test_trig.py measures it against numpy's float64 sine), where XLA's ``jnp.sin`` is within 0.6 ulp:
a walk computed with the polynomials differs from one without by rounding.

When: only inside ``with polynomial(True):`` (a trace-time setting, like a precision context), and only for
float32. ``afcjax.sim.walk.walk_batch`` turns it on for a batch of at least ``POLYNOMIAL_MIN_BATCH`` walks per
device on the CPU: there it made the walk 1.37-1.45x faster (128 and 512 walks per core), while at 32 walks
per core, and for a single walk, it was 21 % and 4 % slower, and programs took longer to compile. XLA
copies the cheap polynomial into each fusion that uses it, where it keeps one ``sin`` call; that costs
more than the vector loop gains in short loops. Everything else (one walk, float64, GPUs, the tools'
own small batches) uses ``jnp.sin`` and ``jnp.cos``.

Derivatives: d sin = cos dx and d cos = -sin dx through ``jax.custom_jvp``, with the same functions, so
nested forward mode and reverse mode work as for ``jnp.sin``.
"""
from __future__ import annotations

import contextlib
import contextvars

import jax
import jax.numpy as jnp

POLYNOMIAL_MIN_BATCH = 128  # walks per device (benchmarks/RESULTS.md, session 13)
_POLYNOMIAL = contextvars.ContextVar("afcjax_trig_polynomial", default=False)


@contextlib.contextmanager
def polynomial(enabled: bool = True):
    """Trace ``sin``/``cos`` of float32 values as the vectorisable polynomials while inside (trace time:
    a function compiled inside keeps the choice; wrap the traced function's body, not its call)."""
    token = _POLYNOMIAL.set(bool(enabled))
    try:
        yield
    finally:
        _POLYNOMIAL.reset(token)


_TWO_OVER_PI = 0.636619772367581343
# pi/2 in three float32 parts (each exactly representable; the first two have trailing zero bits so
# that n * part is exact for |n| < 2^12)
_PI2_A = 1.5703125
_PI2_B = 4.83751296997070312e-4
_PI2_C = 7.54978995489188216e-8
# Cephes sinf / cosf minimax coefficients on [-pi/4, pi/4]
_SIN = (-1.9515295891e-4, 8.3321608736e-3, -1.6666654611e-1)
_COS = (2.443315711809948e-5, -1.388731625493765e-3, 4.166664568298827e-2)


def _quadrant_and_reduced(x):
    n = jnp.round(x * _TWO_OVER_PI)
    r = ((x - n * _PI2_A) - n * _PI2_B) - n * _PI2_C
    return n.astype(jnp.int32), r


def _sin_cos_reduced(r):
    """(sin r, cos r) for r in [-pi/4, pi/4]."""
    z = r * r
    s = r + r * z * ((_SIN[0] * z + _SIN[1]) * z + _SIN[2])
    c = 1.0 - 0.5 * z + z * z * ((_COS[0] * z + _COS[1]) * z + _COS[2])
    return s, c


def _sin_f32(x, quarter_turns: int):
    """sin(x + quarter_turns * pi/2) for float32 x."""
    n, r = _quadrant_and_reduced(x)
    s, c = _sin_cos_reduced(r)
    k = (n + quarter_turns) & 3
    value = jnp.where((k & 1) == 0, s, c)
    return jnp.where(k >= 2, -value, value)


def _use_polynomial(x) -> bool:
    return _POLYNOMIAL.get() and jnp.result_type(x) == jnp.float32


@jax.custom_jvp
def sin(x):
    """sin(x) (elementwise, radians): ``jnp.sin``, or the float32 polynomial inside ``polynomial(True)``."""
    return _sin_f32(x, 0) if _use_polynomial(x) else jnp.sin(x)


@jax.custom_jvp
def cos(x):
    """cos(x) (elementwise, radians): ``jnp.cos``, or the float32 polynomial inside ``polynomial(True)``."""
    return _sin_f32(x, 1) if _use_polynomial(x) else jnp.cos(x)


@sin.defjvp
def _sin_jvp(primals, tangents):
    (x,), (dx,) = primals, tangents
    return sin(x), cos(x) * dx


@cos.defjvp
def _cos_jvp(primals, tangents):
    (x,), (dx,) = primals, tangents
    return cos(x), -sin(x) * dx
