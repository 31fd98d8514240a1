"""Tests of the reduced rod model (afcjax/control/rod.py): eq. (1)-(3), Appendix A partials, the claims report."""
from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.test_util import check_grads

from afcjax.control import rod, rod_loop
from afcjax.paper import rod_claims

GRAD_RTOL = 1e-6  # autodiff vs hand-derived partials, float64
EXACT_TOL = 1e-9  # exact-mode solves vs truth / closed form, float64
F32_RTOL = 1e-4  # float32 vs float64 results
Y = 0.45  # CoM height (m)
CODES = {rod.STATUS_OK, rod.STATUS_SMALL_DERIVATIVE, rod.STATUS_NO_REAL_SOLUTION, rod.STATUS_CLIPPED}


@pytest.fixture
def x64():
    with jax.enable_x64(True):
        yield


def plausible(n, seed=0):
    """UABOT-like rod data (lam, v_i, u_i, x_i, x_f) as float64 numpy arrays (n,)."""
    rng = np.random.default_rng(seed)
    return (rng.uniform(-0.5, 0.9, n), rng.uniform(-0.1, 0.1, n), rng.uniform(0.3, 0.8, n),
            rng.uniform(0.06, 0.10, n), rng.uniform(0.06, 0.12, n))


def real_points(n, seed=0):
    """Plausible points where the radicand is comfortably positive."""
    lam, v, u, xi, xf = plausible(4 * n, seed)
    keep = np.asarray(jax.vmap(rod.rod_radicand, (0, 0, 0, 0, 0, None))(lam, v, u, xi, xf, Y)) > 0.02
    return tuple(a[keep][:n] for a in (lam, v, u, xi, xf))


def energy_form(lam, v, u, xi, xf, y, m):
    """Eq. (1) written with the mass: (y/R_f) sqrt(3/(2m) (Ke_f + W)) (reference for the mass check)."""
    eps = xi / y
    ke_f = 0.5 * m * (u**2 + v**2) * (1 - lam * 2 * (1 + eps**2) / (4 + eps**2))
    work = 0.5 * m * rod.G * (1 - lam) * (xf**2 - xi**2) / y
    return y / np.sqrt(xf**2 + y**2) * np.sqrt(3 / (2 * m) * (ke_f + work))


# ------------------------------------------------------------------ eq. (1) and Appendix A


def test_mass_cancels(x64):
    lam, v, u, xi, xf = real_points(100)
    ours = np.asarray(jax.vmap(rod.rod_velocity, (0, 0, 0, 0, 0, None))(lam, v, u, xi, xf, Y))
    for m in (1.0, 6.5, 80.0):
        np.testing.assert_allclose(ours, energy_form(lam, v, u, xi, xf, Y, m), rtol=1e-13)


def test_velocity_in_appendix_a_form(x64):
    lam, v, u, xi, xf = real_points(100)
    beta2, sigma = rod.rod_beta_sigma(v, u, xi, xf, Y)
    u_sq = 3 * Y / (4 * (xf**2 + Y**2)) * (beta2 - lam * (beta2 - sigma))
    ours = jax.vmap(rod.rod_velocity, (0, 0, 0, 0, 0, None))(lam, v, u, xi, xf, Y)
    np.testing.assert_allclose(ours**2, u_sq, rtol=1e-13)


@pytest.mark.parametrize("arg, analytic", [(0, rod.rod_dU_dlam_analytic), (4, rod.rod_dU_dxf_analytic)])
def test_autodiff_partials_match_analytic(x64, arg, analytic):
    points = real_points(200)
    grad = jax.vmap(jax.grad(rod.rod_velocity, arg), (0, 0, 0, 0, 0, None))(*points, Y)

    def tangent(*a):
        t = [0.0] * 5
        t[arg] = 1.0
        return jax.jvp(lambda *p: rod.rod_velocity(*p, Y), a, tuple(jnp.asarray(x) for x in t))[1]

    jvp = jax.vmap(tangent)(*points)
    ref = jax.vmap(analytic, (0, 0, 0, 0, 0, None))(*points, Y)
    np.testing.assert_allclose(grad, ref, rtol=GRAD_RTOL)
    np.testing.assert_allclose(jvp, ref, rtol=GRAD_RTOL)


def test_check_grads_interior(x64):
    check_grads(lambda *a: rod.rod_velocity(*a, Y), (0.3, -0.05, 0.5, 0.08, 0.1), order=2, modes=("fwd", "rev"))


def test_guarded_sqrt_where_radicand_not_positive(x64):
    args = (0.0, 0.0, 0.1, 0.10, 0.02, Y)  # slow rod, x_f << x_i: it cannot get there
    assert rod.rod_radicand(*args) < 0
    assert rod.rod_velocity(*args) == 0.0
    grads = jax.grad(rod.rod_velocity, tuple(range(6)))(*args)
    assert all(np.isfinite(gr) and gr == 0.0 for gr in grads)


# ------------------------------------------------------------------ eq. (2): identification


def test_identify_exact_round_trip(x64):
    lam, v, u, xi, xf = real_points(300, seed=1)
    u_f = jax.vmap(rod.rod_velocity, (0, 0, 0, 0, 0, None))(lam, v, u, xi, xf, Y)
    ident = jax.jit(jax.vmap(lambda *a: rod.identify_lambda(*a, Y, mode="exact")))
    got, status = ident(u_f, v, u, xi, xf)
    np.testing.assert_allclose(got, lam, rtol=0, atol=EXACT_TOL)
    assert np.all(status == rod.STATUS_OK)
    oracle, oracle_status = jax.vmap(lambda *a: rod.identify_lambda_closed_form(*a, Y))(u_f, v, u, xi, xf)
    np.testing.assert_allclose(oracle, lam, rtol=0, atol=1e-11)
    assert np.all(oracle_status == rod.STATUS_OK)


def test_identify_paper_is_eq_a3_with_corrected_constant(x64):
    lam, v, u, xi, xf = real_points(200, seed=2)
    u_f = jax.vmap(rod.rod_velocity, (0, 0, 0, 0, 0, None))(lam, v, u, xi, xf, Y)
    got = jax.vmap(lambda *a: rod.identify_lambda(*a, Y, lam_min=-np.inf, lam_max=np.inf)[0])(u_f, v, u, xi, xf)
    beta2, sigma = rod.rod_beta_sigma(v, u, xi, xf, Y)
    r_f = np.sqrt(xf**2 + Y**2)
    a3 = (2 * beta2 - 4 * r_f * u_f / np.sqrt(3 * Y) * np.sqrt(beta2)) / (beta2 - sigma)
    np.testing.assert_allclose(got, a3, rtol=1e-10)


def test_identify_paper_error_is_second_order(x64):
    data = (-0.05, 0.5, 0.08, 0.10)  # v_i, u_i, x_i, x_f
    lams = np.array([0.1, 0.05, 0.025, 0.0125])
    errors = []
    for lam in lams:
        u_f = rod.rod_velocity(lam, *data, Y)
        est, status = rod.identify_lambda(u_f, *data, Y, mode="paper")
        assert status == rod.STATUS_OK
        errors.append(abs(float(est) - lam))
    slope = np.polyfit(np.log(lams), np.log(errors), 1)[0]
    assert 1.9 < slope < 2.1
    assert errors[1] < 0.01 * lams[1]  # small when lam is small


# ------------------------------------------------------------------ eq. (3): touchdown


def _touchdown_cases(n, seed):
    lam, v, u, xi, _ = plausible(n, seed)
    u_fd = np.random.default_rng(seed + 100).uniform(0.3, 0.8, n)
    return lam, v, u, xi, u_fd


def test_touchdown_exact_matches_closed_form(x64):
    lam, v, u, xi, u_fd = _touchdown_cases(500, seed=3)
    exact = jax.jit(jax.vmap(lambda l, vv, uu, x, ud: rod.touchdown_position(l, vv, uu, x, Y, 0.18, ud, mode="exact")))
    closed = jax.jit(jax.vmap(lambda l, vv, uu, x, ud: rod.touchdown_position_closed_form(l, vv, uu, x, Y, ud)))
    (x_e, s_e), (x_c, s_c) = exact(lam, v, u, xi, u_fd), closed(lam, v, u, xi, u_fd)
    np.testing.assert_array_equal(s_e, s_c)
    np.testing.assert_allclose(x_e, x_c, rtol=0, atol=EXACT_TOL)
    ok = s_c == rod.STATUS_OK
    assert ok.mean() > 0.5 and set(np.unique(s_c)) <= CODES
    reached = jax.vmap(rod.rod_velocity, (0, 0, 0, 0, 0, None))(lam, v, u, xi, x_c, Y)
    np.testing.assert_allclose(reached[ok], u_fd[ok], rtol=1e-12)


def test_exact_touchdown_does_not_depend_on_step_length(x64):
    args = (0.3, -0.05, 0.5, 0.08, Y)
    xs = [rod.touchdown_position(*args, ls, 0.5, mode="exact")[0] for ls in (0.12, 0.18, 0.27)]
    np.testing.assert_allclose(xs, xs[0], rtol=0, atol=EXACT_TOL)


def test_touchdown_paper_error_is_second_order_in_mismatch(x64):
    lam, v, u, xi, u_fd = 0.0, -0.1, 0.6, 0.08, 0.5
    x_star = float(rod.touchdown_position_closed_form(lam, v, u, xi, Y, u_fd)[0])
    deltas = np.array([0.004, 0.002, 0.001, 0.0005])  # x_f0 - x_star, with x_f0 = L_S - x_i
    errors = [abs(float(rod.touchdown_position(lam, v, u, xi, Y, x_star + d + xi, u_fd)[0]) - x_star) for d in deltas]
    slope = np.polyfit(np.log(deltas), np.log(errors), 1)[0]
    assert 1.9 < slope < 2.1
    assert errors[0] < 0.1 * deltas[0]


# ------------------------------------------------------------------ robustness and statuses


def _wide(n, seed=4):
    """Finite inputs far outside the physical box (negative speeds, x = 0, tiny/zero heights...)."""
    rng = np.random.default_rng(seed)
    cols = [rng.uniform(-3, 3, n), rng.uniform(-3, 3, n), rng.uniform(-3, 3, n), rng.uniform(-1, 1, n),
            rng.uniform(-1, 1, n), rng.uniform(-0.1, 2, n), rng.uniform(-1, 1, n), rng.uniform(-3, 3, n)]
    cols[3][:10] = 0.0
    cols[4][10:20] = 0.0
    cols[5][20:30] = 0.0
    return [jnp.asarray(c, jnp.float32) for c in cols]


def test_jit_vmap_1000_random_inputs_finite():
    a, b, c, d, e, y, ls, t = _wide(1000)
    funcs = {
        "velocity": lambda: rod.rod_velocity(a, b, c, d, e, y),
        "grads": lambda: jax.vmap(jax.grad(rod.rod_velocity, tuple(range(6))))(a, b, c, d, e, y),
        "identify_paper": lambda: jax.vmap(lambda *p: rod.identify_lambda(*p, mode="paper"))(t, b, c, d, e, y),
        "identify_exact": lambda: jax.vmap(lambda *p: rod.identify_lambda(*p, mode="exact"))(t, b, c, d, e, y),
        "identify_closed": lambda: jax.vmap(rod.identify_lambda_closed_form)(t, b, c, d, e, y),
        "touchdown_paper": lambda: jax.vmap(lambda *p: rod.touchdown_position(*p, mode="paper"))(a, b, c, d, y, ls, t),
        "touchdown_exact": lambda: jax.vmap(lambda *p: rod.touchdown_position(*p, mode="exact"))(a, b, c, d, y, ls, t),
        "touchdown_closed": lambda: jax.vmap(rod.touchdown_position_closed_form)(a, b, c, d, y, t),
    }
    for name, f in funcs.items():
        out = jax.tree_util.tree_leaves(jax.jit(f)())
        assert all(np.all(np.isfinite(o)) for o in out), name
        if name.startswith(("identify", "touchdown")):
            assert out[1].dtype == jnp.int32 and set(np.unique(out[1]).tolist()) <= CODES, name


def test_solver_gradients_finite(x64):
    lam, v, u, xi, u_fd = _touchdown_cases(200, seed=5)
    for mode in rod.MODES:
        g = jax.vmap(jax.grad(lambda *p, m=mode: rod.touchdown_position(*p[:4], Y, 0.18, p[4], mode=m)[0],
                              tuple(range(5))))(lam, v, u, xi, u_fd)
        assert all(np.all(np.isfinite(x)) for x in g), mode


def _zero_lambda_slope_case():
    """Rod data with beta^2 = sigma: U does not depend on lam (eq. (2)'s denominator is 0)."""
    v, u, xi = 0.0, 0.5, 0.1
    k = u**2 + v**2
    a = float(rod.impact_loss_factor(xi, Y))
    return v, u, xi, np.sqrt(xi**2 - k * Y * a / rod.G)


@pytest.mark.parametrize("mode", rod.MODES)
def test_identify_near_zero_denominator(x64, mode):
    v, u, xi, xf = _zero_lambda_slope_case()
    assert abs(rod.rod_dU_dlam_analytic(0.0, v, u, xi, xf, Y)) < 1e-12
    lam, status = rod.identify_lambda(0.4, v, u, xi, xf, Y, mode=mode)
    assert status == rod.STATUS_SMALL_DERIVATIVE and np.isfinite(lam)


def test_identify_near_zero_denominator_float32():
    v, u, xi, xf = _zero_lambda_slope_case()
    for mode in rod.MODES:
        lam, status = rod.identify_lambda(0.4, v, u, xi, np.float32(xf), Y, mode=mode)
        assert status == rod.STATUS_SMALL_DERIVATIVE and np.isfinite(lam)


@pytest.mark.parametrize("mode", rod.MODES)
def test_identify_no_real_solution(x64, mode):
    lam, status = rod.identify_lambda(-0.1, -0.05, 0.5, 0.08, 0.1, Y, mode=mode)  # U >= 0 cannot be -0.1
    assert status == rod.STATUS_NO_REAL_SOLUTION and np.isfinite(lam)


def test_identify_radicand_not_positive_at_linearisation_point(x64):
    args = (0.0, 0.1, 0.10, 0.02, Y)  # v_i, u_i, x_i, x_f, y_i: r(lam=0) < 0
    assert rod.rod_radicand(0.0, *args) < 0
    lam, status = rod.identify_lambda(0.05, *args, mode="paper")
    assert status == rod.STATUS_NO_REAL_SOLUTION and lam == 0.0
    lam, status = rod.identify_lambda(0.05, *args, mode="exact")  # the real root the paper step cannot reach
    assert status == rod.STATUS_OK
    np.testing.assert_allclose(rod.rod_velocity(lam, *args), 0.05, rtol=1e-10)


@pytest.mark.parametrize("mode", rod.MODES)
def test_identify_clipped(x64, mode):
    data = (-0.05, 0.5, 0.08, 0.1)
    lam, status = rod.identify_lambda(rod.rod_velocity(-1.5, *data, Y), *data, Y, mode=mode)
    assert status == rod.STATUS_CLIPPED and lam == -1.0


def test_touchdown_near_zero_derivative(x64):
    x, status = rod.touchdown_position(0.3, -0.05, 0.5, 0.08, Y, 0.08, 0.5, mode="paper")  # x_f0 = 0: dU/dx_f = 0
    assert status == rod.STATUS_SMALL_DERIVATIVE and x == 0.0


@pytest.mark.parametrize("solver", ["paper", "exact", "closed"])
def test_touchdown_unreachable_speed(x64, solver):
    args = (0.3, -0.05, 0.5, 0.08, Y)
    for u_fd in (3.0, -0.2):  # above the asymptote sqrt(3 g y (1 - lam) / 4) = 1.5 m/s; negative
        if solver == "closed":
            x, status = rod.touchdown_position_closed_form(*args, u_fd)
        else:
            x, status = rod.touchdown_position(*args, 0.18, u_fd, mode=solver)
        assert status == rod.STATUS_NO_REAL_SOLUTION and np.isfinite(x) and 0.0 <= x <= 0.25


@pytest.mark.parametrize("solver", ["paper", "exact", "closed"])
def test_touchdown_clipped(x64, solver):
    args = (0.3, -0.05, 0.5, 0.08, Y)
    assert rod.touchdown_position_closed_form(*args, 1.2, x_max=np.inf)[0] > 0.25
    if solver == "closed":
        x, status = rod.touchdown_position_closed_form(*args, 1.2)
    else:
        x, status = rod.touchdown_position(*args, 0.18, 1.2, mode=solver)
    assert status == rod.STATUS_CLIPPED and x == 0.25


def test_zero_height_is_finite():
    out = jax.tree_util.tree_leaves([rod.rod_velocity(0.3, 0.0, 0.5, 0.08, 0.1, 0.0),
                                     rod.identify_lambda(0.5, 0.0, 0.5, 0.08, 0.1, 0.0, mode="exact"),
                                     rod.touchdown_position(0.3, 0.0, 0.5, 0.08, 0.0, 0.18, 0.5)])
    assert all(np.isfinite(o) for o in out)


def test_bad_mode_rejected():
    with pytest.raises(ValueError, match="mode"):
        rod.identify_lambda(0.5, 0.0, 0.5, 0.08, 0.1, Y, mode="newton")


# ------------------------------------------------------------------ precision and compilation


def test_float32_default_matches_float64():
    points = real_points(50, seed=6)
    lam, v, u, xi, xf = (jnp.asarray(c, jnp.float32) for c in points)
    u_f = jax.vmap(rod.rod_velocity, (0, 0, 0, 0, 0, None))(lam, v, u, xi, xf, Y)
    ident = lambda mode: jax.jit(jax.vmap(lambda *a: rod.identify_lambda(*a, Y, mode=mode)))
    touchdown = jax.jit(jax.vmap(lambda *a: rod.touchdown_position(*a, Y, 0.18, 0.5, mode="exact")))
    paper32, exact32, td32 = ident("paper")(u_f, v, u, xi, xf)[0], ident("exact")(u_f, v, u, xi, xf)[0], \
        touchdown(lam, v, u, xi)[0]
    assert all(o.dtype == jnp.float32 for o in (u_f, paper32, exact32, td32))
    np.testing.assert_allclose(exact32, lam, atol=1e-4)
    with jax.enable_x64(True):
        lam64, v64, u64, xi64, xf64 = points
        u_f64 = jax.vmap(rod.rod_velocity, (0, 0, 0, 0, 0, None))(lam64, v64, u64, xi64, xf64, Y)
        paper64 = ident("paper")(u_f64, v64, u64, xi64, xf64)[0]
        td64 = touchdown(lam64, v64, u64, xi64)[0]
        assert paper64.dtype == jnp.float64
    np.testing.assert_allclose(paper32, paper64, rtol=F32_RTOL, atol=F32_RTOL)
    np.testing.assert_allclose(td32, td64, rtol=F32_RTOL)


def test_no_recompile_on_new_values():
    f = jax.jit(rod.identify_lambda, static_argnames="mode")
    f(0.5, 0.0, 0.5, 0.08, 0.1, Y, mode="exact")
    f(0.4, 0.05, 0.6, 0.07, 0.11, Y, mode="exact")
    assert f._cache_size() == 1


# ------------------------------------------------------------------ AFC closed on the rod model


def test_exact_afc_is_deadbeat_on_the_rod_plant(x64):
    lam_true, u_fd = 0.3, 0.5
    state0 = rod_loop.RodAFCState(*(jnp.asarray(x) for x in (0.08, 0.45, -0.08, 0.0)))
    _, rec = jax.jit(lambda s: rod_loop.rod_afc_walk(s, jnp.full(20, 0.18), u_fd, lam_true, Y, mode="exact"))(state0)
    np.testing.assert_allclose(rec["u_f"][1:], u_fd, atol=EXACT_TOL)  # the first cycle uses lam_hat0 = 0
    np.testing.assert_allclose(rec["lam_hat"], lam_true, atol=EXACT_TOL)
    assert np.all(rec["status_touchdown"] == rod.STATUS_OK)


@pytest.mark.parametrize("mode", rod.MODES)
def test_periodic_state_is_a_fixed_point(x64, mode):
    star, residual, multiplier = jax.jit(lambda: rod_loop.rod_afc_periodic_state(0.18, 0.5, 0.3, Y, mode=mode))()
    assert residual < 1e-12 and multiplier < 1
    final, _ = jax.jit(lambda s: rod_loop.rod_afc_walk(s, jnp.full(10, 0.18), 0.5, 0.3, Y, mode=mode))(star)
    np.testing.assert_allclose(jnp.stack(final), jnp.stack(star), atol=1e-10)


# ------------------------------------------------------------------ the paper's claims on the rod model

EXPECTED_HOLDS = {
    "A3_printed": False, "A3_corrected": True, "A5": True, "A8_sigma_positive": True,
    "A7_sigma_increasing": False, "A10": True, "A11": True, "A12_A14": False, "A13_A14": False, "A15": False, "mono1_xi": True, "mono2_LS": True, "mono3_level_set": True,
    "table1_gait1": True, "table1_gait2": True, "table1_gait3": True, "B14_B19_all_lambda": False,
    "AFC_uf_to_ufd": False, "periodic_stable": False, "D1_lambda_vs_LS": False, "D2_xi_vs_LS": True,
    "D3_uf_vs_LS": False,
}


@pytest.fixture(scope="module")
def claims():
    return rod_claims.check_paper_claims()


def test_claims_report_every_claim(claims):
    assert [c["id"] for c in claims] == list(EXPECTED_HOLDS)
    for c in claims:
        assert set(c) == {"id", "source", "claim", "holds", "evidence"} and isinstance(c["holds"], bool)
        assert c["evidence"] and all(isinstance(v, (int, float, str)) for v in c["evidence"].values())
        assert all(np.isfinite(v) for v in c["evidence"].values() if isinstance(v, float))


def test_claims_that_hold(claims):
    held = {c["id"] for c in claims if c["holds"]}
    assert held == {k for k, v in EXPECTED_HOLDS.items() if v}


def test_claims_evidence_numbers(claims):
    ev = {c["id"]: c["evidence"] for c in claims}
    assert ev["A3_corrected"]["max_rel_err"] < 1e-9
    assert ev["A7_sigma_increasing"]["max_dsigma_dx"] < 0  # sigma decreases with x_i: (A.7) has the wrong sign
    assert ev["A15"]["exact_mean_dlam_for_dx_+0.02"] < 0  # lam falls when the CoM starts further back
    assert ev["A13_A14"]["frac_agree"] == 0.0  # lam = Num / Den <= 0 puts beta between beta_t and sqrt(sigma)
    assert ev["AFC_uf_to_ufd"]["exact_max_rel_uf_bias"] < 1e-9  # exact AFC is deadbeat on the rod plant
    assert ev["D2_xi_vs_LS"]["D2_exact_frac_agree"] == 1.0
