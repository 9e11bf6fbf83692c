"""Fixtures shared by the Drake system tests."""

import pytest

from gripmpc.models import GripForecaster, load_forecaster


@pytest.fixture(scope="module")
def forecaster() -> GripForecaster:
    """The shipped default forecaster (gripmpc/models/checkpoints/forecaster.npz), as the systems load it."""
    return load_forecaster()
