"""Where the integrator is trusted: walks on flat ground over time step x stiffness x damping, against dt = 1e-5 s.

The nominal fixed gait (UABOT, ``GaitParams()``) walks ``CYCLES`` cycles on flat ground for every
(dt, k, c) of the grid, float64. Each walk is compared with the same walk at ``REFERENCE_DT``: its final
status, its completed cycles, the touchdown times of the cycles both completed (largest difference, s)
and the deepest penetration (relative). The explicit ground spring's stability bound for a foot of
effective mass m with the implicit damper c (the scalar test equation of ``afcjax.physics.integrator``):

    dt <= (c + sqrt(c^2 + 4 k m)) / k              (dt <= 2 sqrt(m / k) for c = 0)

(``afcjax.physics.limits.stable_time_step``) with m = ``afcjax.physics.limits.foot_mass_bound``, the least
effective mass of a foot in any posture, divides the walks into those within the bound and those beyond it;
the smallest effective mass met along the reference walks (``_walking_foot_mass``) is printed beside it.

    python -m analysis.integrator_limits --out integrator-limits.json      (about 9 minutes on 2 CPU cores)
    python -m analysis.integrator_limits --report integrator-limits.json  (the table of docs/model.md section 4)
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

import afcjax
from afcjax.physics import contact, dynamics as dyn
from afcjax.physics.config import SimConfig, float64
from afcjax.physics.limits import foot_mass_bound, stable_time_step
from afcjax.physics.params import GaitParams

CYCLES = 6
MAX_TIME = 5.0  # s
REFERENCE_DT = 1e-5  # s
TIME_STEPS = (5e-5, 1e-4, 2e-4, 5e-4, 1e-3, 2e-3, 5e-3, 1e-2)  # s
STIFFNESS = (1e3, 3e3, 1e4, 3e4, 1e5, 3e5, 48e4, 1e6, 3e6, 1e7, 3e7, 1e8, 3e8, 1e9)  # N/m
DAMPING = (0.0, 100.0, 3200.0, 51200.0)  # N*s/m


def _grounds():
    k, c = np.meshgrid(STIFFNESS, DAMPING, indexing="ij")
    return k.ravel(), c.ravel()


def _walks(dt: float, trajectory_every: int = 0):
    """The grid's walks at ``dt``, unvalidated: the grid measures where the checks should refuse
    (``SimConfig.dt`` above ``DT_MAX``, ``afcjax.physics.limits``)."""
    k, c = _grounds()
    robot = afcjax.uabot()
    params = afcjax.stack([afcjax.WalkParams(robot, afcjax.flat_ground(float(a), float(b)), GaitParams())
                           for a, b in zip(k, c)])  # k = 1e3 and 3e3 lie below the stiffness floor on purpose
    cfg = SimConfig()
    object.__setattr__(cfg, "dt", dt)  # bypasses SimConfig's own range check on purpose (see above)
    return afcjax.simulate_batch(params, afcjax.FixedGait(), cfg, max_cycles=CYCLES, max_time=MAX_TIME,
                                 trajectory_every=trajectory_every, validate=False)


def _walking_foot_mass(result) -> np.ndarray:
    """Per walk, the smallest foot effective mass 1 / lambda_max(W_nn) (kg) over the trajectory samples
    until the walk's end, W_nn the normal-normal block of J M^-1 J^T (both feet)."""
    robot = afcjax.uabot()

    def one(q):
        w = contact.foot_jacobian(robot, q)[jnp.array([0, 2])]
        wnn = w @ jnp.linalg.solve(dyn.mass_matrix(robot, q), w.T)
        return 1.0 / jnp.linalg.eigvalsh(wnn)[-1]

    t, q, _ = (np.asarray(a) for a in result.trajectory)
    masses = np.asarray(jax.jit(jax.vmap(jax.vmap(one)))(jnp.asarray(q)))
    end = np.asarray(result.time)[:, None]
    return np.where(t <= end, masses, np.inf).min(axis=1)


def _summary(result) -> dict:
    rec = result.records
    return {"status": np.asarray(result.status).tolist(), "cycles": np.asarray(result.cycles).tolist(),
            "touchdown_t": np.asarray(rec.t).tolist(), "max_penetration": np.asarray(result.max_penetration).tolist()}


def measure(time_steps=TIME_STEPS, out: str | None = None, data: dict | None = None, progress=sys.stderr) -> dict:
    """Measured data: the reference walks and the walks at each of ``time_steps`` (added to ``data`` when given,
    skipping time steps it has); written to ``out`` after each time step when given."""
    data = data or {"grid": {"stiffness": list(STIFFNESS), "damping": list(DAMPING)}, "walks": {}}
    with float64():
        if repr(REFERENCE_DT) not in data["walks"]:
            t0 = time.perf_counter()
            ref = _walks(REFERENCE_DT, trajectory_every=100)
            data["walks"][repr(REFERENCE_DT)] = _summary(ref)
            data["walking_foot_mass"] = _walking_foot_mass(ref).tolist()
            print(f"reference dt={REFERENCE_DT:g}: {time.perf_counter() - t0:.1f} s", file=progress, flush=True)
            _save(data, out)
        for dt in time_steps:
            if repr(dt) in data["walks"]:
                continue
            t0 = time.perf_counter()
            data["walks"][repr(dt)] = _summary(_walks(dt))
            print(f"dt={dt:g}: {time.perf_counter() - t0:.1f} s", file=progress, flush=True)
            _save(data, out)
    return data


def _save(data: dict, out: str | None) -> None:
    if out:
        with open(out, "w") as fh:
            json.dump(data, fh)


def report(data: dict) -> str:
    """The markdown summary of docs/model.md section 4: per time step, the walks within the ground spring's
    bound (``stable_time_step`` with ``foot_mass_bound``) and beyond it whose reference completed, how many of
    them end otherwise than the reference (status or cycles), and the errors of those that end alike."""
    k, c = _grounds()
    ref = data["walks"][repr(REFERENCE_DT)]
    completed = np.asarray(ref["status"]) == afcjax.status.COMPLETED
    m_walk = np.asarray(data["walking_foot_mass"])
    m_bound = float(foot_mass_bound(afcjax.uabot()))
    lines = [f"foot effective mass: bound over every posture {m_bound:.3f} kg; smallest along the reference walks "
             f"{np.min(m_walk[np.isfinite(m_walk)]):.3f} kg; {int(completed.sum())} of {k.size} reference walks complete",
             "", "| dt (s) | walks within the bound | of them ending otherwise than at 1e-5 s | largest touchdown-time "
             "difference | penetration error, c < 51200 / c = 51200 | walks beyond the bound | of them ending otherwise |",
             "| --- | --- | --- | --- | --- | --- | --- |"]
    for dt in TIME_STEPS:
        run = data["walks"][repr(dt)]
        within = completed & (dt <= stable_time_step(k, c, m_bound))
        beyond = completed & ~within
        alike = (np.asarray(run["status"]) == ref["status"]) & (np.asarray(run["cycles"]) == ref["cycles"])
        shown = within & alike
        touchdown = [np.abs(np.subtract(run["touchdown_t"][i][:CYCLES], ref["touchdown_t"][i][:CYCLES])).max()
                     for i in np.flatnonzero(shown)]
        pen = np.abs(np.asarray(run["max_penetration"]) / np.asarray(ref["max_penetration"]) - 1.0)
        errors = [f"{100 * pen[shown & sel].max():.0f} %" if (shown & sel).any() else "-"
                  for sel in (c < 51200, c == 51200)]
        lines.append(f"| {dt:g} | {within.sum()} | {(within & ~alike).sum()} | "
                     f"{f'{max(touchdown):.2g} s' if touchdown else '-'} | {' / '.join(errors)} | {beyond.sum()} | "
                     f"{(beyond & ~alike).sum()} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", help="write the measured data (JSON) here; time steps it already has are kept")
    parser.add_argument("--report", help="print the markdown table of this data file")
    args = parser.parse_args(argv)
    if args.report:
        with open(args.report) as fh:
            print(report(json.load(fh)))
        return 0
    data = None
    if os.path.exists(args.out):
        with open(args.out) as fh:
            data = json.load(fh)
    measure(out=args.out, data=data)
    return 0


if __name__ == "__main__":
    sys.exit(main())
