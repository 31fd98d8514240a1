"""Walk status codes (int32), stored in results instead of raising inside jit.

A walk starts RUNNING and ends in exactly one other code; once it leaves
RUNNING its state is frozen. Codes >= STALL are falls or failures.
"""
from __future__ import annotations

RUNNING = 0
COMPLETED = 1  # walked the requested number of cycles
STALL = 2  # CoM stopped and moved backwards (fell back) before the touchdown
HIP_COLLAPSE = 3  # hip dropped below gait.min_hip_height
FOOT_IN_POTHOLE = 4  # a foot sank below the surface by terrain.pothole_depth
NONFINITE = 5  # NaN or inf in the state (reported, the batch carries on)
TIMEOUT = 6  # one cycle lasted longer than gait.max_cycle_time, or the walk ran out of time
POLICY_FAILURE = 7  # the high-level policy reported it could not produce a command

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


def name(code: int) -> str:
    """Human-readable name of a status code."""
    return NAMES.get(int(code), f"unknown({int(code)})")
