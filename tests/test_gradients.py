"""Whole walks are C^1 in their parameters, and ``jax.grad`` of them is right (issue 15's first done-when).

Objective: mean end-of-cycle CoM velocity u_f over ten cycles of the fixed
gait on the Fig. 5 ground (k = 48e4 N/m, c = 100 N*s/m), smooth contact
model, float64, so the gradient runs through ten touchdown events. Events are
located on a C^1 dense output and the walk restarts there
(``afcjax.sim.events``); with the old linear interpolation and a redone step
the same sweep had local slopes 12 % (x_fc) and 15 % (log k) off the mean
slope, and the gradient was 7.7 % off the central difference in x_fc
(docs/model.md section 8).
"""
import jax
import jax.numpy as jnp
import numpy as np

import afcjax
from analysis import gradient_check

X_FC, K = gradient_check.X_FC, gradient_check.K


def test_ten_cycle_objective_has_no_jumps_and_its_gradient_matches_central_differences(x64):
    _objective = gradient_check.objective("fixed")  # (x_fc, log k) -> (mean u_f over 10 cycles, cycles), float64
    n = 21
    offsets = np.arange(n) - n // 2
    x_sweep = X_FC + 1e-7 * offsets  # steps of 1e-7 m
    k_sweep = np.log(K) + 1e-4 * offsets  # steps of 1e-4 in log k
    x0, k0 = X_FC, np.log(K)
    steps = np.array([1e-4, 1e-6])
    four = np.ones(4)
    # one batch, so one compiled walk: the two sweeps, then the central differences' eight walks
    xs = np.concatenate([x_sweep, np.full(n, x0), x0 + steps, x0 - steps, x0 * four])
    ks = np.concatenate([np.full(n, k0), k_sweep, k0 * four, k0 + steps, k0 - steps])
    values, cycles = jax.jit(jax.vmap(_objective))(jnp.asarray(xs), jnp.asarray(ks))
    assert set(np.asarray(cycles).tolist()) == {10}  # every walk of the sweep has all ten touchdowns
    values, fd = np.asarray(values[:2 * n]), np.asarray(values[2 * n:])
    for sweep, step in ((values[:n], 1e-7), (values[n:], 1e-4)):
        local = np.diff(sweep) / step
        mean = (sweep[-1] - sweep[0]) / (step * (n - 1))
        assert abs(mean) > 0  # the sweep resolves a real dependence
        assert np.max(np.abs(local / mean - 1)) < 0.10, (local, mean)

    grad = jax.jit(jax.grad(lambda a, b: _objective(a, b)[0], argnums=(0, 1)))(jnp.float64(x0), jnp.float64(k0))
    fd_x = (fd[0:2] - fd[2:4]) / (2 * steps)  # central differences in x_fc, steps 1e-4 and 1e-6 m
    fd_k = (fd[4:6] - fd[6:8]) / (2 * steps)  # in log k, steps 1e-4 and 1e-6
    assert abs(float(grad[1]) - fd_k[0]) < 0.01 * abs(fd_k[0]), (grad, fd_k)
    # In x_fc the 10-cycle objective of this marginally stable gait bends on the 1e-5 m scale (central
    # differences against the step, docs/model.md section 8: 1.2 % off at 1e-4 m, 0.1 % at 1e-6 m,
    # converging to the gradient), so the 1 % agreement is checked where the difference resolves the
    # derivative, and the 1e-4 m difference within 5 %.
    assert abs(float(grad[0]) - fd_x[1]) < 0.01 * abs(fd_x[1]), (grad, fd_x)
    assert abs(float(grad[0]) - fd_x[0]) < 0.05 * abs(fd_x[0]), (grad, fd_x)
    assert abs(float(grad[0])) > 1.0  # m/s per m: a real dependence, not a vanishing gradient


def test_the_pothole_walks_width_derivative_matches_central_differences_and_is_locally_constant(x64):
    """Forward-mode d margin / dW through the strategy's walk over a pothole (Fig. 5 layout at W = 0.22 m on
    k = 3e4 N/m, c = 200 N*s/m, improved strategy, smooth contact, 8 cycles; margin = soft-min of u_f) equals the
    1e-6 m central difference within 2 %, and is the same at widths 1e-9 m apart. A change that kept every walk
    bit for bit (the golden walks) gave tangents 15 % apart at such widths and 50 % off the difference (session
    15: joint torques returned as a tuple, benchmarks/RESULTS.md); this is the check that caught it."""
    from afcjax.control.strategy import PotholeStrategy
    from afcjax.paper import reproduce
    from afcjax.tune import objectives
    from afcjax.tune.sensitivity import Direction, derivatives

    run = afcjax.RunConfig(policy=PotholeStrategy(), sim=afcjax.SimConfig(contact_model="smooth"), max_cycles=8,
                           max_time=6.8)
    case = next(p for label, p in reproduce.fig5_cases((0.22,)) if label["variant"] == "both")
    terrain = case.terrain.replace(unit_stiffness=np.full_like(np.asarray(case.terrain.unit_stiffness), 3e4),
                                   unit_damping=np.full_like(np.asarray(case.terrain.unit_damping), 200.0))
    offsets = (-1e-6, -1e-9, 0.0, 1e-9, 1e-6)  # m: the central difference's two walks, and widths 1e-9 m apart
    batch = afcjax.stack([case.replace(terrain=terrain.replace(pothole_end=terrain.pothole_end + e)) for e in offsets])
    margin = lambda p: objectives.soft_min_speed(afcjax.walk(p, run), temperature=0.05)
    values, slopes = map(np.asarray, derivatives(margin, batch, [Direction("terrain.pothole_end")]))
    fd = (values[4] - values[0]) / 2e-6
    assert abs(fd) > 1e-3  # m/s per m: the margin depends on the width here
    assert abs(slopes[2, 0] - fd) < 0.02 * abs(fd), (slopes, fd)
    # 1e-9 m moves the slope by its own derivative, 2e-6 of it here; the defect above moved it 15 %
    np.testing.assert_allclose(slopes[1:4, 0], slopes[2, 0], rtol=1e-4)
