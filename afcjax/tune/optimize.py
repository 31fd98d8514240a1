"""Optimisation loops with a common budget account: optax gradient steps and CMA-ES (the ``cma`` package).

Budget is counted in forward walk-steps: integration steps of a forward pass,
so a gradient step costs ``cost_ratio`` times the forward steps of its
evaluation (the measured gradient / forward wall-time ratio) and a CMA-ES
generation the forward steps of its candidates. Both loops return a ``Trace``
of the loss after each iteration, the budget spent and the wall time, so the
two can be compared at equal budget. ``cma`` is imported only by ``cma_es``
(optional extra ``afcjax[tune]``).
"""
from __future__ import annotations

import dataclasses
import time
from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np
import optax


@dataclasses.dataclass
class Trace:
    """One optimisation run: per iteration the loss (of the iterate, or the generation's best
    candidate), the best loss so far, the budget spent (forward walk-steps) and wall seconds; the
    best z found."""

    loss: list = dataclasses.field(default_factory=list)
    best: list = dataclasses.field(default_factory=list)
    budget: list = dataclasses.field(default_factory=list)
    seconds: list = dataclasses.field(default_factory=list)
    best_z: np.ndarray | None = None

    def add(self, loss: float, z, budget: float, seconds: float) -> None:
        if not self.best or loss < self.best[-1]:
            self.best_z = np.asarray(z)
        self.loss.append(float(loss))
        self.best.append(min(float(loss), self.best[-1]) if self.best else float(loss))
        self.budget.append(float(budget))
        self.seconds.append(float(seconds))


def gradient_descent(value_and_grad: Callable, z0, optimizer: optax.GradientTransformation, iterations: int, *,
                     steps_per_iteration: float, report: Callable[[int, float], None] | None = None) -> Trace:
    """Run ``iterations`` optax steps on ``value_and_grad(z) -> (loss, grad)`` (jitted by the caller).

    steps_per_iteration: the budget one gradient evaluation costs (forward walk-steps). A non-finite
    loss or gradient stops the run (the trace keeps what came before).
    """
    z = jnp.asarray(z0)
    state = optimizer.init(z)
    trace, spent, t0 = Trace(), 0.0, time.perf_counter()
    for i in range(iterations):
        loss, grad = value_and_grad(z)
        loss = float(loss)
        if not (np.isfinite(loss) and bool(jnp.all(jnp.isfinite(grad)))):
            break
        spent += steps_per_iteration
        trace.add(loss, z, spent, time.perf_counter() - t0)
        if report:
            report(i, loss)
        updates, state = optimizer.update(grad, state, z)
        z = optax.apply_updates(z, updates)
    return trace


def cma_es(batch_loss: Callable, z0, *, sigma0: float, popsize: int, budget: float, steps_per_candidate: float,
           seed: int = 0, report: Callable[[int, float], None] | None = None, seconds: float = np.inf) -> Trace:
    """CMA-ES (``cma.CMAEvolutionStrategy``) on ``batch_loss(Z (popsize, n)) -> (popsize,)`` until the budget
    (forward walk-steps) is spent or, after a generation, ``seconds`` of wall time have passed. Non-finite losses
    count as +inf (a failed candidate)."""
    import cma  # optional dependency (afcjax[tune])

    es = cma.CMAEvolutionStrategy(np.asarray(z0, float), sigma0,
                                  {"popsize": popsize, "seed": seed + 1, "verbose": -9})
    trace, spent, t0, generation = Trace(), 0.0, time.perf_counter(), 0
    while spent + popsize * steps_per_candidate <= budget and time.perf_counter() - t0 < seconds:
        candidates = np.asarray(es.ask())
        losses = np.asarray(batch_loss(jnp.asarray(candidates)), float)
        losses = np.where(np.isfinite(losses), losses, np.inf)
        es.tell(list(candidates), list(losses))
        spent += popsize * steps_per_candidate
        best = int(np.argmin(losses))
        trace.add(losses[best], candidates[best], spent, time.perf_counter() - t0)
        if report:
            report(generation, float(losses[best]))
        generation += 1
    return trace


def at_equal_budget(value_and_grad: Callable, loss: Callable, z0, *, optimizer: optax.GradientTransformation,
                    iterations: int, gradient_cost: float, steps_per_evaluation: float, popsize: int,
                    sigma0: float = 0.5, report: Callable[[str], None] = print) -> tuple[Trace, Trace]:
    """``iterations`` steps of ``optimizer`` with the jitted ``value_and_grad(z)`` (each charged
    ``gradient_cost`` x ``steps_per_evaluation`` forward walk-steps), then CMA-ES on ``loss(z)`` (one candidate
    after another, ``over_candidates``; each costing ``steps_per_evaluation``) with the same budget: the (gradient, CMA-ES)
    traces. ``report`` gets a line per iteration."""
    gradient = gradient_descent(value_and_grad, z0, optimizer, iterations,
                                steps_per_iteration=gradient_cost * steps_per_evaluation,
                                report=lambda i, v: report(f"gradient step {i:3d}: loss {v:.4f}"))
    evolution = cma_es(over_candidates(loss), z0, sigma0=sigma0, popsize=popsize, budget=gradient.budget[-1],
                       steps_per_candidate=steps_per_evaluation,
                       report=lambda i, v: report(f"cma-es generation {i:3d}: best {v:.4f}"))
    return gradient, evolution


def timed(fn: Callable, *args) -> tuple[float, object]:
    """(wall seconds of one call of the jitted ``fn(*args)`` after a first call that compiles it, its value)."""
    jax.block_until_ready(fn(*args))
    t0 = time.perf_counter()
    value = jax.block_until_ready(fn(*args))
    return time.perf_counter() - t0, value


def value_and_gradient(loss: Callable, mode: str = "reverse") -> Callable:
    """``z -> (loss(z), d loss / dz)`` by reverse mode (``jax.value_and_grad``) or forward mode
    (``jax.jacfwd``, one tangent per knob: cheaper than reverse mode for a few knobs on the CPU,
    ``benchmarks/gradient_cost.py``). Not jitted."""
    if mode == "reverse":
        return jax.value_and_grad(loss)
    if mode == "forward":
        def twice(y):
            value = loss(y)
            return value, value

        def both(z):
            grad, value = jax.jacfwd(twice, has_aux=True)(z)
            return value, grad
        return both
    raise ValueError(f"mode must be 'reverse' or 'forward'; got {mode!r}")


def over_candidates(loss: Callable) -> Callable:
    """``loss(z) -> scalar`` to a jitted ``(P, n) -> (P,)`` for ``cma_es``: one candidate after another
    (``lax.map``), not ``vmap``. A loss over a batch of walks runs them as ``walk_batch``, whose loop skips
    the touchdown bookkeeping in steps where no walk lands and stops once every walk has ended; under a
    ``vmap`` over candidates those branches become selects and every step pays for both (notebook 2,
    session 11: a CMA-ES generation of 8 candidates took ~150 s vmapped, against ~8 x 3.9 s one by one)."""
    return jax.jit(lambda zs: jax.lax.map(loss, zs))
