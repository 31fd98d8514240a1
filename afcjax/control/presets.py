"""Named controllers: the AFC as the paper prints it ("literal"), over the calibrated rod ("calibrated"), and the
robust controller ("robust"). docs/calibration.md measures each on the 27 continuous grounds, docs/paper-claims.md
over potholes.

``afc_preset(name, desired_speed)`` returns the (policy, parameters) pair of the AFC; ``strategy_preset`` the pair of
the pothole strategy over it (literal and calibrated: the strategy as printed, ``strategy.paper_fields``; robust:
the ``StrategyParams`` defaults), and ``pothole_gait`` the gait whose step the potholes are placed on. Every result
table in the documents names the preset it ran and which of its settings depart from the paper.
"""
from __future__ import annotations

import numpy as np

from afcjax.control.afc import AFC, AFCParams, step_length
from afcjax.control.calibrate import calibrated_rod
from afcjax.control.strategy import PotholeStrategy, StrategyParams, paper_fields
from afcjax.physics.params import GaitParams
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


POTHOLE_SPEEDS = {"literal": 0.6, "calibrated": 0.6, "robust": 0.45}
"""u_fd (m/s) of each preset's pothole reproductions (``afcjax reproduce``, docs/paper-claims.md). robust: 0.45, chosen when
that controller held 5 % on every continuous ground only for 0.45-0.60 m/s (docs/potholes.md section 2). literal and
calibrated: 0.6, the speed whose step is the paper's L_Sd = 0.18 m (the widths 0.19-0.27 m are "not larger than 1.5
times the nominal step"): the literal AFC's fixed step, and the calibrated AFC's step of 0.3 s at 0.6 m/s. With 0.18 m
steps at 0.45 m/s the calibrated AFC stalls in cycle 4, on continuous ground before any pothole, because the CoM
must pass 0.09 m behind the foot at about the crossing speed 0.45 m/s (docs/calibration.md section 5)."""


def strategy_params(name: str, afc: AFCParams, **overrides) -> StrategyParams:
    """``StrategyParams`` of preset ``name`` over the AFC parameters ``afc``: "literal" and "calibrated" the strategy as
    printed (``StrategyParams.paper``), "robust" the field defaults; keywords override fields."""
    check_choice("preset", name, AFC_PRESETS)
    return StrategyParams(afc, **overrides) if name == "robust" else StrategyParams.paper(afc, **overrides)


def strategy_preset(name: str, desired_speed=None, *, base: str = "afc", afc_overrides: dict | None = None,
                    **overrides) -> tuple[PotholeStrategy, StrategyParams]:
    """(policy, parameters) of the pothole strategy of preset ``name`` over the base ``base`` ("afc", or "fixed": the
    nominal gait, the "without the controller" baseline) at u_fd = ``desired_speed`` (m/s; default
    ``POTHOLE_SPEEDS[name]``); ``afc_overrides`` replace AFC fields, keywords strategy fields (e.g. the substrategy
    switches ``step_length_control``, ``velocity_control``)."""
    check_choice("preset", name, AFC_PRESETS)
    speed = POTHOLE_SPEEDS[name] if desired_speed is None else desired_speed
    afc_policy, afc = afc_preset(name, speed, **(afc_overrides or {}))
    return PotholeStrategy(base, afc_policy), strategy_params(name, afc, **overrides)


def pothole_gait(desired_speed, name: str = "robust", gait: GaitParams = GaitParams()) -> GaitParams:
    """Nominal gait of preset ``name``'s pothole walk at u_fd = ``desired_speed`` (m/s): its step is the plan L_Sd that
    the potholes are placed on (``scenario.Placement.for_robot(gait=...)``), and x_fc scales with it.

    "literal": ``gait`` unchanged (the paper's fixed L_Sd, 0.18 m at every speed). "calibrated": the calibrated AFC's
    own step of the desired speed (``afc.step_length``, 0.3 s per step; 0.18 m at 0.6 m/s). "robust": that step but
    never below gait.step_length, L_Sd = max(0.18, 0.3 u_fd) m; 0.75 m/s takes 0.225 m steps (the swing saturates the
    hip at 0.18 m, docs/model.md section 9).
    """
    check_choice("preset", name, AFC_PRESETS)
    if name == "literal":
        return gait
    plan = afc_preset(name, desired_speed)[1]
    if name == "robust":
        plan = plan.replace(step_length_min=float(gait.step_length))
    L = round(float(step_length(gait, plan)), 6)  # to the micrometre: the float32 rule, exact plan values
    if L == float(gait.step_length):
        return gait
    return gait.replace(step_length=L, final_com_x=float(gait.final_com_x) * L / float(gait.step_length))
