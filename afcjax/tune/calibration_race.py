"""The rod-model calibration raced at equal wall-clock, LM against CMA-ES: loss against seconds (issue 38, task 1).

One residual, ``calibrate.calibration_problem`` (the residual ``calibrate.fit_rod_constants`` minimises:
(U(lambda_g; c_K, c_W, kappa) - u_f) / u_f per cycle plus ridge * lambda_g per ground), one start (the
problem's z0), one loss, 0.5 * sum(residuals^2) (dimensionless, optimistix's own), and four racers: one
Levenberg-Marquardt with three Jacobians, and CMA-ES:

- ``"lm_exact"``: optimistix Levenberg-Marquardt with the tolerances of ``fit_rod_constants``
  (``calibrate.LM_TOLERANCES``) and the exact Jacobian by forward-mode autodiff: the fit itself, stepped from
  Python (``solver.init`` / ``solver.step`` / ``solver.terminate``, what ``optx.least_squares`` runs in a
  while loop) so that the loss of the accepted iterate can be timed after every step;
- ``"lm_exact_dense"``: the same solver and loop, the exact Jacobian handed to it as a dense matrix
  (``with_jacobian``: ``jax.jacfwd`` of the residual) instead of optimistix's ``jax.linearize`` operator, which
  its QR solve materialises again inside every step;
- ``"lm_finite_difference"``: the same solver and loop, the dense Jacobian by central differences
  (``central_differences``: 2 n residual evaluations at z +- h e_i, in the same jitted step); only the
  Jacobian's values differ from ``"lm_exact_dense"``;
- ``"cma_es"``: ``optimize.cma_es`` on the jitted, vmapped loss of a generation's candidates.

Each method runs until it stops (LM: converged or ``max_steps``) or ``seconds`` have passed, whichever is
first. Compilation is not in the curves: every jitted function is compiled and run once before its clock
starts, and the compile-and-first-call seconds are returned beside the traces. Float64 throughout.
"""
from __future__ import annotations

import time
from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from afcjax.control import calibrate
from afcjax.tune.optimize import Trace, cma_es

METHODS = ("lm_exact", "lm_exact_dense", "lm_finite_difference", "cma_es")
"""The racers, in the order ``race`` runs them."""

EVALUATIONS_PER_STEP = {"lm_exact": lambda n: 1 + n, "lm_exact_dense": lambda n: 1 + n,
                        "lm_finite_difference": lambda n: 1 + 2 * n}
"""Residual evaluations one LM step costs with n unknowns: the residual and its Jacobian, counting each of the n
forward-mode tangents as one evaluation (one costs 1-3 on its own; vmapped they share the primal) and each central
difference as two. The machine-independent cost axis beside the wall-clock."""

FD_STEP = 1e-6
"""Central-difference step h (in z's units: the constants and lambdas, all O(1) and dimensionless): the
truncation error (~h^2) and the float64 rounding (~eps / h ~ 2e-10) of O(1) Jacobian entries both stay small."""


class RaceResult(NamedTuple):
    """``race``'s outcome: per method (``METHODS``) its ``Trace`` (``loss``: 0.5 * sum(residuals^2) of the
    iterate after each LM step, or of each CMA-ES generation's best candidate; ``best``: the lowest so far;
    ``seconds``: wall seconds since the method's clock started; ``budget``: residual evaluations spent,
    ``EVALUATIONS_PER_STEP`` per LM step and one per CMA-ES candidate; the first entry is the start z0 at 0 s)
    and its compile-and-first-call seconds (not in the trace); the start loss; the CMA-ES population used."""

    traces: dict
    compile_seconds: dict
    start_loss: float
    popsize: int


def loss_of(residuals: Callable) -> Callable:
    """z -> 0.5 * sum(residuals(z)^2): the least-squares loss every racer is scored on (dimensionless)."""
    return lambda z: 0.5 * jnp.sum(residuals(z) ** 2)


def central_differences(residuals: Callable, step: float = FD_STEP) -> Callable:
    """z (n,) -> the central-difference Jacobian of ``residuals`` (m, n): J_ij = (r_i(z + h e_j) - r_i(z - h e_j)) /
    (2 h), h = ``step``; 2 n evaluations of ``residuals``, vmapped."""
    def jacobian(z):
        offsets = step * jnp.eye(z.shape[0], dtype=z.dtype)
        return (jax.vmap(residuals)(z + offsets) - jax.vmap(residuals)(z - offsets)).T / (2.0 * step)
    return jacobian


def with_jacobian(residuals: Callable, jacobian: Callable) -> Callable:
    """``residuals`` (z (n,) -> (m,)) with the same values, whose derivative is the dense matrix ``jacobian(z)``
    (m, n): what forward-mode autodiff (``jax.jvp``, ``jax.linearize``, so optimistix's Jacobian) sees is
    jacobian(z) @ t, so LM's linear solves see that matrix (``central_differences``, or ``jax.jacfwd(residuals)``
    for the exact one as a dense matrix)."""
    @jax.custom_jvp
    def wrapped(z):
        return residuals(z)

    @wrapped.defjvp
    def _jvp(primals, tangents):
        (z,), (t,) = primals, tangents
        return residuals(z), jacobian(z) @ t

    return wrapped


def levenberg_marquardt(residuals: Callable, z0, *, seconds: float, max_steps: int = 200,
                        evaluations_per_step: float = 1.0) -> tuple[Trace, float]:
    """optimistix Levenberg-Marquardt (``calibrate.LM_TOLERANCES``) on ``residuals`` from z0, one jitted
    ``solver.step`` per Python iteration, timed after each: (trace, compile seconds). Stops when the solver
    terminates, after ``max_steps`` steps, or once ``seconds`` have passed. Jacobian: forward-mode autodiff of
    ``residuals`` (wrap it with ``with_jacobian`` to give it another). The trace's budget counts
    ``evaluations_per_step`` per step. Call under x64."""
    import equinox as eqx
    import optimistix as optx

    solver = optx.LevenbergMarquardt(**calibrate.LM_TOLERANCES)
    fn = lambda z, _: (residuals(z), None)  # optimistix's (value, aux) form
    f_struct = jax.eval_shape(residuals, z0)

    @eqx.filter_jit
    def init(z):
        return solver.init(fn, z, None, {}, f_struct, None, frozenset())

    @eqx.filter_jit
    def step(z, state):
        z, state, _ = solver.step(fn, z, None, {}, state, frozenset())
        return z, state, 0.5 * jnp.sum(state.f_info.residual ** 2), state.terminate

    t0 = time.perf_counter()
    jax.block_until_ready(step(z0, init(z0)))  # compile both, outside the clock
    compile_seconds = time.perf_counter() - t0
    trace, t0 = Trace(), time.perf_counter()
    z, state = z0, init(z0)
    for n in range(max_steps):
        z, state, loss, done = step(z, state)
        trace.add(float(loss), z, (n + 1) * evaluations_per_step, time.perf_counter() - t0)
        if bool(done) or trace.seconds[-1] >= seconds:
            break
    return trace, compile_seconds


def default_popsize(n: int) -> int:
    """CMA-ES's default population for n unknowns: 4 + floor(3 ln n)."""
    return 4 + int(3 * np.log(n))


def cma_es_race(loss: Callable, z0, *, seconds: float, sigma0: float, popsize: int,
                seed: int = 0) -> tuple[Trace, float]:
    """``optimize.cma_es`` on ``loss`` (jitted and vmapped over a generation of ``popsize``) from z0 for
    ``seconds`` of wall time: (trace, compile seconds). sigma0 in z's units. Call under x64."""
    batch_loss = jax.jit(jax.vmap(loss))
    t0 = time.perf_counter()
    jax.block_until_ready(batch_loss(jnp.tile(jnp.asarray(z0), (popsize, 1))))
    compile_seconds = time.perf_counter() - t0
    trace = cma_es(batch_loss, np.asarray(z0), sigma0=sigma0, popsize=popsize, budget=np.inf, steps_per_candidate=1.0,
                   seed=seed, seconds=seconds)
    return trace, compile_seconds


def _from_start(trace: Trace, start_loss: float, z0) -> Trace:
    """``trace`` with the start (z0, its loss, 0 s, budget 0) as its first entry."""
    out = Trace()
    out.add(start_loss, z0, 0.0, 0.0)
    for loss, budget, seconds in zip(trace.loss, trace.budget, trace.seconds):
        out.add(loss, trace.best_z, budget, seconds)  # best_z: the trace's own best once it beats the start
    return out


def race(data: calibrate.CycleData, *, seconds: float, ridge: float = 1.0, sigma0: float = 0.3,
         popsize: int | None = None, fd_step: float = FD_STEP, max_steps: int = 200, seed: int = 0) -> RaceResult:
    """The ``METHODS`` on ``calibrate.calibration_problem(data, ridge=ridge)`` from its z0, each for at most
    ``seconds`` of wall time (LM stops earlier when it converges), one after the other on this machine.
    popsize: CMA-ES's population (``default_popsize`` of the unknowns unless given); sigma0: its initial step
    (z's units); fd_step: the central-difference step h."""
    with jax.enable_x64(True):
        residuals, z0 = calibrate.calibration_problem(data, ridge=ridge)
        loss = loss_of(residuals)
        start_loss = float(jax.jit(loss)(z0))
        popsize = popsize or default_popsize(int(z0.shape[0]))
        jacobians = {"lm_exact": None, "lm_exact_dense": jax.jacfwd(residuals),
                     "lm_finite_difference": central_differences(residuals, fd_step)}
        n = int(z0.shape[0])
        runs = {m: levenberg_marquardt(residuals if j is None else with_jacobian(residuals, j), z0, seconds=seconds,
                                       max_steps=max_steps, evaluations_per_step=EVALUATIONS_PER_STEP[m](n))
                for m, j in jacobians.items()}
        runs["cma_es"] = cma_es_race(loss, z0, seconds=seconds, sigma0=sigma0, popsize=popsize, seed=seed)
        return RaceResult({m: _from_start(runs[m][0], start_loss, np.asarray(z0)) for m in METHODS},
                          {m: runs[m][1] for m in METHODS}, start_loss, popsize)


def first_reach(trace: Trace, target: float) -> tuple[float, float]:
    """(wall seconds, budget) at which ``trace``'s best loss first is <= target ((inf, inf) if never)."""
    hit = np.flatnonzero(np.asarray(trace.best) <= target)
    return (float(trace.seconds[hit[0]]), float(trace.budget[hit[0]])) if hit.size else (np.inf, np.inf)
