"""Compliant, discontinuous ground: ground units and potholes (paper section 2.2).

A terrain is a sequence of ground units, each a Kelvin-Voigt material
(stiffness k in N/m, damping c in N*s/m, Tables 2-8), starting at a coordinate
``unit_start`` (ascending). The coordinate is the foot's x position in m
(``basis="x"``) or the index of the footstep the foot stands on
(``basis="step"``, as Tables 5, 6 and 8 list start steps j_i). Potholes are x
intervals [start, end) with no support: a foot over a pothole gets no ground
force and falls in. Arrays are padded to fixed sizes (unit starts with +inf
after the last unit, potholes with empty intervals at +inf), so terrains with
different numbers of units stack and vmap.

Two evaluation variants (``SimConfig.contact_model``): ``sharp`` (the
physics: step changes at unit boundaries and pothole edges) and ``smooth``
(logistic blends of width ``smooth_length``, for gradients).
"""
from __future__ import annotations

from typing import Any, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from afcjax._struct import pytree_dataclass, static_field
from afcjax.validation import ParameterError, check_choice, check_leaf_shapes, check_range, is_concrete

BASES = ("x", "step")
PAD = 1e9  # "never reached" coordinate of padding entries (m or steps); finite so gradients stay finite
STIFFNESS_RANGE = (0.0, 1e9)  # N/m, low end open
DAMPING_RANGE = (0.0, 1e8)  # N*s/m


def is_real(coordinate):
    """True for unit / pothole starts that are real entries, False for padding (at +-``PAD``)."""
    return np.asarray(coordinate) < PAD / 2
NO_SPAN_STEP = 10**9  # pothole_step of padding entries and of potholes given without a span step
_PER_ENTRY = ("unit_start", "unit_stiffness", "unit_damping", "pothole_start", "pothole_end", "pothole_step")


@pytree_dataclass
class Terrain:
    """Ground description; all fields but ``basis`` are array leaves.

    Shapes: ``unit_start``, ``unit_stiffness``, ``unit_damping`` (U,);
    ``pothole_start``, ``pothole_end`` (P,) in m; ``pothole_step`` (P,) int32,
    the span step of each pothole in the foothold plan (the step that lands on
    footstep P, Tables 7 and 9; ``NO_SPAN_STEP`` when not given), which the
    pothole strategies (``afcjax.control.strategy``) act on; scalars otherwise.
    ``friction`` is the Coulomb coefficient, ``tangential_damping`` (N*s/m)
    the viscosity of the regularised (creeping) stick phase, ``pothole_depth``
    (m) how far a foot must sink below the surface to count as fallen in.
    """

    unit_start: Any
    unit_stiffness: Any
    unit_damping: Any
    pothole_start: Any
    pothole_end: Any
    pothole_step: Any
    friction: Any = 0.8
    tangential_damping: Any = 2.0e4
    pothole_depth: Any = 0.02
    smooth_length: Any = 2.0e-4
    basis: str = static_field(default="x")

    @property
    def n_units(self) -> int:
        return int(np.shape(self.unit_start)[-1])

    @property
    def n_potholes(self) -> int:
        return int(np.shape(self.pothole_start)[-1])

    def validate(self) -> "Terrain":
        """Check shapes (``Terrain``'s docstring; a batch adds the same leading axes to every field) and ranges."""
        check_choice("terrain.basis", self.basis, BASES)
        for group in (("unit_start", "unit_stiffness", "unit_damping"), ("pothole_start", "pothole_end", "pothole_step")):
            shapes = {name: np.shape(getattr(self, name)) for name in group}
            if len(set(shapes.values())) > 1:
                raise ParameterError(f"terrain.{', terrain.'.join(group)} must have one shape (one entry per "
                                     f"{group[0].split('_')[0]}); got " + ", ".join(f"{k} {v}" for k, v in shapes.items()))
        units, holes = np.shape(self.unit_start), np.shape(self.pothole_start)
        if len(units) < 1 or units[-1] < 1:
            raise ParameterError(f"terrain.unit_start must have shape (U,), one entry per ground unit (U >= 1), for "
                                 f"one walk, and a batch's axes before it; got shape {units}")
        batch = units[:-1]
        if len(holes) < 1 or holes[:-1] != batch:
            raise ParameterError(f"terrain.pothole_start must have shape (P,), one entry per pothole (P >= 0), after "
                                 f"the batch axes of terrain.unit_start, {batch}; got shape {holes}")
        check_leaf_shapes("terrain", self, batch, "the batch axes of terrain.unit_start", skip=_PER_ENTRY)
        for name in ("unit_start", "pothole_start", "pothole_end"):  # padding is +-PAD, finite
            check_range(f"terrain.{name}", getattr(self, name), -10 * PAD, 10 * PAD, unit="m or steps")
        check_range("terrain.unit_stiffness", self.unit_stiffness, *STIFFNESS_RANGE, unit="N/m", lo_open=True)
        check_range("terrain.unit_damping", self.unit_damping, *DAMPING_RANGE, unit="N*s/m")
        check_range("terrain.friction", self.friction, 0.0, 10.0)
        check_range("terrain.tangential_damping", self.tangential_damping, 0.0, 1e9, unit="N*s/m")
        check_range("terrain.pothole_depth", self.pothole_depth, 0.0, 10.0, unit="m", lo_open=True)
        check_range("terrain.smooth_length", self.smooth_length, 0.0, 0.1, unit="m", lo_open=True)
        if not all(is_concrete(v) for v in (self.unit_start, self.pothole_start, self.pothole_end)):
            return self
        starts = np.asarray(self.unit_start)
        if np.any(np.diff(starts, axis=-1) < 0):
            raise ParameterError(f"terrain.unit_start must be ascending; got {starts.tolist()}")
        if holes[-1] == 0:
            return self
        lo = np.asarray(self.pothole_start).reshape(-1, holes[-1])  # one row per walk
        hi = np.asarray(self.pothole_end).reshape(-1, holes[-1])
        real = is_real(lo)
        empty = np.any(real & (hi <= lo), axis=1)
        order = np.argsort(np.where(real, lo, np.inf), axis=1, kind="stable")  # each row's real potholes first, by start
        a, b = np.take_along_axis(lo, order, axis=1), np.take_along_axis(hi, order, axis=1)
        overlap = np.any(np.take_along_axis(real, order, axis=1)[:, 1:] & (a[:, 1:] < b[:, :-1]), axis=1)
        if not np.any(empty | overlap):
            return self
        row = int(np.argmax(empty | overlap))
        if empty[row]:
            raise ParameterError("terrain potholes must have positive width (end > start)")
        count = int(np.sum(real[row]))
        intervals = list(zip(a[row, :count].tolist(), b[row, :count].tolist()))
        raise ParameterError(f"terrain potholes overlap: intervals {intervals}")


def flat(stiffness: float, damping: float, **kwargs: Any) -> Terrain:
    """One ground unit everywhere, no potholes (Tables 2-4 style grounds)."""
    return ground(unit_start=[-PAD], stiffness=[stiffness], damping=[damping], **kwargs)


def ground(
    unit_start: Sequence[float],
    stiffness: Sequence[float],
    damping: Sequence[float],
    potholes: Sequence[tuple[float, float]] = (),
    *,
    pothole_steps: Sequence[int] | None = None,
    basis: str = "x",
    n_units: int | None = None,
    n_potholes: int | None = None,
    **kwargs: Any,
) -> Terrain:
    """Validated terrain from unit starts and properties and (start, width) potholes in m.

    ``pothole_steps``: the span step of each pothole (integers, one per pothole),
    or None when the potholes are not tied to a foothold plan.
    ``n_units`` / ``n_potholes`` pad to a fixed size so that terrains of
    different lengths share one compiled simulation.
    """
    starts = _numbers("terrain unit_start", unit_start, "a list of numbers (m or steps), one per ground unit")
    k = _numbers("terrain stiffness", stiffness, "a list of numbers (N/m), one per ground unit")
    c = _numbers("terrain damping", damping, "a list of numbers (N*s/m), one per ground unit")
    if not (starts.shape == k.shape == c.shape) or starts.ndim != 1 or starts.size == 0:
        raise ParameterError(
            f"terrain unit_start, stiffness and damping must be 1-D of one length >= 1; got shapes "
            f"{starts.shape}, {k.shape}, {c.shape}"
        )
    n_u = n_units or starts.size
    if n_u < starts.size:
        raise ParameterError(f"terrain n_units = {n_u} is smaller than the {starts.size} units given")
    pad_u = n_u - starts.size
    starts = np.concatenate([starts, np.full(pad_u, PAD)])
    k = np.concatenate([k, np.full(pad_u, k[-1])])
    c = np.concatenate([c, np.full(pad_u, c[-1])])
    holes = _numbers("terrain potholes", potholes, "a list of [start, width] pairs in m, e.g. [[1.0, 0.2]]")
    if holes.size and (holes.ndim != 2 or holes.shape[1] != 2):
        raise ParameterError(f"terrain potholes must be a list of [start, width] pairs in m, e.g. [[1.0, 0.2]]; got "
                             f"{_shown(potholes)}")
    holes = holes.reshape(-1, 2)
    if np.any(holes[:, 1] <= 0):
        raise ParameterError(f"pothole widths must be > 0 m; got {holes[:, 1].tolist()}")
    n_p = n_potholes if n_potholes is not None else holes.shape[0]
    if n_p < holes.shape[0]:
        raise ParameterError(f"terrain n_potholes = {n_p} is smaller than the {holes.shape[0]} potholes given")
    pad_p = n_p - holes.shape[0]
    steps = (np.full(holes.shape[0], NO_SPAN_STEP) if pothole_steps is None
             else _numbers("terrain pothole_steps", pothole_steps, "one integer per pothole").reshape(-1))
    if steps.shape[0] != holes.shape[0] or not np.all(np.isfinite(steps) & (steps == np.round(steps))):
        raise ParameterError(f"terrain pothole_steps must be one integer per pothole; got {list(np.ravel(pothole_steps))} "
                             f"for {holes.shape[0]} potholes")
    lo = np.concatenate([holes[:, 0], np.full(pad_p, PAD)])
    hi = np.concatenate([holes[:, 0] + holes[:, 1], np.full(pad_p, PAD)])
    t = Terrain(
        unit_start=jnp.asarray(starts),
        unit_stiffness=jnp.asarray(k),
        unit_damping=jnp.asarray(c),
        pothole_start=jnp.asarray(lo),
        pothole_end=jnp.asarray(hi),
        pothole_step=jnp.asarray(np.concatenate([steps, np.full(pad_p, NO_SPAN_STEP)]).astype(np.int64), jnp.int32),
        basis=basis,
        **{name: jnp.asarray(v) for name, v in kwargs.items()},
    )
    return t.validate()



def _numbers(name: str, value: Any, form: str) -> np.ndarray:
    """``value`` as a float array; ``ParameterError`` naming ``name`` and the expected ``form`` when it is not
    numbers (strings, mappings, ragged lists)."""
    if isinstance(value, (str, bytes, dict)):
        raise ParameterError(f"{name} must be {form}; got {_shown(value)}")
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be {form}; got {_shown(value)}") from None


def _shown(value: Any) -> str:
    """``value`` for a message, cut to 80 characters."""
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def unit_properties(terrain: Terrain, coord, smooth: bool):
    """(k, c) of the ground unit at ``coord`` (x in m, or step index).

    Sharp: the last unit whose start is <= coord (the first unit before all).
    Smooth (x basis only): logistic blend across each start of width
    ``smooth_length``. Step indices are integers, so they are never blended.
    """
    k, c, s = terrain.unit_stiffness, terrain.unit_damping, terrain.unit_start
    if smooth and terrain.basis == "x":
        w = jax.nn.sigmoid((coord - s[1:]) / terrain.smooth_length)
        return k[0] + jnp.sum(w * jnp.diff(k)), c[0] + jnp.sum(w * jnp.diff(c))
    idx = jnp.clip(jnp.sum(coord >= s) - 1, 0, s.shape[0] - 1)
    return k[idx], c[idx]


def support(terrain: Terrain, x, smooth: bool):
    """1 where the ground supports a foot at ``x`` (m), 0 over a pothole; smooth blend optional."""
    lo, hi = terrain.pothole_start, terrain.pothole_end
    if smooth:
        inside = jax.nn.sigmoid((x - lo) / terrain.smooth_length) * jax.nn.sigmoid((hi - x) / terrain.smooth_length)
        return jnp.prod(1.0 - inside)
    inside = (x >= lo) & (x < hi)
    return 1.0 - jnp.any(inside).astype(jnp.result_type(x))


def in_pothole(terrain: Terrain, x):
    """True where ``x`` (m) is inside a pothole (sharp test; used for fall detection)."""
    return jnp.any((x >= terrain.pothole_start) & (x < terrain.pothole_end))
