"""Walk status codes (int32), stored in results instead of raising inside jit.

A walk starts RUNNING and ends in exactly one other code; once it leaves
RUNNING its state is frozen. Codes >= STALL are falls or failures. ``MESSAGES`` says what
each means (``message(code)``); ``simulate(..., throw=True)`` raises with it.
"""
from __future__ import annotations

RUNNING = 0
COMPLETED = 1
STALL = 2
HIP_COLLAPSE = 3
FOOT_IN_POTHOLE = 4
NONFINITE = 5
TIMEOUT = 6
POLICY_FAILURE = 7

NAMES = {
    RUNNING: "running",
    COMPLETED: "completed",
    STALL: "stall",
    HIP_COLLAPSE: "hip_collapse",
    FOOT_IN_POTHOLE: "foot_in_pothole",
    NONFINITE: "nonfinite",
    TIMEOUT: "timeout",
    POLICY_FAILURE: "policy_failure",
}


MESSAGES = {
    RUNNING: "still walking (never a final status)",
    COMPLETED: "walked the requested number of cycles",
    STALL: "the CoM moved backwards before the next touchdown (fell back)",
    HIP_COLLAPSE: "the hip dropped below gait.min_hip_height",
    FOOT_IN_POTHOLE: "a foot sank terrain.pothole_depth below the surface (fell into a pothole)",
    NONFINITE: "NaN or inf in the state (reported; the other walks of a batch carry on)",
    TIMEOUT: "a cycle lasted longer than gait.max_cycle_time, or the walk reached max_time",
    POLICY_FAILURE: "the high-level policy could not produce a command (e.g. the AFC found no root too often)",
}


def message(code: int) -> str:
    """One line saying what status ``code`` means."""
    return MESSAGES.get(int(code), "unknown status code")


def name(code: int) -> str:
    """Human-readable name of a status code."""
    return NAMES.get(int(code), f"unknown({int(code)})")


def code_of(status_name: str) -> int:
    """The code of a status name (``name``'s inverse); ValueError for an unknown name."""
    for code, known in NAMES.items():
        if known == status_name:
            return code
    raise ValueError(f"unknown status name {status_name!r}; known: {', '.join(NAMES.values())}")


def help_text() -> str:
    """How a walk ends, for ``--help``: every final status with its meaning, and the cycle convention."""
    lines = ["cycles are counted from 1; a walk that falls in cycle n (fall_cycle) has completed n - 1 cycles",
             "", "statuses:"]
    lines += [f"  {NAMES[code]:<16} {MESSAGES[code]}" for code in NAMES if code != RUNNING]
    return "\n".join(lines)
