"""Reduced rod model of the adaptive feedforward controller (AFC), paper eqs. (1)-(3).

Every function is written for ONE instance: scalars () in, scalars () out
(batch with ``jax.vmap`` outside). Units: m, m/s, s; lambda is dimensionless.
Positions are positive distances measured from the stance foot: ``x_i`` the
CoM behind it at the start of the cycle, ``x_f`` ahead of it at the end,
``y_i`` the CoM height. Computation follows the inputs' float dtype (float32
by default, float64 when ``jax_enable_x64`` is on). The derivation, the
garbled parts of the print and the claims table are in ``docs/rod-model.md``.

The model (eq. 1, reconstructed from Appendices A-C; the mass cancels), with the
constants of ``RodConstants`` (c_K, c_W, kappa):

    U = (y_i / R_f) sqrt(r),   R_f = sqrt(kappa x_f^2 + y_i^2)
    r = c_K K (1 - lam a(eps)) + c_W g (1 - lam)(x_f^2 - x_i^2) / y_i
    K = u_i^2 + v_i^2,  eps = x_i / y_i,  a(eps) = 2 (1 + eps^2) / (4 + eps^2)

The paper's uniform rod pivoting on its foot is c_K = c_W = 3/4, kappa = 1 (``PAPER_ROD``, the
default everywhere); ``afcjax.control.calibrate`` fits the three constants to the full robot.
r (m^2/s^2) is affine in lam and affine in x_f^2, so eqs. (2) and (3) have
closed forms; the "exact" modes solve them with a bounded Newton iteration and
the closed forms are their oracles. The paper's claims about this model are checked in
``afcjax.paper.rod_claims``.
"""
from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from afcjax._struct import pytree_dataclass
from afcjax.validation import check_choice, check_range

G = 9.81
"""Gravitational acceleration (m/s^2)."""

Y_FLOOR = 1e-3
"""CoM heights (m) below this are treated as this (keeps every output finite)."""

STATUS_OK = 0
"""The equation was solved inside the admissible range."""
STATUS_SMALL_DERIVATIVE = 1
"""|dU/d(unknown)| < deriv_tol at the Newton point: the paper's denominator is ~0 (value not identifiable)."""
STATUS_NO_REAL_SOLUTION = 2
"""U = target has no real solution (target < 0 or outside U's range), or the radicand is <= 0 at the
linearisation point of the paper mode, where eqs. (2)/(3) are undefined."""
STATUS_CLIPPED = 3
"""A solution exists but lies outside [lo, hi]; the result was clipped to the admissible range."""
STATUS_NAMES = {
    STATUS_OK: "ok",
    STATUS_SMALL_DERIVATIVE: "small_derivative",
    STATUS_NO_REAL_SOLUTION: "no_real_solution",
    STATUS_CLIPPED: "clipped",
}
MODES = ("paper", "exact")


@pytree_dataclass
class RodConstants:
    """The free constants of the rod model, eq. (1) (all leaves: sweepable and differentiable).

    kinetic_gain c_K: the share of the start-of-cycle squared speed K = u_i^2 + v_i^2 that reaches the end
    of the cycle at lam = 0 (dimensionless); work_gain c_W: the share of the inverted-pendulum gain
    g (x_f^2 - x_i^2) / y_i that does (dimensionless); radius_weight kappa: the end speed's horizontal
    part is y_i / sqrt(kappa x_f^2 + y_i^2) of it (dimensionless; 1 = the rod's velocity normal to the
    leg, 0 = a CoM moving level, as the linear inverted pendulum). The uniform rod of the paper's
    appendix (``PAPER_ROD``) is 3/4, 3/4, 1: its energy 2/3 m V^2 about the foot against the CoM's
    1/2 m V^2 gives the 3/4.
    """

    kinetic_gain: Any = 0.75
    work_gain: Any = 0.75
    radius_weight: Any = 1.0

    def validate(self) -> "RodConstants":
        check_range("rod.kinetic_gain", self.kinetic_gain, 0.0, 3.0, lo_open=True)
        check_range("rod.work_gain", self.work_gain, 0.0, 3.0, lo_open=True)
        # y^2 + kappa x_f^2 > 0 for every x_f <= 0.3 m at y >= 0.3 m (``rod_radius`` floors it beyond)
        check_range("rod.radius_weight", self.radius_weight, -1.0, 3.0)
        return self


PAPER_ROD = RodConstants()
"""The paper's rod (docs/rod-model.md section 2): c_K = c_W = 3/4, kappa = 1."""


def same_float(*xs):
    """Cast scalars to one float dtype (inputs' promotion; the default float for Python numbers)."""
    dtype = jnp.result_type(*xs, float)
    return tuple(jnp.asarray(x, dtype) for x in xs)


def safe_sqrt(s):
    """sqrt(s) for s > 0, else 0; value and gradient finite everywhere (double-where guard)."""
    pos = s > 0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, s, 1.0)), 0.0)


def _safe_div(num, den):
    """num / den where den != 0, else 0 (double-where guard)."""
    ok = den != 0
    return jnp.where(ok, num / jnp.where(ok, den, 1.0), 0.0)


def impact_loss_factor(x_i, y_i):
    """a(eps) = 2 (1 + eps^2) / (4 + eps^2), eps = x_i / y_i: dKe_f/dlam = -1/2 m K a (eq. A.4's sigma).

    Dimensionless, in [0.5, 2). x_i, y_i in m; y_i floored at ``Y_FLOOR``.
    """
    eps = x_i / jnp.maximum(y_i, Y_FLOOR)
    return 2.0 * (1.0 + eps**2) / (4.0 + eps**2)


def rod_radicand(lam, v_i, u_i, x_i, x_f, y_i, *, g=G, constants=PAPER_ROD):
    """r = c_K K (1 - lam a(eps)) + c_W g (1 - lam)(x_f^2 - x_i^2) / y_i (m^2/s^2): squared CoM speed at
    the end of the cycle.

    For the paper's rod (c_K = c_W = 3/4) r = 3/(2m) (Ke_f(lam) + W(lam)) with Ke_f = 1/2 m K (1 - lam a(eps))
    (post-double-support energy, matches eq. A.4) and W = 1/2 m g (1 - lam)(x_f^2 - x_i^2) / y_i
    (single-support gain, eq. C.6). The mass cancels. ``r > 0`` tells whether eq. (1) has a real
    value. ``constants``: ``RodConstants``. Shapes ().
    """
    y = jnp.maximum(y_i, Y_FLOOR)
    kinetic = (u_i**2 + v_i**2) * (1.0 - lam * impact_loss_factor(x_i, y))
    work = g * (1.0 - lam) * (x_f**2 - x_i**2) / y
    return constants.kinetic_gain * kinetic + constants.work_gain * work


def rod_radius(x_f, y_i, constants=PAPER_ROD):
    """R_f = sqrt(kappa x_f^2 + y_i^2) (m): U = (y_i / R_f) sqrt(r). The leg's length for the paper's rod.

    Floored at ``Y_FLOOR`` (a negative kappa with x_f beyond y_i / sqrt(-kappa) is outside the model)."""
    return jnp.sqrt(jnp.maximum(constants.radius_weight * x_f**2 + jnp.maximum(y_i, Y_FLOOR) ** 2, Y_FLOOR**2))


def rod_velocity(lam, v_i, u_i, x_i, x_f, y_i, *, g=G, constants=PAPER_ROD):
    """U_rod, eq. (1): horizontal CoM velocity (m/s) at the end of the cycle; 0 where the radicand <= 0.

    U = (y_i / R_f) sqrt(r), R_f = ``rod_radius``, r = ``rod_radicand``. Value and
    gradient are finite for every finite input. Independent of the mass. Shapes ().
    """
    y = jnp.maximum(y_i, Y_FLOOR)
    r = rod_radicand(lam, v_i, u_i, x_i, x_f, y, g=g, constants=constants)
    return y / rod_radius(x_f, y, constants) * safe_sqrt(r)


def rod_beta_sigma(v_i, u_i, x_i, x_f, y_i, *, g=G):
    """(beta^2, sigma) of eq. (A.4), both in m^3/s^2.

    beta^2 = g (x_f^2 - x_i^2) + Ke_i y_i,  sigma = Ke_i y_i (1 - (2 y^2 + 2 x_i^2)/(4 y^2 + x_i^2)),
    Ke_i = u_i^2 + v_i^2. With them U^2 = 3 y_i / (4 R_f^2) (beta^2 - lam (beta^2 - sigma)).
    """
    y = jnp.maximum(y_i, Y_FLOOR)
    ke_y = (u_i**2 + v_i**2) * y
    beta2 = g * (x_f**2 - x_i**2) + ke_y
    sigma = ke_y * (1.0 - (2.0 * y**2 + 2.0 * x_i**2) / (4.0 * y**2 + x_i**2))
    return beta2, sigma


def _appendix_a_form(lam, v_i, u_i, x_i, x_f, y_i, g):
    """(Q, R_f, beta^2, sigma, y) with Q = beta^2 - lam (beta^2 - sigma) (m^3/s^2)."""
    y = jnp.maximum(y_i, Y_FLOOR)
    beta2, sigma = rod_beta_sigma(v_i, u_i, x_i, x_f, y, g=g)
    return beta2 - lam * (beta2 - sigma), jnp.sqrt(x_f**2 + y**2), beta2, sigma, y


def rod_dU_dlam_analytic(lam, v_i, u_i, x_i, x_f, y_i, *, g=G):
    """Hand-derived dU/dlam (m/s): -sqrt(3 y) (beta^2 - sigma) / (4 R_f sqrt(Q)); 0 where Q <= 0.

    Written from eq. (A.4)'s beta, sigma only, as an independent check of autodiff.
    """
    q, r_f, beta2, sigma, y = _appendix_a_form(lam, v_i, u_i, x_i, x_f, y_i, g)
    return jnp.where(q > 0, -jnp.sqrt(3.0 * y) * (beta2 - sigma) * _safe_div(1.0, 4.0 * r_f * safe_sqrt(q)), 0.0)


def rod_dU_dxf_analytic(lam, v_i, u_i, x_i, x_f, y_i, *, g=G):
    """Hand-derived dU/dx_f (1/s): sqrt(3 y) x_f ((1 - lam) g R_f^2 - Q) / (2 R_f^3 sqrt(Q)); 0 where Q <= 0.

    Its sign, that of (1 - lam) g (y^2 + x_i^2) - K y (1 - lam a), does not depend on x_f
    (cf. eq. B.5). Independent check of autodiff.
    """
    q, r_f, _, _, y = _appendix_a_form(lam, v_i, u_i, x_i, x_f, y_i, g)
    num = jnp.sqrt(3.0 * y) * x_f * ((1.0 - lam) * g * r_f**2 - q)
    return jnp.where(q > 0, num * _safe_div(1.0, 2.0 * r_f**3 * safe_sqrt(q)), 0.0)


def _status(no_solution, small_derivative, clipped):
    """int32 status; precedence NO_REAL_SOLUTION > SMALL_DERIVATIVE > CLIPPED > OK."""
    code = jnp.where(clipped, STATUS_CLIPPED, STATUS_OK)
    code = jnp.where(small_derivative, STATUS_SMALL_DERIVATIVE, code)
    return jnp.where(no_solution, STATUS_NO_REAL_SOLUTION, code).astype(jnp.int32)


def _bracketed_newton(f, lo, hi, n_iter):
    """Root of scalar f in [lo, hi] (f(lo), f(hi) of opposite sign): Newton, bisection when it leaves the bracket.

    Fixed ``n_iter`` iterations (``lax.fori_loop``), jittable and differentiable.
    """
    neg_lo = f(lo) <= 0
    a, b = jnp.where(neg_lo, lo, hi), jnp.where(neg_lo, hi, lo)  # f(a) <= 0 < f(b)

    def body(_, carry):
        a, b, x = carry
        fx, dfx = jax.value_and_grad(f)(x)
        a, b = jnp.where(fx <= 0, x, a), jnp.where(fx <= 0, b, x)
        newton = x - _safe_div(fx, dfx)
        inside = (dfx != 0) & ((newton - a) * (newton - b) <= 0)
        return a, b, jnp.where(inside, newton, 0.5 * (a + b))

    return jax.lax.fori_loop(0, n_iter, body, (a, b, 0.5 * (a + b)))[2]


def _solve_in_bracket(f, lo, hi, n_iter):
    """(x, bracketed): the root of f in [lo, hi] if f changes sign there, else the end with smaller |f|."""
    f_lo, f_hi = f(lo), f(hi)
    bracketed = jnp.sign(f_lo) * jnp.sign(f_hi) <= 0
    nearest = jnp.where(jnp.abs(f_lo) <= jnp.abs(f_hi), lo, hi)
    return jnp.where(bracketed, _bracketed_newton(f, lo, hi, n_iter), nearest), bracketed


def _lambda_root(u_f, v_i, u_i, x_i, x_f, y_i, g, constants):
    """(lam*, exists): the real root of U(lam) = u_f (U^2 is affine in lam), unclipped."""
    r0 = rod_radicand(0.0, v_i, u_i, x_i, x_f, y_i, g=g, constants=constants)
    slope = rod_radicand(1.0, v_i, u_i, x_i, x_f, y_i, g=g, constants=constants) - r0
    y = jnp.maximum(y_i, Y_FLOOR)
    target = u_f**2 * rod_radius(x_f, y, constants) ** 2 / y**2  # r needed for U = u_f
    return _safe_div(target - r0, slope), (u_f >= 0) & (slope != 0)


def _clipped_root(speed, target, root, exists, lo, hi, deriv_tol):
    """(value, status) of a closed-form root of speed(value) = target, clipped to [lo, hi].

    Without a root, the end of [lo, hi] whose speed is nearest to ``target``.
    """
    nearest = jnp.where(jnp.abs(speed(lo) - target) <= jnp.abs(speed(hi) - target), lo, hi)
    value = jnp.where(exists, jnp.clip(root, lo, hi), nearest)
    small = jnp.abs(jax.grad(speed)(value)) < deriv_tol
    return value, _status(~exists, small, exists & (value != root))


def identify_lambda_closed_form(u_f, v_i, u_i, x_i, x_f, y_i, *, g=G, lam_min=-1.0, lam_max=1.0, deriv_tol=1e-6,
                                constants=PAPER_ROD):
    """Exact eq. (2) in closed form: (lam, status), lam = (beta^2 - beta_t^2)/(beta^2 - sigma), clipped.

    beta_t^2 = 4 R_f^2 u_f^2 / (3 y_i) (the paper's rod; for other ``constants`` the same root of the
    affine r(lam)). The oracle of ``identify_lambda(mode="exact")``;
    same status rules. Without a root, the end of [lam_min, lam_max] nearest to u_f.
    """
    u_f, v_i, u_i, x_i, x_f, y_i, lam_min, lam_max = same_float(u_f, v_i, u_i, x_i, x_f, y_i, lam_min, lam_max)
    root, exists = _lambda_root(u_f, v_i, u_i, x_i, x_f, y_i, g, constants)
    speed = lambda lam: rod_velocity(lam, v_i, u_i, x_i, x_f, y_i, g=g, constants=constants)
    return _clipped_root(speed, u_f, root, exists, lam_min, lam_max, deriv_tol)


def identify_lambda(
    u_f, v_i, u_i, x_i, x_f, y_i, *, mode="paper", g=G, lam_min=-1.0, lam_max=1.0, deriv_tol=1e-6, n_iter=40,
    constants=PAPER_ROD,
):
    """Dissipation ratio of the last cycle, eq. (2): (lam, status int32). Shapes ().

    u_f: measured end velocity (m/s); v_i, u_i, x_i, x_f, y_i: that cycle's rod data.
    mode "paper": one Newton step from lam = 0, lam = (u_f - U(0)) / dU/dlam|_0 (autodiff),
    first-order accurate. mode "exact": U(lam) = u_f by bracketed Newton on
    [lam_min, lam_max] (default |lam| <= 1, eq. B.13). Results are clipped to that range.
    ``constants``: the rod model's ``RodConstants``.
    """
    check_choice("mode", mode, MODES)
    u_f, v_i, u_i, x_i, x_f, y_i, lam_min, lam_max = same_float(u_f, v_i, u_i, x_i, x_f, y_i, lam_min, lam_max)
    speed = lambda lam: rod_velocity(lam, v_i, u_i, x_i, x_f, y_i, g=g, constants=constants)
    _, exists = _lambda_root(u_f, v_i, u_i, x_i, x_f, y_i, g, constants)
    if mode == "paper":
        zero = jnp.zeros_like(u_f)
        u0, du0 = jax.value_and_grad(speed)(zero)
        small = jnp.abs(du0) < deriv_tol
        no_solution = ~exists | (rod_radicand(zero, v_i, u_i, x_i, x_f, y_i, g=g, constants=constants) <= 0)
        raw = jnp.where(small, zero, (u_f - u0) * _safe_div(1.0, du0))
        lam = jnp.clip(raw, lam_min, lam_max)
        return lam, _status(no_solution, small, lam != raw)
    lam, bracketed = _solve_in_bracket(lambda x: speed(x) - u_f, lam_min, lam_max, n_iter)
    small = jnp.abs(jax.grad(speed)(lam)) < deriv_tol
    return lam, _status(~exists, small, ~bracketed)


def _touchdown_root(lam, v, u, x_i, y, u_fd, g, constants):
    """(x*, exists): the real root x_f >= 0 of U(x_f) = u_fd (U^2 is rational in s = x_f^2), unclipped.

    With r = P + Q s: y^2 (P + Q s) = u_fd^2 (kappa s + y^2), so s* = y^2 (u_fd^2 - P) / (y^2 Q - kappa u_fd^2).
    """
    yy = jnp.maximum(y, Y_FLOOR)
    p = rod_radicand(lam, v, u, x_i, 0.0, yy, g=g, constants=constants)
    q = rod_radicand(lam, v, u, x_i, 1.0, yy, g=g, constants=constants) - p
    num, den = yy**2 * (u_fd**2 - p), yy**2 * q - constants.radius_weight * u_fd**2
    exists = (u_fd >= 0) & (den != 0) & (num * den >= 0)
    return safe_sqrt(_safe_div(num, den)), exists


def touchdown_position_closed_form(lam, v, u, x_i, y, u_fd, *, g=G, x_min=0.0, x_max=0.25, deriv_tol=1e-6,
                                   constants=PAPER_ROD):
    """Exact eq. (3) in closed form: (x_fc, status), x_fc = sqrt(s*) clipped to [x_min, x_max] (m).

    The exact touchdown position does not depend on L_S (it only sets the paper
    mode's linearisation point). The oracle of ``touchdown_position(mode="exact")``;
    same status rules. Without a root, the end of [x_min, x_max] nearest to u_fd.
    """
    lam, v, u, x_i, y, u_fd, x_min, x_max = same_float(lam, v, u, x_i, y, u_fd, x_min, x_max)
    root, exists = _touchdown_root(lam, v, u, x_i, y, u_fd, g, constants)
    speed = lambda x: rod_velocity(lam, v, u, x_i, x, y, g=g, constants=constants)
    return _clipped_root(speed, u_fd, root, exists, x_min, x_max, deriv_tol)


def touchdown_position(
    lam, v, u, x_i, y, L_S, u_fd, *, mode="paper", g=G, x_min=0.0, x_max=0.25, deriv_tol=1e-6, n_iter=40,
    constants=PAPER_ROD,
):
    """Touchdown law, eq. (3): final CoM position x_fc (m) with U(lam, v, u, x_i, x_fc, y) = u_fd; (x_fc, status).

    lam: identified ratio; (v, u): velocity at the start of this cycle (the last
    cycle's end velocity, m/s); x_i: CoM behind the stance foot now (m); L_S: this
    cycle's step length (m); u_fd: desired end velocity (m/s). mode "paper": one
    Newton step in x_f from the symmetric guess x_f0 = L_S - x_i. mode "exact":
    bracketed Newton on [x_min, x_max]. Results are clipped to [x_min, x_max]. ``constants``: the rod
    model's ``RodConstants``. Shapes ().
    """
    check_choice("mode", mode, MODES)
    lam, v, u, x_i, y, L_S, u_fd, x_min, x_max = same_float(lam, v, u, x_i, y, L_S, u_fd, x_min, x_max)
    speed = lambda x: rod_velocity(lam, v, u, x_i, x, y, g=g, constants=constants)
    _, exists = _touchdown_root(lam, v, u, x_i, y, u_fd, g, constants)
    if mode == "paper":
        x0 = L_S - x_i
        u0, du0 = jax.value_and_grad(speed)(x0)
        small = jnp.abs(du0) < deriv_tol
        no_solution = ~exists | (rod_radicand(lam, v, u, x_i, x0, y, g=g, constants=constants) <= 0)
        raw = jnp.where(small, x0, x0 + (u_fd - u0) * _safe_div(1.0, du0))
        x = jnp.clip(raw, x_min, x_max)
        return x, _status(no_solution, small, x != raw)
    x, bracketed = _solve_in_bracket(lambda xf: speed(xf) - u_fd, x_min, x_max, n_iter)
    small = jnp.abs(jax.grad(speed)(x)) < deriv_tol
    return x, _status(~exists, small, ~bracketed)
