"""Golden walks: a fixed set of grounds, controllers and potholes whose complete results are saved, so a
change meant to leave the physics and the controllers alone (a refactor) can be checked bit for bit.

    python -m tests.golden_walks          # rewrite tests/data/golden_walks.npz (only when a change is meant
                                          # to alter walks; say so in the commit)

``tests/test_golden_walks.py`` recomputes every case and compares every leaf of the ``WalkResult`` exactly.
"""
from __future__ import annotations

import os

import jax
import numpy as np

import afcjax
from afcjax.control.strategy import PotholeStrategy
from afcjax.paper import reproduce

PATH = os.path.join(os.path.dirname(__file__), "data", "golden_walks.npz")
GROUNDS = ((48e4, 100.0), (3e4, 200.0), (12e4, 3200.0))  # Fig. 5's ground and two Table 3 x 4 pairs
PRECISIONS = {"float32": ("fixed", "afc", "strategy-improved", "strategy-paper"), "float64": ("fixed", "strategy-improved")}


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
    widths = (0.22, 0.27) if preset == "improved" else (0.22,)
    cases = reproduce.fig5_cases(widths, preset=preset)
    return PotholeStrategy(), afcjax.stack([p for _, p in cases]), 12, 0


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


def cases():
    return [(precision, name) for precision, names in PRECISIONS.items() for name in names]


def main() -> int:
    saved = {}
    for precision, name in cases():
        print(f"{precision} {name}", flush=True)
        for key, value in compute(precision, name).items():
            saved[f"{precision}/{name}/{key}"] = value
    np.savez_compressed(PATH, **saved)
    print(f"wrote {PATH}: {len(saved)} arrays")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
