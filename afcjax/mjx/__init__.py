"""MuJoCo / MJX cross-check of afcjax (optional extra: ``pip install afcjax[mjx]``).

Importing this package imports ``mujoco`` and ``mujoco.mjx``; ``import afcjax``
never does. Modules, one concern each:

- ``mjcf``: MJCF generator for the biped and its ground units, state mapping
  (``build``, ``mjcf_xml``, ``to_mujoco``, ``from_mujoco``, ``ContactOptions``);
- ``solref``: direct-format solref / solimp reproducing our Kelvin-Voigt step;
- ``drop``, ``replay``: drop tests (vmapped MJX sweep) and walking replay;
- ``checks``: ``run_checks(quick)`` -> list of result rows;
- ``report``: ``format_table(rows)``, ``format_json(rows)``;
- ``bench``: ``mjx_steps_per_second(batch, n_steps, dt)``, ``mujoco_steps_per_second`` (C, rollout).

See docs/mjx-crosscheck.md.
"""
from afcjax.mjx.bench import mjx_steps_per_second
from afcjax.mjx.checks import run_checks
from afcjax.mjx.mjcf import ContactOptions, build, from_mujoco, mjcf_xml, to_mujoco
from afcjax.mjx.report import format_json, format_table
from afcjax.mjx.solref import contact_params

__all__ = [
    "ContactOptions",
    "build",
    "contact_params",
    "format_json",
    "format_table",
    "from_mujoco",
    "mjcf_xml",
    "mjx_steps_per_second",
    "run_checks",
    "to_mujoco",
]
