import math

import pytest

from pipeline.robot import load_robot


@pytest.fixture(scope="session")
def demonstrator():
    return load_robot()


@pytest.fixture(scope="session")
def charged_angle():
    return math.radians(25.0)
