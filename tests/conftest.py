"""Fixtures shared by the tests; the suite runs only on this checkout (checkout.py)."""
import numpy as np
import pytest

from checkout import checkout_problem


def pytest_configure(config):
    problem = checkout_problem()
    if problem:
        raise pytest.UsageError(problem)


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
