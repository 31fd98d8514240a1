"""Golden walks: a fixed set of grounds, controllers and potholes whose complete results are saved, so a
change meant to leave the physics and the controllers alone (a refactor) can be checked bit for bit.

    python -m tests.golden_walks          # rewrite tests/data/golden_walks.npz (only when a change is meant
                                          # to alter walks; say so in the commit)

``tests/test_golden_walks.py`` recomputes every case and compares every leaf of the ``WalkResult``: exactly
on a machine with the CPU that wrote the file (``MACHINE_KEY``), and on any other CPU the integer and
boolean leaves (statuses, cycle counts, flags) exactly and the floats to ``OTHER_CPU_TOLERANCE``: XLA:CPU
compiles for the CPU it runs on, and another instruction set rounds differently (session 14: the file
written on session 13's development machine, the walks recomputed on an AMD EPYC, same code, differed by up to 3e-12 of a
leaf's largest value in float64 and 1.5e-2 in float32, where 8-12 cycles of walking amplify rounding;
every status and cycle count was the same).
"""
from __future__ import annotations

import os
import platform

import jax
import numpy as np

import afcjax
from afcjax.paper import reproduce

PATH = os.path.join(os.path.dirname(__file__), "data", "golden_walks.npz")
MACHINE_KEY = "machine"  # the CPU model (``machine()``) that wrote the file
# Largest |new - saved| on another CPU, as a fraction of the leaf's largest |saved| (3x and 300x what was seen)
OTHER_CPU_TOLERANCE = {"float32": 5e-2, "float64": 1e-9}
GROUNDS = ((48e4, 100.0), (3e4, 200.0), (12e4, 3200.0))  # Fig. 5's ground and two Table 3 x 4 pairs
PRECISIONS = {"float32": ("fixed", "afc", "strategy-robust", "strategy-literal"), "float64": ("fixed", "strategy-robust")}


def _case(name: str):
    """(policy, batched WalkParams, max_cycles, trajectory_every) of case ``name``."""
    robot, gait = afcjax.RobotParams(), afcjax.GaitParams()
    if name == "fixed":
        params = [afcjax.WalkParams(robot, afcjax.flat_ground(k, c), gait) for k, c in GROUNDS]
        return afcjax.FixedGait(), afcjax.stack(params), 8, 250
    if name == "afc":
        afc = afcjax.AFCParams(desired_speed=0.5)
        params = [afcjax.WalkParams(robot, afcjax.flat_ground(k, c), gait, afc) for k, c in GROUNDS]
        return afcjax.AFC(), afcjax.stack(params), 10, 0
    preset = name.split("-")[1]
    widths = (0.22, 0.27) if preset == "robust" else (0.22,)
    cases = reproduce.fig5_cases(widths, preset=preset)
    return reproduce.controller(preset), afcjax.stack([p for _, p in cases]), 12, 0


def compute(precision: str, name: str) -> dict[str, np.ndarray]:
    """Every leaf of the case's ``WalkResult``, keyed by its path."""
    def run():
        policy, params, cycles, every = _case(name)
        result = afcjax.simulate_batch(params, policy, max_cycles=cycles, max_time=0.6 * cycles + 2.0,
                                       trajectory_every=every)
        return {jax.tree_util.keystr(path): np.asarray(leaf) for path, leaf in jax.tree_util.tree_leaves_with_path(result)}

    if precision == "float64":
        with afcjax.float64():
            return run()
    return run()


def machine() -> str:
    """This CPU's model name (Linux /proc/cpuinfo, else ``platform.processor()``)."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def cases():
    return [(precision, name) for precision, names in PRECISIONS.items() for name in names]


def main() -> int:
    saved = {MACHINE_KEY: np.array(machine())}
    for precision, name in cases():
        print(f"{precision} {name}", flush=True)
        for key, value in compute(precision, name).items():
            saved[f"{precision}/{name}/{key}"] = value
    np.savez_compressed(PATH, **saved)
    print(f"wrote {PATH}: {len(saved)} arrays")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
