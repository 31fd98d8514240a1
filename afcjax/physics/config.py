"""Static simulation settings and the float64 switch.

``SimConfig`` is hashable and passed as a static argument: changing it
recompiles, changing any parameter PyTree leaf does not.
"""
from __future__ import annotations

import contextlib
import dataclasses

import jax

from afcjax.validation import ParameterError, check_choice

CONTACT_MODELS = ("sharp", "smooth")
CONTACT_ONSETS = ("crossing", "step_start")
# s: the longest step measured to walk as dt = 1e-5 s does (status and cycles, every ground within the ground
# spring's bound, afcjax.physics.limits); at 5e-3 s walks fell on soft and on damped grounds alike (docs/model.md
# section 4, python -m analysis.integrator_limits)
DT_MAX = 2e-3


@dataclasses.dataclass(frozen=True)
class SimConfig:
    """Integrator and contact-law settings.

    dt: fixed time step (s), in (0, ``DT_MAX``]; a walk also checks it against its ground
    (``afcjax.physics.limits.check_time_step``). contact_model: ``sharp`` (Kelvin-Voigt with exact
    switches; the physics) or ``smooth`` (softened switches for gradients).
    contact_passes: passes of the implicit contact solve (sharp model; see
    ``contact.contact_impulses``): 1 = stick only, 2 = frictionless pass to
    find the pushing feet, then stick, 3 = also put sliding feet on the
    friction cone inside the solve. smooth_force (N): force scale of the smooth variant's
    soft clamps. contact_onset (sharp model; see ``contact.contact_impulses``):
    ``crossing`` = a foot that reaches the surface during the step is in
    contact for the part of the step after the crossing (its damper acts on
    the penetration gained after the crossing only); ``step_start`` = contact
    exists only in steps that begin in penetration, as in MuJoCo (used by the
    MuJoCo cross-checks, ``afcjax.mjx``).
    """

    dt: float = 1e-4
    contact_model: str = "sharp"
    contact_passes: int = 3
    smooth_force: float = 0.5
    contact_onset: str = "crossing"

    def __post_init__(self):
        check_choice("config.contact_model", self.contact_model, CONTACT_MODELS)
        check_choice("config.contact_onset", self.contact_onset, CONTACT_ONSETS)
        if not (0.0 < self.dt <= DT_MAX):
            raise ParameterError(f"config.dt must be in (0, {DT_MAX:g}] s, where the integrator is trusted for this "
                                 f"model (beyond it walks fail from the integrator, not the robot: docs/model.md "
                                 f"section 4); got {self.dt!r}")
        if self.contact_passes not in (1, 2, 3):
            raise ParameterError(f"config.contact_passes must be 1, 2 or 3; got {self.contact_passes!r}")
        if not self.smooth_force > 0:
            raise ParameterError(f"config.smooth_force must be > 0 N; got {self.smooth_force!r}")

    @property
    def smooth(self) -> bool:
        return self.contact_model == "smooth"


@contextlib.contextmanager
def float64():
    """Context manager that enables float64 inside it (never flipped on import)."""
    previous = jax.config.jax_enable_x64
    jax.config.update("jax_enable_x64", True)
    try:
        yield
    finally:
        jax.config.update("jax_enable_x64", previous)
