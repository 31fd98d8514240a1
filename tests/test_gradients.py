"""Whole walks are differentiable: jax.grad against central finite differences (float64).

Objective: mean end-of-cycle CoM velocity u_f over four cycles, so the
gradient runs through four touchdown events (interpolated event times, legs
swapped at the event). Smooth contact model (``SimConfig(contact_model="smooth")``).
The discretised walk has strong curvature in x_f on the 1e-6 m scale (with the
swing feed-forward of afcjax.control.gait, a central difference of step 1e-6 m gives -6.9
where the derivative is 22.5, one of 1e-7 m differs by 0.5 %), so the x_f step is
1e-7 of the parameter (1e-8 m) and the log k step 1e-6 (float64 resolves both).
"""
import jax
import jax.numpy as jnp

import afcjax

CFG = afcjax.SimConfig(contact_model="smooth")


def _objective(final_com_x, log_stiffness):
    base = afcjax.WalkParams(afcjax.RobotParams(), afcjax.flat_ground(48e4, 100.0), afcjax.GaitParams())
    params = base.replace(
        gait=base.gait.replace(final_com_x=final_com_x),
        terrain=base.terrain.replace(unit_stiffness=jnp.exp(log_stiffness)[None]),
    )
    result = afcjax.walk(params, afcjax.RunConfig(sim=CFG, max_cycles=4, max_time=1.6))
    return jnp.mean(result.records.u_f), result.cycles


def test_gradient_matches_central_differences_across_touchdowns(x64):
    x0, logk0 = jnp.float64(0.10), jnp.log(jnp.float64(48e4))
    value = jax.jit(lambda a, b: _objective(a, b)[0])
    _, cycles = jax.jit(_objective)(x0, logk0)
    assert int(cycles) == 4  # four touchdowns inside the differentiated walk
    grad = jax.jit(jax.grad(lambda a, b: _objective(a, b)[0], argnums=(0, 1)))(x0, logk0)
    eps_x, eps_k = 1e-7 * x0, 1e-6 * logk0
    fd_x = (value(x0 + eps_x, logk0) - value(x0 - eps_x, logk0)) / (2 * eps_x)
    fd_k = (value(x0, logk0 + eps_k) - value(x0, logk0 - eps_k)) / (2 * eps_k)
    assert abs(float(grad[0]) - float(fd_x)) < 2e-3 * abs(float(fd_x)), (grad, fd_x)
    assert abs(float(grad[1]) - float(fd_k)) < 2e-3 * abs(float(fd_k)), (grad, fd_k)
    assert abs(float(grad[0])) > 1.0  # a real dependence, not a vanishing gradient
