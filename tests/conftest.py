import math
import os
from pathlib import Path

import pytest

from pipeline.robot import load_robot
from pipeline.synthetic import cache
from pipeline.synthetic.footage import blurred_footage

SAMPLES = Path(__file__).resolve().parents[1] / "sample_videos"


def pytest_configure(config):
    """Rendered trials are kept in pytest's cache folder between runs (``pytest
    --cache-clear`` renders them again), unless the environment names another folder."""
    if getattr(config, "cache", None) is not None and cache.ENV not in os.environ:
        os.environ[cache.ENV] = str(config.cache.mkdir("rendered"))


@pytest.fixture(scope="session")
def demonstrator():
    return load_robot()


@pytest.fixture(scope="session")
def charged_angle():
    return math.radians(25.0)


@pytest.fixture(scope="session")
def samples():
    return SAMPLES


@pytest.fixture(scope="session")
def blurred_trial(demonstrator):
    """The demonstrator at 1000 fps, 1 ms exposure, 400x480, rendered once without noise."""
    return blurred_footage(demonstrator)
