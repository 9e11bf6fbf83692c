"""Fixtures of the models tests: one torch thread, a small deterministic set of handovers."""

import pytest
import torch
from models_fixtures import make_handovers


@pytest.fixture(autouse=True)
def _one_thread():
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture(scope="session")
def handovers():
    """5 pairs x 8 handovers."""
    return make_handovers()
