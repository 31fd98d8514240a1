"""Calibrate the rod model to the robot on continuous ground and check the calibrated AFC (issue: the paper's
own method, working as the paper says).

1. Training cycles: ``calibrate.ProbingAFC`` walks (x_fc perturbed by +-``--amplitude`` m every cycle) on the 27
   printed grounds and ``--random-grounds`` log-uniform random ones (k 3e4-6.1e5 N/m, c 35-5.12e4 N*s/m), at
   u_fd = 0.3 ... 0.8 m/s; held-out cycles: the same on other seeds and other random grounds.
2. ``calibrate.fit_rod_constants`` (Levenberg-Marquardt, exact Jacobian by autodiff); the constants go to
   ``afcjax/control/data/rod_calibration.json`` with the command, commit and date.
3. The AFC presets "literal", "calibrated", "robust" on the 27 grounds at 0.35, 0.45, 0.6 and 0.75 m/s:
   tracking (max |u_f - u_fd| / u_fd over cycles 10-39), lambda on those cycles, and the one-cycle prediction.

    python -m analysis.calibration --out docs/calibration.md      (about 10 minutes on 2 CPU cores)

No pothole case is used anywhere in this script.
"""
from __future__ import annotations

import argparse
import dataclasses
import datetime
import json
import os
import subprocess
import sys
import time

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import afcjax
from afcjax.control import calibrate, presets, rod
from analysis.afc_grounds import grounds, matched_initial_speed

TRAIN_SPEEDS = (0.3, 0.4, 0.5, 0.6, 0.7, 0.8)
CHECK_SPEEDS = (0.35, 0.45, 0.6, 0.75)
CHECK_CYCLES, SETTLE = 40, 10


def random_grounds(n: int, seed: int) -> list[tuple[float, float]]:
    """n (k, c) pairs, log-uniform in k 3e4-6.1e5 N/m and c 35-5.12e4 N*s/m (the printed ranges of Tables 2-4)."""
    rng = np.random.default_rng(seed)
    k = np.exp(rng.uniform(np.log(3e4), np.log(6.1e5), n))
    c = np.exp(rng.uniform(np.log(35.0), np.log(5.12e4), n))
    return list(zip(k.tolist(), c.tolist()))


def probe_cycles(ground_list, speeds, seed: int, amplitude: float, cycles: int) -> calibrate.CycleData:
    """``CycleData`` of ProbingAFC walks on every (ground, speed); walk seeds from ``seed``."""
    params, ground_of_walk, speed_of_walk = [], [], []
    for u in speeds:
        afc = afcjax.AFCParams(desired_speed=u)
        gait = afcjax.GaitParams(initial_speed=matched_initial_speed(afc))
        for g, (k, c) in enumerate(ground_list):
            probe = calibrate.ProbeParams(afc, seed=seed * 100_000 + len(params), amplitude=amplitude)
            params.append(afcjax.WalkParams(afcjax.RobotParams(), afcjax.flat_ground(k, c), gait, probe))
            ground_of_walk.append(g)
            speed_of_walk.append(u)
    from afcjax.io.progress import ChunkProgress

    result = afcjax.simulate_batch(afcjax.stack(params), calibrate.ProbingAFC(), max_cycles=cycles,
                                   max_time=0.5 * cycles + 2.0, progress=ChunkProgress())
    data = calibrate.cycle_data(result, ground_of_walk, speed_of_walk)
    return data.select((data.u_i > 0.2) & (data.u_f > 0.2))  # cycles of a robot still walking forward


ABLATIONS = {
    "calibrated, alpha = 1 (deadbeat)": ("calibrated", {}, dict(relaxation=1.0)),
    "calibrated, alpha = 0.55 at every speed": ("calibrated", {}, dict(relaxation=0.55)),
    "calibrated, alpha = 0.75 at every speed": ("calibrated", {}, dict(relaxation=0.75)),
    "calibrated, with the tracking offset": ("calibrated", dict(track_offset=True), {}),
    "calibrated, with the over-the-foot step rule (pass_speed 0.3 m/s)": ("calibrated", {}, dict(pass_speed=0.3)),
    "calibrated, start at hip 0.7 m/s": ("calibrated", {}, {}, "nominal"),
    "calibrated, with the over-the-foot step rule, start at hip 0.7 m/s": ("calibrated", {}, dict(pass_speed=0.3),
                                                                           "nominal"),
    "calibrated, fixed L_S = 0.18 m": ("calibrated", {}, dict(step_exponent=0.0)),
}
"""Variants of the calibrated preset, each one addition removed or changed: name -> (preset, AFC fields, AFCParams
fields[, "nominal": the walk starts from the nominal gait's hip speed 0.7 m/s instead of with the CoM at u_fd])."""


def check_presets(speeds, cycles: int, configurations):
    """{name: WalkResult} of each configuration (name -> (preset, AFC fields, AFCParams fields)) on the 27 grounds
    x ``speeds`` (walk j: speed j // 27)."""
    out = {}
    for name, (preset, policy_fields, fields, *start) in configurations.items():
        params = []
        for u in speeds:
            policy, afc = presets.afc_preset(preset, u, **fields)
            policy = dataclasses.replace(policy, **policy_fields)
            gait = afcjax.GaitParams() if start == ["nominal"] else afcjax.GaitParams(initial_speed=matched_initial_speed(afc))
            params += [afcjax.WalkParams(afcjax.RobotParams(), afcjax.flat_ground(k, c), gait, afc) for _, k, c in grounds()]
        t0 = time.time()
        out[name] = afcjax.simulate_batch(afcjax.stack(params), policy, max_cycles=cycles, max_time=0.55 * cycles + 2.0)
        print(f"  preset {name}: {time.time() - t0:.0f} s", file=sys.stderr)
    return out


def tracking_rows(results, speeds, cycles: int, settle: int, configurations) -> list[dict]:
    """One row per (configuration, speed): walks completed, walks within 5 %, worst error, lambda statistics
    (at its clip: at the configuration's own lam_min or lam_max)."""
    rows = []
    n_g = len(grounds())
    for name, result in results.items():
        preset, _, fields, *_ = configurations[name]
        bounds = presets.afc_preset(preset, **fields)[1]
        lam_lo, lam_hi = float(bounds.lam_min), float(bounds.lam_max)
        uf, lam, done = (np.asarray(x) for x in (result.records.u_f, result.records.lam, result.cycles))
        for i, u in enumerate(speeds):
            walks = range(i * n_g, (i + 1) * n_g)
            err = np.array([np.max(np.abs(uf[j, settle:cycles] - u)) / u if done[j] == cycles else np.inf for j in walks])
            lam_n = np.concatenate([lam[j, settle:cycles] for j in walks if done[j] == cycles] or [np.array([np.nan])])
            rows.append(dict(preset=name, u_fd=u, completed=int(np.sum(done[list(walks)] == cycles)),
                             within_5=int(np.sum(err < 0.05)), worst=float(np.max(err)),
                             lam_median=float(np.nanmedian(lam_n)), lam_in_unit=float(np.mean(np.abs(lam_n) <= 1.0 + 1e-6)),
                             lam_at_clip=float(np.mean((lam_n <= lam_lo + 1e-3) | (lam_n >= lam_hi - 1e-3)))))
    return rows


SLOW_FIG5_SPEED = 0.45  # m/s: Fig. 5 at the robust preset's pothole speed, on the paper's fixed 0.18 m step


def fig5_over_calibrated():
    """Fig. 5's 36 walks (reproduce.fig5_cases: 4 variants x 9 widths, k = 48e4, c = 100) with the calibrated preset (the
    strategy as printed over the calibrated AFC) at ``SLOW_FIG5_SPEED`` on the literal preset's 0.18 m step: (per-walk
    table, per-cycle table). The only pothole runs of this script: out-of-sample, nothing is chosen on them."""
    from afcjax.paper import reproduce

    cases = reproduce.fig5_cases(preset="calibrated", u_fd=SLOW_FIG5_SPEED, gait_preset="literal")
    walks, cycles, _ = reproduce.run_cases(cases, reproduce.controller("calibrated"), reproduce.FIG5_CYCLES)
    return walks, cycles


def preset_cycles(result, speeds) -> calibrate.CycleData:
    n_g = len(grounds())
    data = calibrate.cycle_data(result, [j % n_g for j in range(n_g * len(speeds))],
                                [speeds[j // n_g] for j in range(n_g * len(speeds))], skip=SETTLE)
    return data


def _commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="docs/calibration.md")
    ap.add_argument("--figures", default="docs/figures")
    ap.add_argument("--amplitude", type=float, default=0.01, help="x_fc perturbation half-width (m)")
    ap.add_argument("--random-grounds", type=int, default=27)
    ap.add_argument("--cycles", type=int, default=30, help="cycles per probing walk")
    ap.add_argument("--store", default="afcjax/control/data/" + calibrate.CALIBRATION_FILE,
                    help="where the constants go ('' = not stored)")
    args = ap.parse_args(argv)
    afcjax.use_cpu_cores()
    t_start = time.time()
    printed = [(k, c) for _, k, c in grounds()]
    print("1/4 training cycles", file=sys.stderr)
    train = probe_cycles(printed + random_grounds(args.random_grounds, 1), TRAIN_SPEEDS, 1, args.amplitude, args.cycles)
    print("2/4 held-out cycles", file=sys.stderr)
    held_out = probe_cycles(printed + random_grounds(args.random_grounds, 2), TRAIN_SPEEDS, 2, args.amplitude, args.cycles)
    t0 = time.time()
    fit = calibrate.fit_rod_constants(train)
    fit_seconds = time.time() - t0
    print(f"3/4 fit: {fit.constants} ({fit.steps} steps, {fit_seconds:.1f} s)", file=sys.stderr)
    if args.store:
        record = dict(constants={f: float(getattr(fit.constants, f)) for f in calibrate.FREE_CONSTANTS},
                      command="python -m analysis.calibration " + " ".join(argv if argv is not None else sys.argv[1:]),
                      commit=_commit(), date=datetime.date.today().isoformat(), machine=f"{os.cpu_count()} CPU cores",
                      training_cycles=len(train), held_out_cycles=len(held_out), steps=fit.steps,
                      converged=fit.converged, ground_lambda_range=[float(fit.ground_lambda.min()), float(fit.ground_lambda.max())])
        with open(args.store, "w") as fh:
            json.dump(record, fh, indent=2)
            fh.write("\n")
    print("4/4 the presets on the 27 grounds", file=sys.stderr)
    named = {name: (name, {}, {}) for name in presets.AFC_PRESETS}
    results = check_presets(CHECK_SPEEDS, CHECK_CYCLES, named)
    rows = tracking_rows(results, CHECK_SPEEDS, CHECK_CYCLES, SETTLE, named)
    print("   ablations of the calibrated preset", file=sys.stderr)
    ablation = tracking_rows(check_presets(CHECK_SPEEDS, CHECK_CYCLES, ABLATIONS), CHECK_SPEEDS, CHECK_CYCLES, SETTLE,
                             ABLATIONS)

    print("   Fig. 5 with the calibrated preset at 0.45 m/s on 0.18 m steps", file=sys.stderr)
    fig5 = fig5_over_calibrated()
    models = {"paper rod": rod.PAPER_ROD, "calibrated rod": fit.constants}
    held = {m: calibrate.one_cycle_errors(c, held_out) for m, c in models.items()}
    held_lam = {m: calibrate.identified_lambda(c, held_out._asdict()) for m, c in models.items()}
    own = {name: preset_cycles(results[name], CHECK_SPEEDS) for name in results}
    own_err = {name: calibrate.one_cycle_errors(presets.afc_preset(name)[1].rod, data,
                                                lam_min=float(presets.afc_preset(name)[1].lam_min))
               for name, data in own.items()}
    figure = os.path.join(args.figures, "calibration.png")
    _plot(figure, held_out, models, held_lam, results, own, fit)
    _write(args, fit, fit_seconds, train, held_out, held, held_lam, rows, ablation, own_err, figure, fig5,
           time.time() - t_start)
    print(open(args.out).read())
    return 0


def _plot(path, held_out, models, held_lam, results, own, fit):
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.6))
    ax = axes[0]
    for (name, constants), colour in zip(models.items(), ("tab:red", "tab:blue")):
        pred = calibrate.one_cycle_predictions(constants, held_out)
        ax.plot(held_out.u_f, pred, ".", ms=2, color=colour, alpha=0.5, label=f"{name}")
    lim = [0.2, 1.0]
    ax.plot(lim, lim, "k-", lw=0.8, label="prediction = measurement")
    ax.set(xlim=lim, ylim=lim, xlabel="measured u_f (m/s)", ylabel="eq. (1) with the previous cycle's lambda (m/s)",
           title=f"One-cycle prediction, held-out probing cycles\n(n = {len(held_out)}, |lambda| <= 1)")
    ax.legend(fontsize=8, markerscale=4)
    ax = axes[1]
    bins = np.linspace(-4, 2, 61)
    for (name, _), colour in zip(models.items(), ("tab:red", "tab:blue")):
        ax.hist(np.clip(held_lam[name], -4, 2), bins=bins, color=colour, alpha=0.6, label=name)
    ax.axvspan(-1, 1, color="0.9", zorder=-1, label="|lambda| <= 1 (paper, B.13)")
    ax.set(xlabel="lambda identified by eq. (2), exact, unclipped (clipped to [-4, 2] for display)",
           ylabel="cycles", title="Identified lambda on held-out probing cycles")
    ax.legend(fontsize=8)
    ax = axes[2]
    n_g = len(grounds())
    for (name, result), colour in zip(results.items(), ("tab:gray", "tab:blue", "tab:orange")):
        uf, done = np.asarray(result.records.u_f), np.asarray(result.cycles)
        for i, u in enumerate(CHECK_SPEEDS):
            for j in range(i * n_g, (i + 1) * n_g):
                n = int(done[j])
                ax.plot(np.arange(1, n + 1), uf[j, :n], "-", lw=0.5, color=colour, alpha=0.35,
                        label=name if (i == 0 and j == 0) else None)
    for u in CHECK_SPEEDS:
        ax.axhspan(0.95 * u, 1.05 * u, color="0.85", zorder=-1)
    ax.set(xlabel="cycle (1-based)", ylabel="u_f (m/s)", ylim=(0, 1.1),
           title="AFC presets, 27 grounds x u_fd 0.35/0.45/0.6/0.75 m/s\n(grey bands: u_fd +- 5 %)")
    for line in ax.legend(fontsize=8, loc="upper right").get_lines():
        line.set_linewidth(2.5)
        line.set_alpha(1.0)
    fig.suptitle(f"Rod model calibrated on continuous ground: c_K = {fit.constants.kinetic_gain:.3f}, "
                 f"c_W = {fit.constants.work_gain:.3f}, kappa = {fit.constants.radius_weight:.3f} "
                 f"(paper rod 0.75, 0.75, 1)", fontsize=11)
    fig.tight_layout()
    os.makedirs(os.path.dirname(path), exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _worst(error: float) -> str:
    return "a walk fell" if not np.isfinite(error) else f"{error * 100:.1f} %"


def _pct(x, q):
    return f"{np.percentile(x, q) * 100:.2f} %"


def _table(rows) -> list[str]:
    lines = ["| configuration | u_fd (m/s) | completed | holds 5 % | worst error | lambda median | lambda in [-1, 1] | lambda at its clip |",
             "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"]
    for r in rows:
        lines.append(f"| {r['preset']} | {r['u_fd']} | {r['completed']}/27 | {r['within_5']}/27 | {_worst(r['worst'])} | "
                     f"{r['lam_median']:.2f} | {r['lam_in_unit'] * 100:.0f} % | {r['lam_at_clip'] * 100:.0f} % |")
    return lines


def _fig5_lines(fig5) -> list[str]:
    from afcjax.control.strategy import VARIANTS
    from afcjax.paper import scenario

    walks, cycles = fig5
    widths = sorted(walks.width.unique())
    lines = [f"## 5. Out of sample: Fig. 5 with the calibrated preset at {SLOW_FIG5_SPEED} m/s on 0.18 m steps", "",
             f"`reproduce.fig5_cases(preset=\"calibrated\", u_fd={SLOW_FIG5_SPEED}, gait_preset=\"literal\")`: "
             f"k = {scenario.FIG5_STIFFNESS:.3g} N/m, c = {scenario.FIG5_DAMPING:.3g} N*s/m, span step {scenario.FIG5_STEP}, "
             "the strategy as printed (`StrategyParams.paper`: eq. (2) every cycle, eq. (6) as printed, no slow-down, no "
             "held lambda) over `afc_preset(\"calibrated\")`, on the paper's fixed L_Sd = 0.18 m. Cells: `walks`, or the "
             "status @ the 1-based cycle it fell in. Every walk falls on the continuous ground before the pothole, so the "
             "calibrated preset's pothole runs use u_fd = 0.6 m/s, the speed of its 0.18 m step (`presets.POTHOLE_SPEEDS`); "
             "their results, against every claim of the paper, are in [paper-claims.md](paper-claims.md).", "",
             "| variant | " + " | ".join(f"{w:.2f}" for w in widths) + " |", "|---|" + "---|" * len(widths)]
    for variant in VARIANTS:
        sub = walks[walks.variant == variant].sort_values("width")
        lines.append(f"| {variant} | " + " | ".join(
            "walks" if r.completed else f"{r.status} @{int(r.fall_cycle)}" for r in sub.itertuples()) + " |")
    trace = cycles[(cycles.variant == "both") & (np.isclose(cycles.width, 0.23))]
    lines += ["", "The walk \"both\" at W = 0.23 m, cycle by cycle (m, m/s):", "",
              "| cycle | L_S | x_i | x_fc | x_f | u_f | u_fd | lambda |", "| ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"]
    for r in trace.itertuples():
        lines.append(f"| {r.cycle} | {r.step_length:.3f} | {r.x_i:.3f} | {r.x_fc:.3f} | {r.x_f:.3f} | {r.u_f:.3f} | "
                     f"{r.u_fd:.3f} | {r.lam:.2f} |")
    return lines + [""]


def _write(args, fit, fit_seconds, train, held_out, held, held_lam, rows, ablation, own_err, figure, fig5, seconds):
    c = fit.constants
    lines = [
        "# The rod model calibrated to the robot",
        "",
        f"Generated by `python -m analysis.calibration --out {args.out}` ({seconds / 60:.1f} min on "
        f"{os.cpu_count()} CPU cores, commit {_commit()}, {datetime.date.today().isoformat()}). No pothole case is used.",
        "The model and why it is calibrated: docs/rod-model.md section 11; the code: `afcjax/control/calibrate.py`.",
        "",
        "## 1. Data and fit",
        "",
        f"- Training: {len(train)} cycles of `ProbingAFC` walks (the AFC with x_fc moved by a pseudo-random "
        f"+-{args.amplitude} m every cycle) on the 27 printed grounds and {args.random_grounds} random ones, "
        f"u_fd = {', '.join(str(u) for u in TRAIN_SPEEDS)} m/s, {args.cycles} cycles each, cycles 2 .. end-1 "
        "with u_i, u_f > 0.2 m/s.",
        f"- Held out: {len(held_out)} cycles, same set-up on other seeds and {args.random_grounds} other random grounds.",
        f"- Fit: c_K, c_W, kappa and one lambda per ground, residual (U - u_f)/u_f per cycle plus 1.0 lambda_g; "
        f"Levenberg-Marquardt (optimistix), exact Jacobian by autodiff, float64: {fit.steps} steps, {fit_seconds:.1f} s, "
        f"converged: {fit.converged}.",
        "",
        "| constant | paper rod | calibrated |",
        "| --- | ---: | ---: |",
        f"| c_K (kinetic gain) | 0.75 | {c.kinetic_gain:.4f} |",
        f"| c_W (work gain) | 0.75 | {c.work_gain:.4f} |",
        f"| kappa (radius weight) | 1 | {c.radius_weight:.4f} |",
        "",
        f"Per-ground lambda_g at the fit: {fit.ground_lambda.min():.3f} to {fit.ground_lambda.max():.3f}: on this robot the "
        "ground's compliance moves the one-cycle map little; the gait controller's own energy input dominates it.",
        "",
        "## 2. One-cycle prediction and identified lambda on held-out cycles",
        "",
        "Prediction: eq. (1) with lambda identified by eq. (2) on the cycle before, clipped to |lambda| <= 1 (the AFC's own "
        "use), the cycle's measured start state and x_f, against its measured u_f. lambda: eq. (2) exact, unclipped, on each cycle.",
        "",
        "| model | error median | p90 | p95 | max | lambda median | lambda in [-1, 1] |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for m in held:
        e, lam = held[m], held_lam[m]
        lines.append(f"| {m} | {_pct(e, 50)} | {_pct(e, 90)} | {_pct(e, 95)} | {e.max() * 100:.1f} % | "
                     f"{np.median(lam):.2f} | {np.mean(np.abs(lam) <= 1) * 100:.0f} % |")
    lines += [
        "",
        "These cycles are perturbed on purpose (x_fc +-0.01 m every cycle), so consecutive cycles differ and the "
        "previous cycle's lambda is a poorer guess than in an undisturbed walk (section 3).",
        "",
        "## 3. The AFC presets on the 27 grounds",
        "",
        f"Cycles {SETTLE}-{CHECK_CYCLES - 1} of {CHECK_CYCLES}-cycle walks (1-based cycles {SETTLE + 1}-{CHECK_CYCLES}), walks starting with the CoM at u_fd. "
        "holds = completed with max |u_f - u_fd| / u_fd < 5 %. lambda: the command's lambda on those cycles; at clip: at "
        "the preset's lambda bound. In-sample: the calibrated preset's relaxation was chosen on these walks (section 4).",
        "",
    ] + _table(rows)
    lines += ["", "Ablations of the calibrated preset (same walks; each changes one thing):", ""] + _table(ablation)
    lines += ["", "One-cycle prediction on the presets' own cycles (all speeds, cycles 11 on, each preset's own rod and lambda bounds):", "",
              "| preset | cycles | error median | p95 | max |", "| --- | ---: | ---: | ---: | ---: |"]
    for name, e in own_err.items():
        if e.size:
            lines.append(f"| {name} | {e.size} | {_pct(e, 50)} | {_pct(e, 95)} | {e.max() * 100:.1f} % |")
        else:
            lines.append(f"| {name} | 0 | - | - | - |")
    lines += ["", f"![calibration]({os.path.relpath(figure, os.path.dirname(args.out))})", ""]
    with open(args.out, "w") as fh:
        fh.write("\n".join(lines))
        fh.write(_EXPLANATION)
        fh.write("\n" + "\n".join(_fig5_lines(fig5)))


_EXPLANATION = """
## 4. What the calibrated preset adds to the paper's law, and why

The calibrated preset (`afcjax.control.presets.afc_preset("calibrated", u_fd)`) runs the printed first-order eqs. (2)
and (3) (`AFC(mode="paper")`) with |lambda| <= 1 on the calibrated rod, with no tracking offset and no x_fc floor.
One addition, chosen on continuous ground only and ablated above:

- **Relaxation alpha(u_fd)** (`AFCParams.relaxation`; the paper's law is alpha = 1): 0.55 up to 0.45 m/s, 0.75 from
  0.6 m/s, linear between (`presets.CALIBRATED_RELAXATION`). With a fixed step L_S the next cycle starts
  x_i' = L_S - x_f behind its foot. The deadbeat law sets x_f so that U = u_fd; at the fixed point u_i = u_f = u_fd and,
  with the calibrated constants (c_K > 1: the motors add kinetic energy every cycle), the x_f it needs falls as x_i
  grows: dx_f/dx_i = x_i / x_f > 1. So x_i' = L_S - x_f(x_i) has a multiplier below -1, a period-2 oscillation that
  grows (the paper's rod, c_K = 3/4 < 1, has |dx_f/dx_i| < 1 and is stable). Relaxed, the multiplier is
  1 - alpha (1 + x_i/x_f): stable for alpha below about 0.9. A small alpha slows the loop against lambda's one-cycle
  lag: at 0.75 m/s alpha = 0.55 oscillates with a period of about 5 cycles. The two points are the values that held
  the most walks in scans of alpha = 0.3-1 at each speed (in-sample for the tables above).

Kept from the robust preset: the step length of the desired speed (0.3 s a step, `AFCParams.step_exponent` = 1); slow
walks need shorter steps (the row "fixed L_S = 0.18 m").

Tried and left out (rows above): the tracking offset (last cycle's x_fc - x_f added to the command) and the
over-the-foot step rule (`AFCParams.pass_speed`: when eq. (3) brakes, the step is shortened so that the next cycle starts
at most sqrt(y (U^2 - v^2) / g) behind its foot; it changes the step, never u_fd or x_fc). Neither holds more walks.

**Where it falls short**: a walk that starts far from u_fd (the rows "start at hip 0.7 m/s": the CoM at about 0.54 m/s
against u_fd = 0.35 or 0.45) brakes by eq. (3) within one or two cycles and leaves the CoM too far behind the next foot
to pass over it. The robust preset's x_fc floor exists for this; the paper gives no rule for it. Section 5 shows the same
fall at the start of every Fig. 5 walk.
"""


if __name__ == "__main__":
    sys.exit(main())
