import math

import pytest

from pipeline.robot import load_robot


@pytest.fixture(scope="session")
def demonstrator():
    return load_robot()


@pytest.fixture(scope="session")
def charged_angle():
    return math.radians(25.0)


from pathlib import Path  # noqa: E402

SAMPLES = Path(__file__).resolve().parents[1] / "sample_videos"


@pytest.fixture(scope="session")
def samples():
    return SAMPLES
