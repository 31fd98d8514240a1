"""Direct-format solref / solimp that make MuJoCo's contact our Kelvin-Voigt law.

MuJoCo (engine and MJX ``constraint._kbi`` / ``make_constraint``) turns a
contact row with distance r (< 0 in penetration), constraint velocity v = J qvel
and solref = (-a, -b), solimp = (d, d, width, mid, power) into

    K = a / d^2,  B = b / d,  aref = -B v - K d r,  R = Ahat (1 - d) / d,
    (A + R) f = aref - J qacc_smooth          (active rows; A = J M^-1 J^T)

with Ahat = body_invweight0 of the two bodies (translational; the ground's is
0), i.e. the constraint's diagApprox. Our step (``afcjax.physics.contact``) solves,
with P = dt f, G = dt c,

    (A + 1/(dt c)) f = -(J qacc_smooth + v / dt) + k (-r) / (dt c)

so the two are the same linear system when R = 1/(dt c), B = 1/dt and
K d = k / (dt c), i.e. (``form="implicit"``)

    d = dt c Ahat / (1 + dt c Ahat),   a = k Ahat / (1 + dt c Ahat),   b = c Ahat / (1 + dt c Ahat).

This is exact for any number of contacts (A enters both sides identically).
The explicit alternative (``form="explicit"``, model-notes section 8) takes d
at MuJoCo's minimum 1e-4 and a = k Ahat (1 - d), b = c Ahat (1 - d): then
f = k d_pen + c d_dot with d_dot the start-of-step velocity, up to O(d)
relative terms; the damper is explicit and unstable once dt c A > 2.

Elliptic friction rows have R_t = R / impratio and aref_t = -B v_t; with
impratio = c_t / c the stick phase is our implicit tangential damper c_t.
Units: k in N/m, c and c_t in N*s/m, Ahat in 1/kg, dt in s.
"""
from __future__ import annotations

import numpy as np

MIN_IMP, MAX_IMP = 1e-4, 0.9999  # mujoco.mjMINIMP, mujoco.mjMAXIMP
WIDTH = 1e-3  # m; irrelevant when dmin == dmax
FORMS = ("implicit", "explicit")


def contact_params(k, c, invweight, dt, form: str = "implicit"):
    """(solref (..., 2), solimp (..., 5)) as numpy arrays for stiffness ``k`` and damping ``c`` (broadcast)."""
    k, c = np.asarray(k, np.float64), np.asarray(c, np.float64)
    if form not in FORMS:
        raise ValueError(f"form must be one of {FORMS}; got {form!r}")
    if form == "implicit":
        x = dt * c * invweight
        d = x / (1.0 + x)
        a, b = k * invweight / (1.0 + x), c * invweight / (1.0 + x)
        if np.any((d < MIN_IMP) | (d > MAX_IMP)):
            raise ValueError(f"implicit form needs dt*c*Ahat in [1e-4, 1e4]; got {x}; use form='explicit'")
    else:
        d = np.full(np.broadcast(k, c).shape, MIN_IMP)
        a, b = k * invweight * (1.0 - d), c * invweight * (1.0 - d)
    shape = np.broadcast(k, c).shape
    solref = np.stack(np.broadcast_arrays(-a, -b), axis=-1).reshape(shape + (2,))
    d = np.broadcast_to(d, shape)
    solimp = np.stack([d, d, np.full(shape, WIDTH), np.full(shape, 0.5), np.full(shape, 2.0)], axis=-1)
    return solref, solimp


def impratio(c, c_t):
    """MuJoCo opt.impratio giving elliptic friction rows the tangential damping ``c_t`` on a ground of damping ``c``."""
    return float(c_t) / float(c)

