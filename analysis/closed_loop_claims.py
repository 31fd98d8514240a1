"""The paper's Table 1 and section 3.1.3 deductions checked on the closed-loop simulation.

From the AFC's settled walk (u_fd = 0.5 m/s, cycles 0-19), cycle n = 20 is changed once and the
following cycles are recorded:

- 3.1.3 (1)-(3): step length L_S(n) = (1 + kappa) L_Sd, kappa in {-0.3, -0.1, 0.1, 0.3}, the AFC choosing
  x_fc as usual. Claims: lambda identified on cycle n moves opposite to L_S (1), the next x_i moves with
  L_S (2), u_f(n) - u_fd has the sign of the change (3);
- Table 1, gait 1: x_fc(n) = the AFC's command + delta, delta = +-0.01 m, L_S fixed: u_f(n) moves with
  x_fc, x_ic = L_S - x_f against it;
- Table 1, gait 3: L_S(n) = (1 +- 0.1) L_Sd with x_fc held at the last cycle's command: u_f(n)
  unchanged, x_ic moves with L_S.

Each change is compared with the unchanged walk on the same ground (3 grounds: Table 3 x 4's 12e4/3200
and 48e4/200, PVC), one batch. Prints a claims table (markdown).

    python -m analysis.closed_loop_claims        (about 2 minutes on 2 CPU cores)
"""
from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import jax.numpy as jnp
import numpy as np

import afcjax
from afcjax._struct import pytree_dataclass

CHANGE_CYCLE = 20
CYCLES = 26
U_FD = 0.5
GROUNDS = {"12e4 / 3200": (12e4, 3200.0), "48e4 / 200": (48e4, 200.0), "PVC": (9.7e4, 115.0)}


@pytree_dataclass
class OneChangeParams:
    """AFC parameters plus one cycle's change: L_S scale, x_fc offset (m), whether x_fc is held."""

    afc: Any
    step_scale: Any = 1.0
    final_x_delta: Any = 0.0
    hold_final_x: Any = 0.0


class OneChangeState(NamedTuple):
    afc: Any
    cycle: Any
    last_final_x: Any


@dataclasses.dataclass(frozen=True)
class OneChange:
    """The AFC with cycle ``CHANGE_CYCLE`` changed as ``OneChangeParams`` says (analysis only)."""

    afc: afcjax.AFC = afcjax.AFC()

    def init(self, params):
        command, state = self.afc.start(params.gait, params.policy.afc)
        return command, OneChangeState(state, jnp.int32(0), command.final_com_x)

    def update(self, params, state, record):
        p, n = params.policy, state.cycle + 1
        now = n == CHANGE_CYCLE
        nominal = jnp.asarray(params.gait.step_length)
        step = jnp.where(now, p.step_scale * nominal, nominal)
        command, afc_state = self.afc.control(p.afc, state.afc, record, step, jnp.asarray(p.afc.desired_speed),
                                                g=params.robot.gravity)
        x = jnp.where(now & (p.hold_final_x > 0.5), state.last_final_x, command.final_com_x)
        command = command._replace(final_com_x=x + jnp.where(now, p.final_x_delta, 0.0))
        return command, OneChangeState(afc_state, n, command.final_com_x)


CHANGES = {
    "none": dict(),
    **{f"L_S x {1 + k:g}": dict(step_scale=1 + k) for k in (-0.3, -0.1, 0.1, 0.3)},
    **{f"x_fc {d:+g} m": dict(final_x_delta=d) for d in (-0.01, 0.01)},
    **{f"L_S x {1 + k:g}, x_fc held": dict(step_scale=1 + k, hold_final_x=1.0) for k in (-0.1, 0.1)},
}


def run():
    cases = [(g, c) for g in GROUNDS for c in CHANGES]
    params = afcjax.stack([
        afcjax.WalkParams(afcjax.RobotParams(), afcjax.flat_ground(*GROUNDS[g]), afcjax.GaitParams(),
                          OneChangeParams(afcjax.AFCParams(desired_speed=U_FD), **CHANGES[c]))
        for g, c in cases])
    r = afcjax.simulate_batch(params, OneChange(), max_cycles=CYCLES, max_time=0.6 * CYCLES + 2)
    rec = {k: np.asarray(getattr(r.records, k)) for k in ("u_f", "x_f", "x_i", "lam", "step_length", "x_fc")}
    n = CHANGE_CYCLE
    out = {}
    for j, (g, c) in enumerate(cases):
        out[g, c] = dict(
            ok=int(r.cycles[j]) > n + 1,
            lam_n=rec["lam"][j, n + 1],  # identified on cycle n, in force during n + 1
            lam_prev=rec["lam"][j, n],
            x_i_next=rec["x_i"][j, n + 1],
            x_ic_next=rec["step_length"][j, n] - rec["x_f"][j, n],
            u_f=rec["u_f"][j, n],
            step=rec["step_length"][j, n],
        )
    return out


def claims(out) -> list[tuple[str, str, str, bool]]:
    rows = []
    for g in GROUNDS:
        base = out[g, "none"]
        for k in (-0.3, -0.1, 0.1, 0.3):
            o = out[g, f"L_S x {1 + k:g}"]
            if not o["ok"]:  # lambda_n and the next x_i need the cycle after the change
                rows.append((g, f"3.1.3 (1), (2) L_S x {1 + k:g}", "the walk fell in cycle n + 1", False))
            else:
                d_lam = (o["lam_n"] - o["lam_prev"]) - (base["lam_n"] - base["lam_prev"])
                rows.append((g, f"3.1.3 (1) L_S x {1 + k:g}: lambda moves opposite", f"d lambda = {d_lam:+.3f}",
                             bool(np.sign(d_lam) == -np.sign(k))))
                d_xi = o["x_i_next"] - base["x_i_next"]
                rows.append((g, f"3.1.3 (2) L_S x {1 + k:g}: next x_i moves with L_S", f"d x_i = {d_xi:+.4f} m",
                             bool(np.sign(d_xi) == np.sign(k))))
            d_u = o["u_f"] - U_FD
            rows.append((g, f"3.1.3 (3) L_S x {1 + k:g}: u_f - u_fd has its sign", f"u_f - u_fd = {d_u:+.4f} m/s",
                         bool(np.sign(d_u) == np.sign(k))))
        for d in (-0.01, 0.01):
            o = out[g, f"x_fc {d:+g} m"]
            du, dx = o["u_f"] - base["u_f"], o["x_ic_next"] - base["x_ic_next"]
            rows.append((g, f"Table 1 gait 1, x_fc {d:+g} m: u_f with, x_ic against",
                         f"d u_f = {du:+.4f} m/s, d x_ic = {dx:+.4f} m", bool(np.sign(du) == np.sign(d) == -np.sign(dx))))
        for k in (-0.1, 0.1):
            o = out[g, f"L_S x {1 + k:g}, x_fc held"]
            du, dx = o["u_f"] - base["u_f"], o["x_ic_next"] - base["x_ic_next"]
            rows.append((g, f"Table 1 gait 3, L_S x {1 + k:g}: u_f unchanged (< 1 %), x_ic with L_S",
                         f"d u_f = {du:+.4f} m/s, d x_ic = {dx:+.4f} m",
                         bool(abs(du) < 0.01 * U_FD and np.sign(dx) == np.sign(k))))
    return rows


def main() -> int:
    out = run()
    fell = [key for key, o in out.items() if not o["ok"]]
    print(f"walks that fell before cycle {CHANGE_CYCLE + 2}: {fell or 'none'}\n")
    print("| ground | claim | measured | holds |\n|---|---|---|---|")
    rows = claims(out)
    for g, claim, measured, holds in rows:
        print(f"| {g} | {claim} | {measured} | {'yes' if holds else 'no'} |")
    print(f"\n{sum(h for *_, h in rows)} / {len(rows)} hold")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
