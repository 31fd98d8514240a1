"""afcjax.physics.trig: the vectorisable float32 sine and cosine are accurate and differentiate like jnp's;
they are used only inside ``trig.polynomial(True)``, which ``walk_batch`` turns on for large CPU batches."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import afcjax
from afcjax.physics import trig
from afcjax.sim.walk import vector_batch

PAIRS = [(trig.sin, np.sin, jnp.sin), (trig.cos, np.cos, jnp.cos)]


@pytest.fixture
def polynomial():
    with trig.polynomial(True):
        yield


def _ulps(approx, exact):
    """|approx - exact| in units of the float32 spacing at |exact|."""
    return np.abs(approx.astype(np.float64) - exact) / np.spacing(np.abs(exact).astype(np.float32)).astype(np.float64)


@pytest.mark.parametrize("ours, exact, _", PAIRS)
def test_float32_within_three_ulp_on_walking_angles_and_1e7_absolute_far_out(polynomial, ours, exact, _):
    near = np.linspace(-100.0, 100.0, 2_000_001, dtype=np.float32)  # joint angles are a few rad
    value = np.asarray(jax.jit(ours)(near))
    assert value.dtype == np.float32
    assert _ulps(value, exact(near.astype(np.float64))).max() <= 3.0
    far = np.linspace(-6400.0, 6400.0, 2_000_001, dtype=np.float32)
    assert np.abs(np.asarray(jax.jit(ours)(far)) - exact(far.astype(np.float64))).max() < 1e-7


@pytest.mark.parametrize("ours, exact, _", PAIRS)
def test_quadrant_boundaries_and_symmetry(polynomial, ours, exact, _):
    x = (np.arange(-64, 65) * np.pi / 4).astype(np.float32)  # every octant boundary over 8 turns
    x = np.concatenate([x, np.nextafter(x, np.float32(np.inf)), np.nextafter(x, np.float32(-np.inf))])
    np.testing.assert_allclose(np.asarray(ours(x)), exact(x.astype(np.float64)), rtol=0, atol=2e-7)
    y = np.linspace(0.0, 20.0, 10_001, dtype=np.float32)
    sign = -1.0 if ours is trig.sin else 1.0
    np.testing.assert_array_equal(np.asarray(ours(-y)), sign * np.asarray(ours(y)))


@pytest.mark.parametrize("ours, _, theirs", PAIRS)
def test_float64_is_jnp_unchanged(x64, polynomial, ours, _, theirs):
    x = jnp.linspace(-50.0, 50.0, 10_001, dtype=jnp.float64)
    value = jax.jit(ours)(x)
    assert value.dtype == jnp.float64
    np.testing.assert_array_equal(np.asarray(value), np.asarray(jax.jit(theirs)(x)))


def test_outside_the_context_float32_is_jnp_unchanged():
    x = jnp.linspace(-50.0, 50.0, 10_001, dtype=jnp.float32)
    for ours, _, theirs in PAIRS:
        np.testing.assert_array_equal(np.asarray(jax.jit(ours)(x)), np.asarray(jax.jit(theirs)(x)))


def test_walk_batch_uses_the_polynomials_from_the_threshold_on():
    base = afcjax.WalkParams(afcjax.RobotParams(), afcjax.flat_ground(48e4, 100.0), afcjax.GaitParams())
    assert not vector_batch(afcjax.broadcast(base, trig.POLYNOMIAL_MIN_BATCH - 1))
    assert vector_batch(afcjax.broadcast(base, trig.POLYNOMIAL_MIN_BATCH)) == (jax.default_backend() == "cpu")


def test_derivatives_are_the_other_function_to_second_order_and_in_reverse_mode(polynomial):
    x = jnp.linspace(-7.0, 7.0, 1001, dtype=jnp.float32)
    d_sin = jax.vmap(jax.grad(trig.sin))(x)
    d2_sin = jax.vmap(jax.grad(jax.grad(trig.sin)))(x)
    np.testing.assert_array_equal(np.asarray(d_sin), np.asarray(trig.cos(x)))
    np.testing.assert_array_equal(np.asarray(d2_sin), np.asarray(-trig.sin(x)))
    _, tangent = jax.jvp(trig.cos, (x,), (jnp.ones_like(x),))
    np.testing.assert_array_equal(np.asarray(tangent), np.asarray(-trig.sin(x)))
