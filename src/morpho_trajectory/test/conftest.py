"""Shared fixtures of the morpho_trajectory tests."""
from dataclasses import replace

import pytest

from morpho_model.vehicle import load_vehicle


@pytest.fixture(scope="session")
def vehicle():
    return load_vehicle()


@pytest.fixture(scope="session")
def slow_servo_vehicle(vehicle):
    """The vehicle with a servo five times slower (10 s for a full fold)."""
    return replace(vehicle, fold=replace(vehicle.fold, full_fold_time_s=10.0))
