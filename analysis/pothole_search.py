"""Evaluate pothole-controller configurations side by side: the tool behind docs/potholes.md's exploration numbers.

    python -m analysis.pothole_search CONFIGS.json --out RESULTS.jsonl [--mc 40] [--seed0 1000]

CONFIGS.json is a list of objects, each one configuration of the robust preset:

    [{"u": 0.6}, {"u": 0.6, "vault_guard": 0.0}, {"u": 0.75, "plan": 0.18, "afc.relaxation": 0.5}]

``u``: u_fd (m/s, default 0.45); ``plan``: the plan step L_Sd (m; default ``presets.pothole_gait``'s, x_fc
scaled with it); ``afc.F`` / ``gait.F``: AFCParams / GaitParams fields; every other key a ``StrategyParams``
field. Per configuration, in two batched calls for all of them: the whole strategy on the Fig. 5 ground for
widths 0.19-0.31 m (20 cycles) and ``--mc`` random series (``pothole_presets.MC_DIST``, seeds ``--seed0`` on,
45 cycles). One JSON line per configuration: the Fig. 5 cells (``.`` = walked, else the status letter and the
1-based fall cycle), the completed series and how the others fell, by the role of the cycle they fell in
(A adjustment, S span, R recovery, T the cycle after it, N any other).
"""
from __future__ import annotations

import argparse
import collections
import json
import sys
import time

import numpy as np

from afcjax.control.afc import AFCParams
from afcjax.control.presets import pothole_gait
from afcjax.control.strategy import PotholeStrategy, StrategyParams
from afcjax.paper import generator as terrain_gen
from afcjax.paper import scenario
from afcjax.physics.params import RobotParams
from afcjax.sim import status as st
from afcjax.sim.batch import simulate_batch, stack
from afcjax.sim.types import WalkParams
from analysis.pothole_presets import MC_CYCLES, MC_DIST, WIDE


def build(config: dict):
    """(GaitParams, StrategyParams, Placement) of one configuration (see the module doc)."""
    u = config.get("u", 0.45)
    afc = AFCParams(desired_speed=u, **{k[4:]: v for k, v in config.items() if k.startswith("afc.")})
    gait = pothole_gait(u, "robust")
    if "plan" in config:
        L = config["plan"]
        gait = gait.replace(step_length=L, final_com_x=float(gait.final_com_x) * L / float(gait.step_length))
    gait = gait.replace(**{k[5:]: v for k, v in config.items() if k.startswith("gait.")})
    policy = StrategyParams(afc, **{k: v for k, v in config.items() if "." not in k and k not in ("u", "plan")})
    return gait, policy, scenario.Placement.for_robot(gait=gait, anchor="landing")


def role(cycle: int, span_cycles: set) -> str:
    """A/S/R/T/N: the role of a 0-based cycle relative to the series' span cycles (module doc)."""
    return ("A" if cycle + 1 in span_cycles else "S" if cycle in span_cycles else "R" if cycle - 1 in span_cycles
            else "T" if cycle - 2 in span_cycles else "N")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("configs", help="JSON file: a list of configurations")
    parser.add_argument("--out", required=True, help="JSON-lines results, one line per configuration")
    parser.add_argument("--mc", type=int, default=40, help="random series per configuration (0: Fig. 5 only)")
    parser.add_argument("--seed0", type=int, default=1000, help="first random-series seed")
    args = parser.parse_args(argv)
    configs = json.load(open(args.configs))
    fig5, fig5_of, mc, mc_of = [], [], [], []
    for i, config in enumerate(configs):
        gait, policy, placement = build(config)
        for width in WIDE:
            fig5.append(WalkParams(RobotParams(), scenario.fig5(width, placement=placement).terrain, gait, policy))
            fig5_of.append(i)
        for seed in range(args.seed0, args.seed0 + args.mc):
            sc = terrain_gen.random_scenario(seed, MC_DIST, placement=placement)
            mc.append(WalkParams(RobotParams(), sc.terrain, gait, policy))
            mc_of.append((i, set((np.asarray(sc.pothole_step) - 1).tolist())))
    t0 = time.time()
    print(f"{len(fig5)} Fig. 5 walks, {len(mc)} random series ...", file=sys.stderr, flush=True)
    r = simulate_batch(stack(fig5), PotholeStrategy(), max_cycles=20, max_time=14.0)
    f_status, f_cycles = np.asarray(r.status), np.asarray(r.cycles)
    if mc:
        r = simulate_batch(stack(mc), PotholeStrategy(), max_cycles=MC_CYCLES, max_time=0.6 * MC_CYCLES + 2.0)
        m_status, m_cycles = np.asarray(r.status), np.asarray(r.cycles)
    print(f"{time.time() - t0:.0f} s", file=sys.stderr, flush=True)
    fig5_of = np.asarray(fig5_of)
    with open(args.out, "w") as fh:
        for i, config in enumerate(configs):
            cells = ["." if s == st.COMPLETED else st.name(int(s))[0] + str(int(c) + 1)
                     for s, c in zip(f_status[fig5_of == i], f_cycles[fig5_of == i])]
            row = dict(config=config, fig5=cells.count("."), fig5_cells=" ".join(cells))
            if mc:
                mine = [j for j, (k, _) in enumerate(mc_of) if k == i]
                falls = collections.Counter(st.name(int(m_status[j]))[0] + role(int(m_cycles[j]), mc_of[j][1])
                                            for j in mine if m_status[j] != st.COMPLETED)
                row.update(mc=int(sum(m_status[j] == st.COMPLETED for j in mine)), mc_n=len(mine),
                           mc_falls=dict(sorted(falls.items())))
            fh.write(json.dumps(row) + "\n")
            print(json.dumps(row))
    return 0


if __name__ == "__main__":
    sys.exit(main())
