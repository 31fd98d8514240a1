"""d margin / dW of one Fig. 5 walk, forward mode, float64: the number ``torque_tuple.diff`` gets wrong.

    [XLA_FLAGS=...] python benchmarks/prototypes/width_derivative.py

The case of ``tests/test_gradients.py`` (W = 0.22 m on k = 3e4 N/m, c = 200 N*s/m, improved strategy,
smooth contact, 8 cycles; margin = soft-min of u_f at temperature 0.05), as one walk under ``jit``.
Prints the margin (m/s), its width derivative (m/s per m) and the wall time (s, compile included).
Right answer: -0.030354 (central differences converge to it, benchmarks/RESULTS.md session 16).
"""
import time

import jax
import numpy as np

import afcjax
from afcjax.control.strategy import PotholeStrategy
from afcjax.paper import reproduce
from afcjax.tune import objectives
from afcjax.tune.sensitivity import Direction, derivatives

with afcjax.float64():
    run = afcjax.RunConfig(policy=PotholeStrategy(), sim=afcjax.SimConfig(contact_model="smooth"), max_cycles=8,
                           max_time=6.8)
    case = next(p for label, p in reproduce.fig5_cases((0.22,)) if label["variant"] == "both")
    case = case.replace(terrain=case.terrain.replace(
        unit_stiffness=np.full_like(np.asarray(case.terrain.unit_stiffness), 3e4),
        unit_damping=np.full_like(np.asarray(case.terrain.unit_damping), 200.0)))
    margin = lambda p: objectives.soft_min_speed(afcjax.walk(p, run), temperature=0.05)
    t0 = time.perf_counter()
    value, slope = jax.jit(lambda b: derivatives(margin, b, [Direction("terrain.pothole_end")]))(afcjax.stack([case]))
    print(f"margin {float(value[0]):.13f} m/s, d margin / dW {float(slope[0, 0]):.13f}, "
          f"{time.perf_counter() - t0:.0f} s")
