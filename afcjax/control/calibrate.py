"""The rod model calibrated to the robot: ``RodConstants`` fitted to the full model's one-cycle map.

The paper's rod (``rod.PAPER_ROD``, a uniform rod pivoting on its foot) does not describe this robot's
gait: its stance leg holds the CoM height (a linear inverted pendulum more than a rod) and its motors add
energy every cycle, so the lambda that eq. (2) identifies on it sits near -1.4 and the AFC needs a clip
at -2 (docs/calibration.md). Here the three constants of eq. (1) (``rod.RodConstants``: c_K, c_W, kappa)
are fitted to cycles of the full robot on continuous ground, so that lambda = 0 is this robot's own
undisturbed cycle and the paper's law can work with |lambda| <= 1.

1. **Data** (``cycle_data``; ``analysis.calibration.probe_cycles`` simulates the walks): walks of the AFC whose
   every command x_fc is perturbed by a pseudo-random offset (``ProbingAFC``, uniform in +-``amplitude``), so
   that (u_i, x_i, x_f) cover the neighbourhood of the gait and not just its fixed point; the cycle records
   (u_i, v_i, x_i, y_i, x_f, u_f) of every cycle from ``skip`` on that is followed by another completed one (a cycle into a fall is not
   a sample of walking). Continuous ground only: no pothole case is ever used.
2. **Fit** (``fit_rod_constants``): least squares over the constants and one lambda per ground, residual
   (U(lambda_g; c) - u_f) / u_f per cycle, plus ``ridge`` * lambda_g per ground; Levenberg-Marquardt
   (optimistix) with the exact Jacobian of the residuals by autodiff (forward mode through eq. 1), in
   float64. The ridge fixes the gauge: without it lambda and the constants trade against each other
   (lambda scales the same energy terms the constants do) and the fit drifts to lambda ~ -2; with it the
   average robot goes into the constants and only the grounds' differences into lambda_g.
3. **Check** (``one_cycle_errors``): the controller's own use, eq. (1) with lambda identified by eq. (2)
   on the cycle before (clipped to [lam_min, lam_max]), predicting the measured u_f.

Units: m, m/s, s; lambda and the constants are dimensionless.
"""
from __future__ import annotations

import dataclasses
import json
from importlib import resources
from typing import Any, NamedTuple, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from afcjax._struct import pytree_dataclass
from afcjax.control import rod
from afcjax.control.afc import AFC, AFCParams
from afcjax.validation import check_range

FREE_CONSTANTS = ("kinetic_gain", "work_gain", "radius_weight")
"""The ``RodConstants`` fields that ``fit_rod_constants`` fits by default."""

LEVEL_START = rod.RodConstants(kinetic_gain=1.0, work_gain=1.0, radius_weight=0.0)
"""The fit's start: a lossless linear inverted pendulum (u_f^2 = K + g (x_f^2 - x_i^2) / y at lambda = 0)."""

LM_TOLERANCES = dict(rtol=1e-10, atol=1e-12)
"""The Levenberg-Marquardt tolerances of ``fit_rod_constants`` (``optimistix.LevenbergMarquardt``'s rtol, atol)."""

RECORD_FIELDS = ("u_i", "v_i", "x_i", "y_i", "x_f", "u_f")
"""The cycle-record fields eq. (1) reads (``afcjax.sim.records.CycleRecord``)."""


@pytree_dataclass
class ProbeParams:
    """Parameters of ``ProbingAFC``: the AFC's (``AFCParams``), the walk's perturbation seed (an integer
    leaf) and the perturbation's half-width ``amplitude`` (m)."""

    afc: Any = AFCParams()
    seed: Any = 0
    amplitude: Any = 0.01

    def validate(self) -> "ProbeParams":
        self.afc.validate()
        check_range("probe.amplitude", self.amplitude, 0.0, 0.05, unit="m")
        check_range("probe.seed", self.seed, 0, 2**31 - 1)
        return self


class ProbeState(NamedTuple):
    """The AFC's state and the index of the cycle about to start (int32)."""

    afc: Any
    cycle: Any


@dataclasses.dataclass(frozen=True)
class ProbingAFC:
    """The AFC with every command's x_fc moved by a pseudo-random offset, uniform in +-amplitude (m), drawn
    from (seed, cycle index): a persistently exciting input for identifying the one-cycle map. The AFC
    itself sees its own command (its relaxation goes on from the unperturbed x_fc); the tracking offset and
    the record see the perturbed one. ``params.policy`` is a ``ProbeParams``."""

    afc: AFC = AFC()

    def _perturbed(self, probe: ProbeParams, cycle, command):
        x_fc = jnp.asarray(command.final_com_x)
        key = jax.random.fold_in(jax.random.PRNGKey(probe.seed), cycle)
        offset = probe.amplitude * jax.random.uniform(key, (), x_fc.dtype, -1.0, 1.0)
        return command._replace(final_com_x=jnp.clip(x_fc + offset, probe.afc.final_x_min, probe.afc.final_x_max))

    def init(self, params):
        command, state = self.afc.init(params.replace(policy=params.policy.afc))
        return self._perturbed(params.policy, 0, command), ProbeState(state, jnp.int32(0))

    def update(self, params, state: ProbeState, record):
        command, afc_state = self.afc.update(params.replace(policy=params.policy.afc), state.afc, record)
        cycle = state.cycle + 1
        return self._perturbed(params.policy, cycle, command), ProbeState(afc_state, cycle)


class CycleData(NamedTuple):
    """Cycles of the full robot, one row each (NumPy arrays of shape (n,)).

    u_i, v_i, x_i, y_i, x_f, u_f: the cycle's record (m/s, m; ``CycleRecord``); previous: the same six
    fields of the cycle before (a dict), for the controller-style check; ground: index of the row's ground
    in the ``grounds`` it was collected on; walk: index of its walk; speed: its walk's u_fd (m/s).
    """

    u_i: np.ndarray
    v_i: np.ndarray
    x_i: np.ndarray
    y_i: np.ndarray
    x_f: np.ndarray
    u_f: np.ndarray
    previous: dict
    ground: np.ndarray
    walk: np.ndarray
    speed: np.ndarray

    def select(self, mask) -> "CycleData":
        """The rows where ``mask`` (bool (n,)) is true."""
        return CycleData(*(getattr(self, f)[mask] for f in RECORD_FIELDS),
                         {k: v[mask] for k, v in self.previous.items()}, self.ground[mask], self.walk[mask],
                         self.speed[mask])

    def __len__(self) -> int:
        return int(self.u_f.shape[0])


def cycle_data(result, ground_of_walk, speed_of_walk, *, skip: int = 2) -> CycleData:
    """The walking cycles of a batch ``WalkResult`` as ``CycleData``.

    Kept: cycles skip .. cycles - 2 of each walk (the start-up's first ``skip`` cycles and the last
    completed cycle, which may run into a fall, are left out). ground_of_walk, speed_of_walk: (walks,)
    ground index and u_fd (m/s) of each walk.
    """
    records = {f: np.asarray(getattr(result.records, f), np.float64) for f in RECORD_FIELDS}
    cycles = np.asarray(result.cycles)
    walk, cycle = zip(*[(j, n) for j in range(cycles.shape[0]) for n in range(max(skip, 1), cycles[j] - 1)]) or ((), ())
    walk, cycle = np.asarray(walk, int), np.asarray(cycle, int)
    now = {f: records[f][walk, cycle] for f in RECORD_FIELDS}
    before = {f: records[f][walk, cycle - 1] for f in RECORD_FIELDS}
    return CycleData(**now, previous=before, ground=np.asarray(ground_of_walk)[walk], walk=walk,
                     speed=np.asarray(speed_of_walk, np.float64)[walk])


def rod_speeds(constants: rod.RodConstants, lam, data: dict):
    """Eq. (1) on each row: U(lam_j; constants) for the rows of ``data`` (a dict of the record fields v_i, u_i, x_i,
    x_f, y_i as (n,) arrays) and lam (n,). m/s, shape (n,); jittable and differentiable in constants and lam."""
    return jax.vmap(lambda l, vi, ui, xi, xf, yi: rod.rod_velocity(l, vi, ui, xi, xf, yi, constants=constants))(
        lam, data["v_i"], data["u_i"], data["x_i"], data["x_f"], data["y_i"])


def identified_lambda(constants: rod.RodConstants, data: dict, *, lam_min=-np.inf, lam_max=np.inf) -> np.ndarray:
    """Eq. (2), exact, on each row of ``data`` (a dict of the six record fields, (n,) arrays): lambda with
    U(lambda) = u_f, clipped to [lam_min, lam_max] (unclipped by default). Shape (n,)."""
    def one(uf, vi, ui, xi, xf, yi):
        return rod.identify_lambda_closed_form(uf, vi, ui, xi, xf, yi, lam_min=lam_min, lam_max=lam_max,
                                               constants=constants)[0]
    return np.asarray(jax.vmap(one)(*(jnp.asarray(data[f]) for f in ("u_f", "v_i", "u_i", "x_i", "x_f", "y_i"))))


def one_cycle_predictions(constants: rod.RodConstants, data: CycleData, *, lam_min=-1.0, lam_max=1.0) -> np.ndarray:
    """U per row (m/s, shape (n,)): eq. (1) with lambda identified by eq. (2) on the cycle before (clipped to
    [lam_min, lam_max]), the row's measured start state and x_f. The AFC's own use of the model."""
    lam = identified_lambda(constants, data.previous, lam_min=lam_min, lam_max=lam_max)
    now = {f: jnp.asarray(getattr(data, f)) for f in RECORD_FIELDS}
    return np.asarray(rod_speeds(constants, jnp.asarray(lam), now))


def one_cycle_errors(constants: rod.RodConstants, data: CycleData, *, lam_min=-1.0, lam_max=1.0) -> np.ndarray:
    """|U - u_f| / u_f per row, U = ``one_cycle_predictions``, against the row's measured u_f. Dimensionless, (n,)."""
    return np.abs(one_cycle_predictions(constants, data, lam_min=lam_min, lam_max=lam_max) - data.u_f) / data.u_f


class Calibration(NamedTuple):
    """A fit's outcome: the constants (``rod.RodConstants`` of Python floats), the lambda of each ground
    ((grounds,) array), the per-row relative residual (n,) at the fit, the solver's step count, and whether
    it converged."""

    constants: rod.RodConstants
    ground_lambda: np.ndarray
    residuals: np.ndarray
    steps: int
    converged: bool


def calibration_problem(data: CycleData, *, free: Sequence[str] = FREE_CONSTANTS,
                        start: rod.RodConstants = LEVEL_START, ridge: float = 1.0):
    """The least-squares problem of ``fit_rod_constants``: (residuals, z0).

    z: the ``free`` fields of ``RodConstants`` in that order, then one lambda per ground, shape
    (len(free) + grounds,), dimensionless. ``residuals(z)``: (U(lambda_g; constants) - u_f) / u_f per row,
    then ``ridge`` * lambda_g per ground, shape (len(data) + grounds,), dimensionless; pure, jittable and
    differentiable in z. z0: the ``start`` constants and every lambda 0. Call it, and use both, under
    ``jax.enable_x64(True)`` (the rows are float64).
    """
    rows = {f: jnp.asarray(getattr(data, f), jnp.float64) for f in RECORD_FIELDS}
    ground = jnp.asarray(data.ground)
    n_grounds = int(data.ground.max()) + 1

    def residuals(z):
        lam = z[len(free):][ground]
        speed = rod_speeds(constants_of(z, free=free, start=start), lam, rows)
        return jnp.concatenate([(speed - rows["u_f"]) / rows["u_f"], ridge * z[len(free):]])

    z0 = jnp.concatenate([jnp.asarray([float(getattr(start, name)) for name in free]), jnp.zeros(n_grounds)])
    return residuals, z0


def constants_of(z, *, free: Sequence[str] = FREE_CONSTANTS, start: rod.RodConstants = LEVEL_START) -> rod.RodConstants:
    """``start`` with its ``free`` fields set to z[0 .. len(free) - 1] (the layout of ``calibration_problem``)."""
    return start.replace(**{name: z[i] for i, name in enumerate(free)})


def fit_rod_constants(data: CycleData, *, free: Sequence[str] = FREE_CONSTANTS, start: rod.RodConstants = LEVEL_START,
                      ridge: float = 1.0, max_steps: int = 200) -> Calibration:
    """Fit the ``free`` fields of ``RodConstants`` and one lambda per ground to ``data`` (module doc, item 2).

    Residuals: (U(lambda_g; constants) - u_f) / u_f per row and ``ridge`` * lambda_g per ground
    (``calibration_problem``); optimistix Levenberg-Marquardt (``LM_TOLERANCES``), exact Jacobian by autodiff,
    float64. Fields not in ``free`` keep their ``start`` value.
    """
    import optimistix as optx

    with jax.enable_x64(True):
        residuals, z0 = calibration_problem(data, free=free, start=start, ridge=ridge)
        solution = optx.least_squares(lambda z, _: residuals(z), optx.LevenbergMarquardt(**LM_TOLERANCES), z0,
                                      max_steps=max_steps, throw=False)
        z = np.asarray(solution.value)
        fitted = constants_of([float(v) for v in z], free=free, start=start)
        fitted = rod.RodConstants(*(float(getattr(fitted, f.name)) for f in dataclasses.fields(rod.RodConstants)))
        return Calibration(fitted, z[len(free):], np.asarray(residuals(jnp.asarray(z)))[: len(data)],
                           int(solution.stats["num_steps"]), bool(solution.result == optx.RESULTS.successful))


CALIBRATION_FILE = "rod_calibration.json"
"""The calibration that ``python -m analysis.calibration`` writes (``afcjax/control/data/``)."""


def load_calibration() -> dict:
    """The stored calibration (``CALIBRATION_FILE``): constants, provenance and fit statistics, as written."""
    return json.loads(resources.files("afcjax.control").joinpath("data", CALIBRATION_FILE).read_text())


def calibrated_rod() -> rod.RodConstants:
    """The stored calibrated ``RodConstants`` (``load_calibration``; docs/calibration.md)."""
    return rod.RodConstants(**load_calibration()["constants"])

