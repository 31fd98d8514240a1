"""How Fig. 5's outcome depends on the pothole strategy's free choices (docs/potholes.md section 3).

Runs the Fig. 5 grid (4 variants x 9 widths, 20 cycles) once per setting of the choices the paper leaves
open -- lambda held through adjustment/span cycles or not, the span CoM fraction (with a wider x_fc range)
-- in one batch, and prints, per setting and variant, the widths walked.

    python -m analysis.pothole_sensitivity        (about 5 minutes on 2 CPU cores)
"""
from __future__ import annotations

import dataclasses

from afcjax import reproduce
from afcjax.afc import AFCParams
from afcjax.strategy import PotholeStrategy

SETTINGS = {
    "paper reading (defaults)": dict(),
    "hold_lambda = 1": dict(hold_lambda=1.0),
    "span_com_fraction 0.55, final_x_max 0.2 m": dict(span_com_fraction=0.55, final_x_max=0.2),
    "span_com_fraction 0.6, final_x_max 0.2 m": dict(span_com_fraction=0.6, final_x_max=0.2),
}


def cases():
    out = []
    for setting, values in SETTINGS.items():
        afc_values = {k: v for k, v in values.items() if k in ("final_x_max",)}
        afc = AFCParams(desired_speed=reproduce.POTHOLE_SPEED, **afc_values)
        for label, params in reproduce.fig5_cases(afc=afc):
            strategy = dataclasses.replace(params.policy, **{k: v for k, v in values.items() if k not in afc_values})
            out.append((dict(label, setting=setting), dataclasses.replace(params, policy=strategy)))
    return out


def main() -> int:
    walks, _, _ = reproduce.run_cases(cases(), PotholeStrategy(), reproduce.FIG5_CYCLES)
    for setting, group in walks.groupby("setting", sort=False):
        print(f"## {setting}")
        for variant, sub in group.groupby("variant", sort=False):
            ok = sub[sub.completed].width.tolist()
            print(f"  {variant:12s} walks at: {', '.join(f'{w:.2f}' for w in ok) or 'none'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
