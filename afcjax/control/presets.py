"""Named controllers: the AFC as the paper prints it ("literal"), over the calibrated rod ("calibrated"), and the
robust controller ("robust"). docs/calibration.md measures each on the 27 continuous grounds.

``afc_preset(name, desired_speed)`` returns the (policy, parameters) pair of the AFC; every result table in the
documents names the preset it ran and which of its settings depart from the paper.
"""
from __future__ import annotations

import numpy as np

from afcjax.control.afc import AFC, AFCParams
from afcjax.control.calibrate import calibrated_rod
from afcjax.validation import check_choice

AFC_PRESETS = ("literal", "calibrated", "robust")
"""The AFC's named presets (``afc_preset``)."""

CALIBRATED_RELAXATION = ((0.45, 0.55), (0.6, 0.75))
"""The calibrated preset's x_fc relaxation alpha against u_fd: (u_fd in m/s, alpha) points, linear between them and
constant outside (``calibrated_relaxation``). On this robot the deadbeat law alpha = 1 is unstable (docs/calibration.md
section 4); the two points were chosen on the 27 continuous grounds at 0.35-0.75 m/s, never on a pothole."""


def calibrated_relaxation(desired_speed) -> float:
    """alpha (dimensionless) of the calibrated preset at u_fd = ``desired_speed`` (m/s): ``CALIBRATED_RELAXATION``
    interpolated linearly, constant beyond its end points."""
    (u0, a0), (u1, a1) = CALIBRATED_RELAXATION
    return float(np.interp(float(desired_speed), (u0, u1), (a0, a1)))


def afc_preset(name: str, desired_speed=0.6, **overrides) -> tuple[AFC, AFCParams]:
    """(policy, parameters) of a named AFC at u_fd = ``desired_speed`` (m/s); keywords override parameter fields.

    - "literal": the printed law: first-order eqs. (2)-(3) (``mode="paper"``) on the paper's rod, |lambda| <= 1,
      deadbeat (alpha = 1), no tracking offset, no x_fc floor, the fixed L_S = 0.18 m. Kept as the measured
      demonstration that it stalls on this robot.
    - "calibrated": the same equations on the calibrated rod (``calibrate.calibrated_rod``), |lambda| <= 1, no x_fc
      floor, no tracking offset, with one addition: the relaxation alpha(u_fd) (``calibrated_relaxation``); and the step
      of the desired speed (``afc.step_length``, 0.3 s a step; slow speeds need it to pass over the foot).
    - "robust": the ``AFC()`` / ``AFCParams()`` defaults (paper rod, exact roots, lambda in [-2, 1], alpha = 0.75,
      tracking offset, x_fc >= 0.31 L_S).
    """
    check_choice("AFC preset", name, AFC_PRESETS)
    if name == "robust":
        return AFC(), AFCParams(desired_speed=desired_speed, **overrides)
    common = dict(desired_speed=desired_speed, lam_min=-1.0, lam_max=1.0, final_x_min_fraction=0.0)
    if name == "literal":
        fields = dict(common, relaxation=1.0, step_exponent=0.0)
        fields.update(overrides)
        return AFC(mode="paper", track_offset=False), AFCParams(**fields)
    fields = dict(common, relaxation=calibrated_relaxation(desired_speed), rod=calibrated_rod())
    fields.update(overrides)
    return AFC(mode="paper", track_offset=False), AFCParams(**fields)
