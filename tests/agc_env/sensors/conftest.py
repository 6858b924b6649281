"""Shared fixtures of the sensor tests: the synthetic town and its raster (both immutable)."""

import pytest
from sensors_town import synthetic_town

from agc_env.sensors import TownRaster


@pytest.fixture(scope="session")
def town():
    return synthetic_town()


@pytest.fixture(scope="session")
def raster(town):
    return TownRaster.for_town(town, 0.1)
