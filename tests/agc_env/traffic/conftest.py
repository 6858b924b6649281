"""Shared, module-cached fixtures of the traffic tests: Town10HD, its networks, episode 0."""

import pytest

from agc_env.scenario import get_scenario
from agc_env.town import load_town
from agc_env.traffic import Box, LaneNetwork, WalkNetwork


@pytest.fixture(scope="session")
def town():
    return load_town("Town10HD")


@pytest.fixture(scope="session")
def scenario():
    return get_scenario("town10hd", 0)


@pytest.fixture(scope="session")
def lanes(town):
    return LaneNetwork.for_town(town)


@pytest.fixture(scope="session")
def walkways(town):
    return WalkNetwork.for_town(town)


@pytest.fixture(scope="session")
def ugv_start(scenario):
    x, y, yaw = scenario.ugv_start
    return Box(x, y, yaw, 3.9, 1.8)
