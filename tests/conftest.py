"""Shared fixtures: float64 on demand (never flipped on import)."""
import pytest

import afcjax


@pytest.fixture
def x64():
    """Run the test body with float64 enabled, restoring the previous setting after."""
    with afcjax.float64():
        yield


@pytest.fixture(scope="session")
def nominal_params():
    return afcjax.WalkParams(afcjax.RobotParams(), afcjax.flat_ground(48e4, 100.0), afcjax.GaitParams())
