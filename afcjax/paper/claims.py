"""The paper's claims about its pothole experiments, checked for each controller preset in one command.

    afcjax reproduce claims --out DIR      (docs/paper-claims.md is its output)

For each preset of ``afcjax.control.presets`` ("literal", "calibrated", "robust", each at its pothole speed
``POTHOLE_SPEEDS``) it runs ``reproduce_fig5``, ``reproduce_fig6``, ``reproduce_kappa`` and ``reproduce_experiment``
into ``DIR/<preset>/`` and judges every claim below on their per-walk and per-cycle tables. Cycles are 1-based; a
pothole at span step P is crossed in cycle P (the span cycle), after the adjustment cycle P - 1.

- Fig. 5 (section 4.2.1; k = 48e4 N/m, c = 100 N*s/m, W = 0.19-0.27 m): (a) the step-length substrategy alone walks
  up to W = 0.22 m and falls beyond; (b) the velocity substrategy alone walks below 0.27 m and falls at 0.27 m;
  (c) both together walk every width. A threshold claim holds "within 0.01 m" when the walks split at one width
  (walked for W <= t, fell beyond, with a fall somewhere) and t is one 0.01 m width from the paper's.
- eq. 6 acts: the velocity substrategy changes the walk (u_f differs from the walk with no substrategy on the same
  ground by more than 1 mm/s in some cycle).
- Section 4.2.1: with the whole strategy, u_f is boosted after one leg steps over the pothole: u_f of the span cycle
  exceeds the nominal u_fd, on every Fig. 5 width walked past it.
- Fig. 6 (section 4.2.2, Tables 5-9): with the controller both series are walked to their Stop step; without it
  (the fixed gait) neither is.
- Section 4.3 (the experiment, kappa = 0.32): the whole strategy strides over the virtual pothole on both Table 2
  materials (``reproduce_kappa``) and on the three mixed pavements (``reproduce_experiment``), without and with the
  5.8 kg guide cage the paper's robot walked in.
- Appendix C on the kappa walks with the whole strategy (our reading: epsilon = x_fc / y, the touchdown
  configuration): C.4 the adjustment cycle ends slower than u_fd; C.5 its x_fc is below the normal cycle's before
  it; C.11 the span cycle ends faster than u_fd; C.12 its x_fc is above the normal cycle's.
"""
from __future__ import annotations

import os
import time
from typing import NamedTuple, Sequence

import numpy as np
import pandas as pd

from afcjax.control.presets import AFC_PRESETS
from afcjax.io.files import write_text
from afcjax.paper import reproduce, scenario

SPEED_CHANGE = 1e-3  # m/s: the least change of u_f that counts as eq. 6 changing the walk
WIDTH_STEP = 0.01  # m: Fig. 5's width step, the tolerance of its threshold claims


class Claim(NamedTuple):
    """One paper claim judged on one preset's runs: where the paper makes it, what it says, what we measured, and
    the verdict ("yes", "within 0.01 m" or "no")."""

    source: str
    claim: str
    preset: str
    measured: str
    verdict: str


def _listed(widths) -> str:
    return ", ".join(f"{w:.2f}" for w in widths) + " m" if len(widths) else "no width"


def threshold_verdict(walked: pd.Series, last_walking: float) -> tuple[str, str]:
    """(measured, verdict) of "walks for W <= last_walking (m), falls beyond" on ``walked`` (bool, indexed by width).

    "yes" when the walks split exactly there; "within 0.01 m" when they split at one width (walked up to t, fell
    beyond, a fall somewhere) with |t - last_walking| <= 0.01 m; otherwise "no".
    """
    widths = np.asarray(sorted(walked.index))
    ok = walked.loc[widths].to_numpy(dtype=bool)
    measured = f"walks at {_listed(widths[ok])}"
    splits = [t for t in range(len(widths) + 1) if ok[:t].all() and not ok[t:].any()]
    if not splits or splits[0] == len(widths):  # not a threshold, or no fall at all
        return measured, "no"
    t = widths[splits[0] - 1] if splits[0] > 0 else widths[0] - WIDTH_STEP
    if abs(t - last_walking) < 1e-6:
        return measured, "yes"
    return measured, "within 0.01 m" if abs(t - last_walking) <= WIDTH_STEP + 1e-6 else "no"


def _yes(flag: bool) -> str:
    return "yes" if flag else "no"


def fig5_claims(preset: str, walks: pd.DataFrame, cycles: pd.DataFrame, u_fd: float) -> list[Claim]:
    """Fig. 5 (a)-(c), eq. 6 acting, and the boost after the pothole, from ``reproduce_fig5``'s tables."""
    done = {v: walks[walks.variant == v].set_index("width").completed.astype(bool) for v in walks.variant.unique()}
    out = []
    for label, variant, last in (("Fig. 5 (a)", "step length", 0.22), ("Fig. 5 (b)", "velocity", 0.26)):
        measured, verdict = threshold_verdict(done[variant], last)
        text = ("step length (eq. 5) alone walks for W <= 0.22 m and falls for W > 0.22 m" if variant == "step length"
                else "velocity (eq. 6) alone walks for W < 0.27 m and falls at 0.27 m")
        out.append(Claim(label, text, preset, measured, verdict))
    both = done["both"]
    out.append(Claim("Fig. 5 (c)", "both substrategies walk every width 0.19-0.27 m", preset,
                     f"walks at {_listed(np.asarray(sorted(both.index[both])))}", _yes(bool(both.all()))))
    key = ["width", "cycle"]
    pair = cycles[cycles.variant == "velocity"].merge(cycles[cycles.variant == "none"], on=key, suffixes=("", "_none"))
    change = float(np.abs(pair.u_f - pair.u_f_none).max()) if len(pair) else 0.0
    command = float(np.abs(pair.u_fd - pair.u_fd_none).max()) if len(pair) else 0.0
    out.append(Claim("eq. 6", "the velocity substrategy changes the walk (Fig. 5 ground, against no substrategy)",
                     preset, f"largest change of u_fd {command:.3f} m/s, of u_f {change:.3f} m/s",
                     _yes(change > SPEED_CHANGE)))
    span = cycles[(cycles.variant == "both") & (cycles.cycle == scenario.FIG5_STEP)]
    boosted = span.u_f > u_fd
    out.append(Claim("section 4.2.1", "with the whole strategy u_f is boosted past the nominal u_fd by the span cycle",
                     preset, f"span-cycle u_f {span.u_f.min():.3f}-{span.u_f.max():.3f} m/s (u_fd {u_fd:g}) on "
                     f"{len(span)} widths" if len(span) else "no walk reached the span cycle",
                     _yes(len(span) > 0 and bool(boosted.all()))))
    return out


def fig6_claims(preset: str, walks: pd.DataFrame) -> list[Claim]:
    """Fig. 6 from ``reproduce_fig6``'s per-walk table."""
    def summary(sub):
        return "; ".join(f"{r.tables}: {'to the end' if r.completed else f'{r.status} @{int(r.fall_cycle)}'}"
                         for r in sub.itertuples())

    with_, without = walks[walks.controller == "with"], walks[walks.controller == "without"]
    return [Claim("Fig. 6", "with the controller both series are walked to their Stop step", preset, summary(with_),
                  _yes(bool(with_.completed.all()))),
            Claim("Fig. 6", "without it (fixed gait) neither is", preset, summary(without),
                  _yes(not bool(without.completed.any())))]


def experiment_claims(preset: str, kappa: pd.DataFrame, experiment: pd.DataFrame, caged: pd.DataFrame) -> list[Claim]:
    """Section 4.3 from ``reproduce_kappa``'s and ``reproduce_experiment``'s per-walk tables (without and with the
    cage)."""
    whole = kappa[kappa.variant == "whole strategy"]
    return [Claim("section 4.3", "the whole strategy strides over the kappa = 0.32 pothole on each Table 2 material",
                  preset, "; ".join(f"{r.material}: {'walks' if r.completed else f'{r.status} @{int(r.fall_cycle)}'}"
                                    for r in whole.itertuples()), _yes(bool(whole.completed.all()))),
            Claim("section 4.3", "... and on the three mixed pavements of the experiment", preset,
                  f"{int(experiment.completed.sum())}/{len(experiment)} runs walk", _yes(bool(experiment.completed.all()))),
            Claim("section 4.3", "... in the 5.8 kg guide cage, as the paper's robot walked them", preset,
                  f"{int(caged.completed.sum())}/{len(caged)} runs walk", _yes(bool(caged.completed.all())))]


def appendix_c_claims(preset: str, cycles: pd.DataFrame) -> list[Claim]:
    """Appendix C.4, C.5, C.11, C.12 on ``reproduce_kappa``'s per-cycle table, whole strategy."""
    span = reproduce.KAPPA_STEP
    whole = cycles[cycles.variant == "whole strategy"]
    by = {n: whole[whole.cycle == n].set_index("material") for n in (span - 2, span - 1, span)}
    materials = sorted(set(by[span - 2].index) & set(by[span - 1].index) & set(by[span].index))
    normal, adjust, cross = (by[n].loc[materials] for n in (span - 2, span - 1, span))
    checks = (
        ("C.4", "the adjustment cycle ends slower than u_fd", adjust.u_f < adjust.u_fd,
         lambda m: f"{adjust.u_f[m]:.3f} vs {adjust.u_fd[m]:.3f} m/s"),
        ("C.5", "its x_fc is below the normal cycle's before it", adjust.x_fc < normal.x_fc,
         lambda m: f"{adjust.x_fc[m]:.3f} vs {normal.x_fc[m]:.3f} m"),
        ("C.11", "the span cycle ends faster than u_fd", cross.u_f > cross.u_fd,
         lambda m: f"{cross.u_f[m]:.3f} vs {cross.u_fd[m]:.3f} m/s"),
        ("C.12", "its x_fc is above the normal cycle's", cross.x_fc > normal.x_fc,
         lambda m: f"{cross.x_fc[m]:.3f} vs {normal.x_fc[m]:.3f} m"),
    )
    out = []
    for source, text, holds, show in checks:
        measured = "; ".join(f"{m}: {show(m)}" for m in materials) if materials else "no walk reached the span cycle"
        out.append(Claim(f"Appendix {source}", f"kappa walks, whole strategy: {text}", preset, measured,
                         _yes(bool(materials) and bool(np.all(holds)))))
    return out


def check_preset(out_dir: str, preset: str) -> list[Claim]:
    """Run the four reproductions of ``preset`` into ``out_dir`` (created) and judge every claim on them."""
    os.makedirs(out_dir, exist_ok=True)
    u_fd = reproduce.pothole_speed(preset)
    fig5 = reproduce.reproduce_fig5(out_dir, preset=preset)
    fig6 = reproduce.reproduce_fig6(out_dir, preset=preset)
    kappa = reproduce.reproduce_kappa(out_dir, preset=preset)
    experiment = reproduce.reproduce_experiment(out_dir, preset=preset)
    caged = reproduce.reproduce_experiment(out_dir, preset=preset, cage=True)

    def per_cycle(name):
        return pd.read_csv(os.path.join(out_dir, f"{name}_cycles.csv"))

    return (fig5_claims(preset, fig5, per_cycle("fig5"), u_fd) + fig6_claims(preset, fig6)
            + experiment_claims(preset, kappa, experiment, caged) + appendix_c_claims(preset, per_cycle("kappa")))


PRESET_NOTES = {
    "literal": "the printed first-order eqs. (2)-(3) on the paper's rod, |lambda| <= 1, deadbeat, fixed L_S = 0.18 m, "
               "and the strategy as printed (`strategy.paper_fields`). Nothing tuned: out of sample.",
    "calibrated": "the same equations on the rod fitted to this robot on continuous ground (docs/calibration.md), "
                  "one addition (the relaxation alpha(u_fd), chosen on the 27 continuous grounds), the AFC's 0.3 s step "
                  "and the strategy as printed. No constant chosen on a pothole: out of sample. Its u_fd = 0.6 m/s is "
                  "the speed of the paper's 0.18 m step (`presets.POTHOLE_SPEEDS`); at 0.45 m/s it stalls on the "
                  "continuous ground before the pothole.",
    "robust": "the robust AFC (exact roots, lambda in [-2, 1], relaxation 0.75, tracking offset, x_fc floor) and "
              "the robust strategy (10 switches, docs/potholes.md section 2), tuned on the Fig. 5 widths among others: "
              "in sample for Fig. 5.",
}


def write_claims(out_dir: str, presets: Sequence[str] = AFC_PRESETS, command: str = "afcjax reproduce claims") -> pd.DataFrame:
    """Check every preset (``check_preset`` into ``out_dir/<preset>``), write ``out_dir/claims.md`` (one table: a row
    per claim, a column per preset) and ``out_dir/claims.csv`` (one row per claim and preset); return the latter."""
    t0 = time.time()
    claims = [c for preset in presets for c in check_preset(os.path.join(out_dir, preset), preset)]
    table = pd.DataFrame(claims, columns=Claim._fields)
    table.to_csv(os.path.join(out_dir, "claims.csv"), index=False)
    lines = ["# The paper's pothole claims, per controller preset", "",
             f"Generated by `{command}` in {time.time() - t0:.0f} s (afcjax/paper/claims.py states how each claim is "
             "judged). Each preset runs Fig. 5, Fig. 6, the kappa case and the experiment analogue at its own u_fd "
             "(" + ", ".join(f"{p} {reproduce.pothole_speed(p):g} m/s" for p in presets) + "); their data, figures and "
             "summaries are in the preset's folder. Cell: verdict, then what was measured.", ""]
    lines += [f"- **{p}**: {PRESET_NOTES[p]}" for p in presets]
    lines += ["", "| where | the paper says | " + " | ".join(presets) + " |", "|---|---|" + "---|" * len(presets)]
    for (source, claim), rows in table.groupby(["source", "claim"], sort=False):
        cells = {r.preset: f"**{r.verdict}**: {r.measured}" for r in rows.itertuples()}
        lines.append(f"| {source} | {claim} | " + " | ".join(cells.get(p, "-") for p in presets) + " |")
    held = table.groupby("preset").verdict.apply(lambda v: int((v != "no").sum()))
    lines += ["", "Claims that hold (yes or within 0.01 m): " + ", ".join(
        f"{p} {held.get(p, 0)}/{int((table.preset == p).sum())}" for p in presets) + "."]
    write_text(os.path.join(out_dir, "claims.md"), "\n".join(lines) + "\n")
    return table
