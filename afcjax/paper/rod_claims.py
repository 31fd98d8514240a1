"""The paper's qualitative claims about the rod model (Appendices A-C, sec. 3.1.3), checked numerically.

``check_paper_claims()`` evaluates each claim on grids over a plausible UABOT box (``_BOX``, y_i = 0.45 m)
in float64 and returns one dict per claim; docs/rod-model.md section 8 states the reading of every
claim. The model itself is ``afcjax.control.rod``.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from afcjax.control.rod import (MODES, STATUS_OK, identify_lambda, rod_beta_sigma, rod_radicand, rod_velocity,
                                safe_sqrt)
from afcjax.control.rod_loop import rod_afc_cycle, rod_afc_periodic_state

_BOX = dict(lam=(-0.5, 0.9), v=(-0.1, 0.1), u=(0.3, 0.8), x_i=(0.06, 0.10), x_f=(0.06, 0.12), L_S=(0.12, 0.27))
"""Plausible UABOT ranges (m, m/s) of the checks; the CoM height is ``_Y``."""
_Y = 0.45
_TIE = 1e-9
"""Differences below this count as equal (the checks run in float64)."""


def _grid(names, n=5, **overrides):
    """Flat float arrays over the product of linspaces of ``_BOX[name]``: n points, or (lo, hi, n) overrides."""
    ranges = {k: (*v, n) for k, v in _BOX.items()} | overrides
    mesh = np.meshgrid(*[np.linspace(*ranges[k]) for k in names], indexing="ij")
    return {k: jnp.asarray(m.ravel()) for k, m in zip(names, mesh)}


def _claim(cid, source, text, holds, **evidence):
    """One row of ``check_paper_claims``: numbers as Python floats/ints."""
    cast = lambda v: v if isinstance(v, str) else (int(v) if np.asarray(v).dtype.kind in "biu" else float(v))
    return dict(id=cid, source=source, claim=text, holds=bool(holds), evidence={k: cast(v) for k, v in evidence.items()})


def _frac(mask):
    """Fraction of True entries."""
    return float(np.mean(np.asarray(mask)))


def _appendix_a_claims():
    """(A.3)-(A.8) on the (lam, v, u, x_i, x_f) grid."""
    p = _grid(("lam", "v", "u", "x_i", "x_f"))
    lam, v, u, x_i, x_f, y = p["lam"], p["v"], p["u"], p["x_i"], p["x_f"], _Y
    u_f = jax.vmap(rod_velocity, (0, 0, 0, 0, 0, None))(lam, v, u, x_i, x_f, y)
    ident = jax.jit(jax.vmap(lambda *a: identify_lambda(*a, y, lam_min=-np.inf, lam_max=np.inf)[0]))
    lam1 = ident(u_f, v, u, x_i, x_f)
    beta2, sigma = rod_beta_sigma(v, u, x_i, x_f, y)
    ok = beta2 > 0  # eq. (2) is defined (real U at lam = 0)
    beta, r_f = safe_sqrt(beta2), jnp.sqrt(x_f**2 + y**2)
    corrected = (2 * beta2 - 4 * r_f * u_f / jnp.sqrt(3 * y) * beta) / (beta2 - sigma)
    printed = (2 * beta2 - 4 * r_f * u_f / (jnp.sqrt(3.0) * y) * beta) / (beta2 - sigma)
    rel = lambda a: (jnp.abs(a - lam1) / jnp.maximum(jnp.abs(lam1), 1e-3))[ok]
    dbeta = jax.vmap(jax.grad(lambda xi, *a: safe_sqrt(rod_beta_sigma(a[0], a[1], xi, a[2], y)[0])))(x_i, v, u, x_f)
    dsigma = jax.vmap(jax.grad(lambda xi, *a: rod_beta_sigma(a[0], a[1], xi, a[2], y)[1]))(x_i, v, u, x_f)
    n = int(jnp.sum(ok))
    return [
        _claim("A3_printed", "eq. (A.3)", "printed (A.3), numerator 2b^2 - 4 R_f u_fd b/(sqrt(3) y_i), equals eq. (2)",
               jnp.max(rel(printed)) < 1e-6, max_rel_err=jnp.max(rel(printed)), median_rel_err=jnp.median(rel(printed)),
               n_points=n),
        _claim("A3_corrected", "eq. (A.3)", "(A.3) with 4 R_f u_fd b/sqrt(3 y_i) equals eq. (2) (one Newton step)",
               jnp.max(rel(corrected)) < 1e-6, max_rel_err=jnp.max(rel(corrected)), n_points=n),
        _claim("A5", "eq. (A.5)", "d beta / d dx <= 0 (where beta is real)", jnp.all(dbeta[ok] <= 0),
               max_dbeta_dx=jnp.max(dbeta[ok]), n_points=n),
        _claim("A8_sigma_positive", "eq. (A.8)", "sigma > 0", jnp.all(sigma > 0), min_sigma=jnp.min(sigma)),
        _claim("A7_sigma_increasing", "eqs. (A.7)-(A.8)", "d sigma / d dx > 0 (printed +12 Ke_i y^3 x/(4y^2+x^2)^2)",
               jnp.all(dsigma > 0), max_dsigma_dx=jnp.max(dsigma), min_dsigma_dx=jnp.min(dsigma)),
    ] + _appendix_a_domains(beta[ok], sigma[ok], r_f[ok], u_f[ok], lam1[ok], (u**2 + v**2)[ok], x_i[ok], y)


def _appendix_a_domains(beta, sigma, r_f, u_f, lam, ke, x_i, y, g=9.81):
    """(A.9)-(A.14) on the points where beta is real, with the brace of (A.3) restored (docs/rod-model.md section 3):
    beta_t = 2 R_f u_f / sqrt(3 y_i) (the beta for U(0) = u_f), Num(beta) = 2 beta^2 - 2 beta_t beta (A.9),
    Den(beta) = beta^2 - sigma, lam = Num / Den (eq. (2), one Newton step), beta_0 of (A.10) read the same way. Points
    whose u_f is not real (the rod does not reach the touchdown at the grid's lambda) are left out."""
    real = np.asarray((u_f > 0) & jnp.isfinite(lam))  # U = 0: the rod stops short (safe_sqrt of a negative radicand)
    beta, sigma, r_f, u_f, lam, ke, x_i = (a[real] for a in (beta, sigma, r_f, u_f, lam, ke, x_i))
    beta_t = 2 * r_f * u_f / jnp.sqrt(3 * y)
    beta_0 = 0.5 * beta_t / (1 + 4 * jnp.sqrt(3.0) * ke * y**2.5 / (g * (x_i**2 + 4 * y**2) ** 2))
    d_num = jax.vmap(jax.grad(lambda b, bt: 2 * b**2 - 2 * bt * b))(beta, beta_t)
    d_den = jax.vmap(jax.grad(lambda b, s: b**2 - s))(beta, sigma)
    below = beta < beta_0
    in_a, in_b = beta > beta_t, beta > jnp.sqrt(sigma)
    positive = lam > _TIE
    a12 = jnp.where(jnp.sqrt(sigma) > beta_t, in_a, in_b)[positive]
    a13 = (in_a & in_b)[~positive]
    return [
        _claim("A10", "eq. (A.10)", "beta_0 < 2 R_f u_fd / sqrt(3 y_i)", jnp.all(beta_0 < beta_t),
               max_ratio=jnp.max(beta_0 / beta_t)),
        _claim("A11", "eq. (A.11)", "d Num / d beta < d Den / d beta where beta < beta_0", jnp.all((d_num < d_den)[below]),
               n_points_below_beta_0=int(jnp.sum(below)), frac_beta_below_beta_t=_frac(beta < beta_t)),
        _claim("A12_A14", "eqs. (A.12), (A.14)", "lam > 0: beta in A (beta > beta_t) where sqrt(sigma) > beta_t, "
               "beta in B (beta > sqrt(sigma)) where sqrt(sigma) < beta_t", jnp.all(a12), frac_agree=_frac(a12),
               n_points=int(jnp.sum(positive))),
        _claim("A13_A14", "eqs. (A.13), (A.14)", "lam <= 0: beta in A and B (beta > beta_t, beta > sqrt(sigma))",
               jnp.all(a13), frac_agree=_frac(a13), n_points=int(jnp.sum(~positive))),
    ]


def _a15_claim():
    """(A.15): lam_n from eq. (2) with x_i = x_id + dx, u_f = u_fd, x_f = x_fc fixed, vs dx = 0."""
    p = _grid(("lam", "v", "u", "x_i", "x_f"))
    u_fd = jax.vmap(rod_velocity, (0, 0, 0, 0, 0, None))(p["lam"], p["v"], p["u"], p["x_i"], p["x_f"], _Y)
    holds, ev = {}, {}
    for mode in MODES:
        ident = jax.jit(jax.vmap(lambda uf, v, u, xi, xf, m=mode: identify_lambda(uf, v, u, xi, xf, _Y, mode=m,
                                                                                 lam_min=-10.0, lam_max=10.0)))
        lam0, st0 = ident(u_fd, p["v"], p["u"], p["x_i"], p["x_f"])
        ok, agree = st0 == STATUS_OK, []
        for dx in (-0.02, -0.01, -0.005, 0.005, 0.01, 0.02):
            lam_n, st = ident(u_fd, p["v"], p["u"], p["x_i"] + dx, p["x_f"])
            ok = ok & (st == STATUS_OK)
            agree.append(lam_n > lam0 + _TIE if dx > 0 else lam_n <= lam0 + _TIE)
        ev[f"{mode}_mean_dlam_for_dx_+0.02"] = jnp.mean((lam_n - lam0)[ok])
        agree = jnp.stack(agree)[:, ok]
        holds[mode] = bool(jnp.all(agree))
        ev[f"{mode}_frac_agree"] = _frac(agree)
        ev[f"{mode}_n_points"] = int(jnp.sum(ok))
    return _claim("A15", "eqs. (4), (A.15)", "on invariant compliance with u_fn = u_fd: lam_n > lam_{n-1} if dx > 0, "
                  "lam_n <= lam_{n-1} if dx <= 0 (judged on eq. (2) in paper mode)", holds["paper"],
                  holds_with_exact_identification=int(holds["exact"]), **ev)


def _monotonicity_claims():
    """Sec. 3.1.2 / App. B on the (lam, v, u, x_i, L_S) grid with x_f = L_S - x_i, and Table 1."""
    p = _grid(("lam", "v", "u", "x_i", "L_S"))
    lam, v, u, x_i, L_S = p["lam"], p["v"], p["u"], p["x_i"], p["L_S"]
    u_cal = lambda xi, ls, lm, vv, uu: rod_velocity(lm, vv, uu, xi, ls - xi, _Y)
    d_xi, d_ls = jax.vmap(jax.grad(u_cal, (0, 1)))(x_i, L_S, lam, v, u)
    ok = jax.vmap(rod_radicand, (0, 0, 0, 0, 0, None))(lam, v, u, x_i, L_S - x_i, _Y) > 0
    d_xi_fixed_xf = jax.vmap(jax.grad(rod_velocity, 3), (0, 0, 0, 0, 0, None))(lam, v, u, x_i, L_S - x_i, _Y)
    dxi_dls = -d_ls[ok] / d_xi[ok]
    grads = jax.vmap(jax.grad(rod_velocity, (3, 4)), (0, 0, 0, 0, 0, None))
    real = jax.vmap(rod_radicand, (0, 0, 0, 0, 0, None))
    q = _grid(("lam", "v", "u", "x_i", "x_f"))
    q_args = (q["lam"], q["v"], q["u"], q["x_i"], q["x_f"], _Y)
    q_ok = real(*q_args) > 0
    g_xi, g_xf = (d[q_ok] for d in grads(*q_args))
    w = _grid(("lam", "v", "u", "x_i", "x_f"), lam=(-1.0, 1.0, 41))
    w_args = (w["lam"], w["v"], w["u"], w["x_i"], w["x_f"], _Y)
    w_ok = real(*w_args) > 0
    w_xf, w_lam = grads(*w_args)[1][w_ok], w["lam"][w_ok]
    return [
        _claim("mono1_xi", "sec. 3.1.2 (1), App. B", "x_i inversely affects u_fcal (L_S fixed, x_f = L_S - x_i)",
               jnp.all(d_xi[ok] < 0), max_du_dxi=jnp.max(d_xi[ok]), max_du_dxi_at_fixed_xf=jnp.max(d_xi_fixed_xf[ok]),
               n_points=int(jnp.sum(ok))),
        _claim("mono2_LS", "sec. 3.1.2 (2), App. B", "with x_i fixed, L_S directly affects u_fcal",
               jnp.all(d_ls[ok] > 0), min_du_dLS=jnp.min(d_ls[ok]), n_points=int(jnp.sum(ok))),
        _claim("mono3_level_set", "sec. 3.1.2 (3), eq. (B.22)", "to keep u_fcal = u_fd, dx_i is directly "
               "proportional to dL_S", jnp.all(dxi_dls > 0), min_dxi_dLS=jnp.min(dxi_dls), max_dxi_dLS=jnp.max(dxi_dls)),
        _claim("table1_gait1", "Table 1", "x_i fixed, x_fc up: u_f up (x_ic = L_S - x_fc down)", jnp.all(g_xf > 0),
               min_du_dxf=jnp.min(g_xf), n_points=int(jnp.sum(q_ok))),
        _claim("table1_gait2", "Table 1", "x_i down, x_fc up: u_f up (x_ic down)", jnp.all(g_xf - g_xi > 0),
               min_directional=jnp.min(g_xf - g_xi), max_du_dxi=jnp.max(g_xi), n_points=int(jnp.sum(q_ok))),
        _claim("table1_gait3", "Table 1", "L_S up with x_i, x_fc fixed: u_f unchanged, x_ic up", True,
               note="holds by construction: U has no L_S argument and x_ic = L_S - x_fc"),
        _claim("B14_B19_all_lambda", "eqs. (B.14), (B.19)", "d u_fcal / d eta > 0 for every |lam| <= 1",
               jnp.all(w_xf > 0), frac_positive=_frac(w_xf > 0),
               smallest_failing_lam=jnp.min(jnp.where(w_xf > 0, jnp.inf, w_lam))),
    ]


def _closed_loop_claims():
    """Sec. 2.1, 3.1.1 and the 3.1.3 deductions: rod-model AFC from its period-1 gait, one step changed."""
    mesh = np.meshgrid([-0.5, -0.25, 0.0, 0.3, 0.6], [0.3, 0.5, 0.8], [0.15, 0.18, 0.21], indexing="ij")
    lam_t, u_fd, L_d = (jnp.asarray(m.ravel()) for m in mesh)
    ev, holds = {}, {}
    for mode in MODES:
        periodic = jax.jit(jax.vmap(lambda ls, uf, lt, m=mode: rod_afc_periodic_state(ls, uf, lt, _Y, mode=m)))
        cycle = jax.jit(jax.vmap(lambda st, ls, uf, lt, m=mode: rod_afc_cycle(st, ls, uf, lt, _Y, mode=m)))
        star, residual, multiplier = periodic(L_d, u_fd, lam_t)
        clean = lambda rec: (rec["status_touchdown"] == STATUS_OK) & (rec["status_identify"] == STATUS_OK)
        rec = cycle(star, L_d, u_fd, lam_t)[1]
        ok = (residual < 1e-10) & clean(rec) & (star.x_i > 0) & (rec["x_fc"] > 0)
        ev[f"{mode}_n_gaits"] = int(jnp.sum(ok))
        ev[f"{mode}_max_rel_uf_bias"] = jnp.max(jnp.abs(star.u_i - u_fd)[ok] / u_fd[ok])
        ev[f"{mode}_max_multiplier"] = jnp.max(multiplier[ok])
        ev[f"{mode}_frac_stable"] = _frac(multiplier[ok] < 1)
        ev[f"{mode}_max_lam_of_unstable_gait"] = jnp.max(jnp.where(ok & (multiplier >= 1), lam_t, -jnp.inf))
        valid, d1, d2, d3, d3_periodic = [], [], [], [], []
        for kappa in (-0.3, -0.1, 0.1, 0.3):  # L_S,n = (1 + kappa) L_S,n-1
            nxt, r = cycle(star, (1 + kappa) * L_d, u_fd, lam_t)
            valid.append(ok & clean(r))
            d1.append(np.sign(kappa) * (r["lam_hat"] - star.lam_hat) < -_TIE)  # lam reciprocal to L_S
            d2.append(np.sign(kappa) * (nxt.x_i - star.x_i) > _TIE)  # x_i positive in L_S
            d3.append(np.sign(kappa) * (r["u_f"] - u_fd) > _TIE)  # u_f positive in L_S
            d3_periodic.append(np.sign(kappa) * (r["u_f"] - star.u_i) > _TIE)  # ... vs the periodic u_f
            if kappa == -0.3:
                ev[f"{mode}_short_step_mean_dlam"] = jnp.mean((r["lam_hat"] - star.lam_hat)[valid[-1]])
                ev[f"{mode}_short_step_mean_dxi"] = jnp.mean((nxt.x_i - star.x_i)[valid[-1]])
                ev[f"{mode}_short_step_min_next_xi"] = jnp.min(nxt.x_i[valid[-1]])
                ev[f"{mode}_short_step_mean_uf_minus_ufd"] = jnp.mean((r["u_f"] - u_fd)[valid[-1]])
        valid = jnp.stack(valid)
        ev[f"{mode}_n_step_changes"] = int(jnp.sum(valid))
        ev[f"{mode}_n_step_changes_failed"] = int(jnp.sum(ok) * 4 - jnp.sum(valid))
        for name, d in (("D1", d1), ("D2", d2), ("D3", d3), ("D3_vs_periodic_uf", d3_periodic)):
            agree = jnp.stack(d)[valid]
            ev[f"{name}_{mode}_frac_agree"] = _frac(agree)
            holds[name, mode] = bool(jnp.all(agree))
        holds["bias", mode] = bool(ev[f"{mode}_max_rel_uf_bias"] < 1e-3)
        holds["stable", mode] = bool(ev[f"{mode}_frac_stable"] == 1.0)
    text = " (judged on the paper's AFC, eqs. (2)-(3) in paper mode; exact-mode AFC in evidence)"

    def row(cid, source, claim, key, *evidence_keys):
        picked = {k: v for k, v in ev.items() if any(s in k for s in evidence_keys)}
        return _claim(cid, source, claim + text, holds[key, "paper"],
                      holds_with_exact_afc=int(holds[key, "exact"]), **picked)

    return [
        row("AFC_uf_to_ufd", "sec. 2.1", "AFC drives u_f to u_fd on invariant compliance", "bias", "n_gaits", "bias"),
        row("periodic_stable", "sec. 3.1.1", "on invariant compliance the AFC reaches a stable periodic gait",
            "stable", "multiplier", "stable"),
        row("D1_lambda_vs_LS", "sec. 3.1.3 (1)", "lam is reciprocally correlated with L_S "
            "(L_Sn < L_Sn-1 => lam_n > lam_n-1)", "D1", "D1", "dlam", "n_step"),
        row("D2_xi_vs_LS", "sec. 3.1.3 (2)", "x_i is positively correlated with L_S "
            "(L_Sn < L_Sn-1 => next x_i below its periodic value)", "D2", "D2", "xi", "n_step"),
        row("D3_uf_vs_LS", "sec. 3.1.3 (3)", "u_f is positively correlated with L_S "
            "(L_Sn < L_Sn-1 => u_fcn < u_fd)", "D3", "D3", "uf_minus", "n_step"),
    ]


def check_paper_claims():
    """Evaluate the paper's qualitative claims on the rod model: a list of dicts.

    Each dict: id, source (paper equation/section), claim (text), holds (bool),
    evidence (dict of numbers). Runs in float64 (inside ``jax.enable_x64``, restored on
    exit) on grids over the plausible UABOT box ``_BOX`` with y_i = 0.45 m. Read it with
    docs/rod-model.md, section 6, which states the reading of every claim.
    """
    with jax.enable_x64(True):
        return _appendix_a_claims() + [_a15_claim()] + _monotonicity_claims() + _closed_loop_claims()
