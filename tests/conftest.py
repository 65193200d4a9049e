"""Shared pytest fixtures for the rtcontrol test suite."""

import numpy as np
import pytest


@pytest.fixture
def rng():
    """Seeded random generator; pass it explicitly to anything that draws noise."""
    return np.random.default_rng(12345)
