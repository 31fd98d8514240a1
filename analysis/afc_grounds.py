"""AFC against the fixed gait on the paper's continuous grounds (issue #3's acceptance table).

Grounds: the 25 (k, c) pairs of Tables 3 x 4 and the two Table 2 materials (PVC, poplar board).
For each ground and each desired speed u_fd the AFC walks ``cycles`` cycles; the fixed nominal gait
walks the same grounds as the baseline. Reported per walk: status, cycles completed, and the largest
relative speed error max |u_f - u_fd| / u_fd over cycles ``settle`` .. end (for the fixed gait, the
drift: max |u_f - mean u_f| / mean u_f over the same cycles, and its mean speed). The AFC walks start
with the CoM at u_fd (``matched_initial_speed``; ``--start nominal`` for the nominal 0.7 m/s hip speed).

    python -m analysis.afc_grounds --out docs/afc-grounds.md --csv docs/afc-grounds.csv   (about 4 minutes on 2 CPU cores)
"""
from __future__ import annotations

import argparse
import time

import jax
import numpy as np
import pandas as pd

import afcjax
from afcjax.control import rod
from afcjax.sim import status as st
from afcjax.sim.initial import initial_state

TABLE34 = [(k * 1e4, c * 1e4) for k in (3, 6, 12, 24, 48) for c in (0.02, 0.08, 0.32, 1.28, 5.12)]
TABLE2 = [("PVC", 9.7e4, 115.0), ("poplar board", 69e4, 35.0)]


def grounds() -> list[tuple[str, float, float]]:
    """(name, k in N/m, c in N*s/m) of the 27 continuous grounds."""
    return [("Table 3x4", k, c) for k, c in TABLE34] + list(TABLE2)


def matched_initial_speed(afc_params) -> float:
    """Hip speed (m/s) at the first touchdown for which the CoM starts at u_fd.

    The initial state (``afcjax.sim.initial.initial_state``: feet at rest, hip moving) is linear in the hip speed,
    so the CoM speed per unit hip speed is evaluated once for the AFC's first command.
    """
    gait = afcjax.GaitParams(initial_speed=1.0)
    params = afcjax.WalkParams(afcjax.RobotParams(), afcjax.flat_ground(48e4, 100.0), gait, afc_params)
    command, _ = afcjax.AFC().init(params)
    q, qd = initial_state(params, command)
    com_speed = jax.jvp(lambda qq: afcjax.com_position(params.robot, qq), (q,), (qd,))[1][0]
    return float(afc_params.desired_speed) / float(com_speed)


def _walks(policy, policy_params: list, cycles: int, matched: bool = False):
    def gait(pp):
        return afcjax.GaitParams(initial_speed=matched_initial_speed(pp)) if matched else afcjax.GaitParams()

    params = [afcjax.WalkParams(afcjax.RobotParams(), afcjax.flat_ground(k, c), gait(pp), pp)
              for pp in policy_params for _, k, c in grounds()]
    return afcjax.simulate_batch(afcjax.stack(params), policy, max_cycles=cycles, max_time=0.5 * cycles + 2.0)


def rod_prediction_error(records, j: int, first: int, last: int) -> np.ndarray:
    """|U_rod - u_f| / u_f of walk j's cycles first..last-1: the rod model's one-cycle prediction (eq. 1 with
    the command's lambda, identified on the cycle before, the measured start state and the measured x_f)
    against the measured end velocity. Dimensionless, shape (last - first,)."""
    r = {name: np.asarray(getattr(records, name))[j, first:last] for name in ("lam", "v_i", "u_i", "x_i", "x_f", "y_i", "u_f")}
    predicted = np.asarray(jax.vmap(rod.rod_velocity)(r["lam"], r["v_i"], r["u_i"], r["x_i"], r["x_f"], r["y_i"]))
    return np.abs(predicted - r["u_f"]) / r["u_f"]


def _rows(result, controller: str, speeds, cycles: int, settle: int) -> list[dict]:
    uf = np.asarray(result.records.u_f)
    rows = []
    for j in range(uf.shape[0]):
        name, k, c = grounds()[j % len(grounds())]
        n = int(result.cycles[j])
        tail = uf[j, settle:n]
        u_fd = speeds[j // len(grounds())] if speeds else float("nan")
        ref = u_fd if speeds else (tail.mean() if tail.size else float("nan"))
        err = float(np.max(np.abs(tail - ref)) / ref) if tail.size else float("nan")
        status = st.name(int(result.status[j]))
        rod_err = rod_prediction_error(result.records, j, settle, n) if speeds and n > settle else np.array([np.nan])
        rows.append(dict(controller=controller, u_fd=u_fd, ground=name, k=k, c=c, status=status, cycles=n,
                         mean_u_f=float(tail.mean()) if tail.size else float("nan"), max_rel_error=err,
                         holds=bool(status == "completed" and n >= cycles and err < 0.05),
                         rod_error_median=float(np.median(rod_err)), rod_error_max=float(np.max(rod_err))))
    return rows


def run(speeds=(0.45, 0.6, 0.75), cycles: int = 55, settle: int = 9, matched: bool = True) -> pd.DataFrame:
    """One batched AFC run (all speeds x grounds) and one fixed-gait run; a row per walk.

    matched: the AFC walks start with the CoM at u_fd (``matched_initial_speed``); otherwise at the
    nominal ``GaitParams.initial_speed``, as the fixed gait always does.
    """
    afc = _walks(afcjax.AFC(), [afcjax.AFCParams(desired_speed=u) for u in speeds], cycles, matched)
    fixed = _walks(afcjax.FixedGait(), [()], cycles)
    return pd.DataFrame(_rows(afc, "afc", list(speeds), cycles, settle) + _rows(fixed, "fixed", [], cycles, settle))


def to_markdown(df: pd.DataFrame, seconds: float, cycles: int, settle: int, matched: bool = True) -> str:
    afc, p = afcjax.AFC(), afcjax.AFCParams()
    speeds = sorted(df[df.controller == "afc"].u_fd.unique())
    if matched:
        start = ("AFC walks start with the CoM at u_fd (hip speed "
                 + ", ".join(f"{matched_initial_speed(afcjax.AFCParams(desired_speed=u)):.3f}" for u in speeds)
                 + f" m/s at the first touchdown); the fixed gait at the nominal {float(afcjax.GaitParams().initial_speed):g} m/s. ")
    else:
        start = f"All walks start at the nominal hip speed {float(afcjax.GaitParams().initial_speed):g} m/s. "
    lines = [f"# AFC vs the fixed gait on the 27 continuous grounds ({cycles} cycles)", "",
             "Generated by `python -m analysis.afc_grounds --out docs/afc-grounds.md` "
             f"({seconds:.0f} s wall). AFC: `afcjax.AFC()` defaults (mode {afc.mode!r}, lambda in "
             f"[{float(p.lam_min):g}, {float(p.lam_max):g}], relaxation {float(p.relaxation):g}, tracking offset, "
             f"L_S = {float(afcjax.GaitParams().step_length):g} m (u_fd / {float(p.step_speed):g} m/s)^{float(p.step_exponent):g}). "
             + start +
             f"err = max |u_f - u_fd| / u_fd over cycles {settle + 1}-{cycles}; "
             "for the fixed gait, the drift max |u_f - mean| / mean over the same cycles. "
             "holds = completed all cycles with err < 5 %.", ""]
    summary = df[df.controller == "afc"].groupby("u_fd").holds.agg(["sum", "count"])
    lines += ["| u_fd (m/s) | grounds where the AFC holds 5 % |", "|---|---|"]
    lines += [f"| {u:.2f} | {int(r['sum'])} / {int(r['count'])} |" for u, r in summary.iterrows()]
    afc_rows = df[df.controller == "afc"]
    lines += ["", "The rod model's one-cycle prediction of u_f (eq. 1 with the command's lambda, identified on the "
              "cycle before, the measured start state and the measured x_f), relative error over the same cycles, "
              "per ground: median of the per-ground medians "
              f"{100 * afc_rows.rod_error_median.median():.1f} %, largest per-ground median "
              f"{100 * afc_rows.rod_error_median.max():.1f} %, largest single cycle {100 * afc_rows.rod_error_max.max():.1f} %; "
              f"grounds x speeds with a median below 5 %: {int((afc_rows.rod_error_median < 0.05).sum())} / {len(afc_rows)} "
              "(columns rod_error_median, rod_error_max of the CSV)."]
    lines += ["", "| ground | k (N/m) | c (N*s/m) | fixed: status, cycles, mean u_f, drift |"
              + "".join(f" AFC u_fd={u:.2f}: status, cycles, err |" for u in sorted(df[df.controller == 'afc'].u_fd.unique())),
              "|---|---|---|---|" + "---|" * df[df.controller == "afc"].u_fd.nunique()]
    fixed = df[df.controller == "fixed"].reset_index(drop=True)
    for i, f in fixed.iterrows():
        cells = [f"{f.ground}", f"{f.k:.3g}", f"{f.c:.3g}",
                 f"{f.status}, {f.cycles}, {f.mean_u_f:.3f}, {100 * f.max_rel_error:.1f} %"]
        for u in sorted(df[df.controller == "afc"].u_fd.unique()):
            a = df[(df.controller == "afc") & (df.u_fd == u)].reset_index(drop=True).iloc[i]
            cells.append(f"{a.status}, {a.cycles}, {100 * a.max_rel_error:.1f} %")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", help="markdown file to write (default: print)")
    p.add_argument("--csv", help="also write the rows as CSV")
    p.add_argument("--cycles", type=int, default=55)
    p.add_argument("--settle", type=int, default=9, help="records before this index are the transient (index 9 = cycle 10)")
    p.add_argument("--speeds", type=float, nargs="+", default=[0.45, 0.6, 0.75])
    p.add_argument("--start", choices=("matched", "nominal"), default="matched",
                   help="AFC walks start with the CoM at u_fd (default) or at the nominal initial speed")
    args = p.parse_args(argv)
    t0 = time.time()
    df = run(tuple(args.speeds), args.cycles, args.settle, args.start == "matched")
    text = to_markdown(df, time.time() - t0, args.cycles, args.settle, args.start == "matched")
    if args.csv:
        df.to_csv(args.csv, index=False)
    if args.out:
        with open(args.out, "w") as fh:
            fh.write(text)
    else:
        print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
