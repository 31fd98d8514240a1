"""One walk as a MuJoCo model: the robot and its ground, with the walk's states as keyframes.

``walk_mjcf`` takes ``mjcf.build``'s model of the walk's robot and terrain (every ground unit and pothole;
the ground's solref / solimp for the walk's time step; planar Coulomb friction, condim 3 with the
elliptic cone, as in the walking replay) and adds a ``<keyframe>``: one key per trajectory sample kept,
``time`` = the walk's time (s), ``qpos`` / ``qvel`` = ``to_mujoco(q, qd)``, named by time and the
walking cycle (1-based) it falls in.

A terrain on the footstep basis (the paper's Tables 5, 6 and 8: unit i from footstep j_i on) has no
fixed geometry; ``as_x_basis`` places its unit boundaries midway between the walk's footholds (footstep 0
= the initial stance foot at x = 0, footstep n + 1 = footstep n + the step length of cycle n), and beyond the
last foothold the walk reached at the nominal step length. The foot of each footstep then stands on the
same unit as in the walk, unless a foot slid past the midpoint. ``python -m mujoco.viewer --mjcf=FILE`` opens the file, and the
Simulation panel's Key slider with "Load key" steps through the walk. Started from a key, MuJoCo does
not walk on: the gait controller is afcjax's, and the file's motors get ctrl = 0.
"""
from __future__ import annotations

import numpy as np

from afcjax.io.files import write_text
from afcjax.mjx import mjcf
from afcjax.physics.terrain import PAD, Terrain, is_real
from afcjax.sim.records import trajectory_until_end
from afcjax.sim.types import WalkParams

WALK_CONTACT = mjcf.ContactOptions(condim=3, cone="elliptic")


def _numbers(values) -> str:
    return " ".join(f"{float(v):.9g}" for v in values)


def footholds(result) -> np.ndarray:
    """x (m) of the walk's footholds: footstep 0 (leg A's foot at x = 0 at the start, ``initial_state``)
    to the last touchdown, each the previous one plus the cycle's recorded step length."""
    steps = np.asarray(result.records.step_length, float)[: int(result.cycles)]
    return np.concatenate([[0.0], np.cumsum(steps)])


def as_x_basis(terrain: Terrain, footholds_x: np.ndarray, step_length: float) -> Terrain:
    """``terrain`` with its footstep-indexed unit starts moved to x (m): footstep j starts midway between
    footholds j - 1 and j (``footholds_x``, then every ``step_length`` m). An x-basis terrain is returned
    as it is."""
    if terrain.basis == "x":
        return terrain
    last = len(footholds_x) - 1

    def x_of(j: float) -> float:
        if j <= 0:
            return -PAD
        if j <= last:
            return 0.5 * (footholds_x[j - 1] + footholds_x[j])
        return footholds_x[last] + (j - last - 0.5) * step_length

    starts = [x_of(int(round(j))) if is_real(j) else float(j) for j in np.asarray(terrain.unit_start, float)]
    return terrain.replace(basis="x", unit_start=np.asarray(starts, np.asarray(terrain.unit_start).dtype))


def walk_mjcf(params: WalkParams, result, *, dt: float, sample_every: int = 1) -> tuple[str, int]:
    """(MJCF text, number of keyframes) of one (unbatched) walk ``result`` with a trajectory: every
    ``sample_every``-th sample up to the walk's end (the first is one sampling interval in), and the
    last one. ``dt``: the walk's time step (s)."""
    if sample_every < 1:
        raise ValueError(f"sample_every must be >= 1; got {sample_every}")
    t, q, qd = trajectory_until_end(result)
    keep = np.unique(np.append(np.arange(0, len(t), sample_every), len(t) - 1))
    touchdowns = np.asarray(result.records.t)[: int(result.cycles)]
    keys = []
    for i in keep:
        qpos, qvel = mjcf.to_mujoco(q[i], qd[i])
        cycle = int(np.searchsorted(touchdowns, t[i], side="right")) + 1
        keys.append(f'    <key name="t={t[i]:.3f} s, cycle {cycle}" time="{float(t[i]):.9g}" '
                    f'qpos="{_numbers(qpos)}" qvel="{_numbers(qvel)}"/>')
    terrain = as_x_basis(params.terrain, footholds(result), float(params.gait.step_length))
    xml = mjcf.build(params.robot, terrain, dt=dt, options=WALK_CONTACT).xml
    keyframe = "  <keyframe>\n" + "\n".join(keys) + "\n  </keyframe>\n"
    return xml.replace("</mujoco>", keyframe + "</mujoco>"), len(keys)


def write_walk_mjcf(path: str, params: WalkParams, result, *, dt: float, sample_every: int = 1) -> int:
    """Write ``walk_mjcf``'s text to ``path`` atomically; returns the number of keyframes."""
    xml, n_keys = walk_mjcf(params, result, dt=dt, sample_every=sample_every)
    write_text(path, xml)
    return n_keys
