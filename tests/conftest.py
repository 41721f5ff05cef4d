from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def profile():
    from snakecli.io.profile import load_profile

    return load_profile("snake24")


@pytest.fixture(scope="session")
def robot(profile):
    return profile.robot


@pytest.fixture(scope="session")
def geometry(robot):
    return robot.geometry


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


@pytest.fixture(scope="session")
def small_path():
    """A short path (3 points, 2 segments + lead-in) for quick planning tests."""
    from snakecli.io.paths import parse_path

    return parse_path("x,y,z\n10,0,1230\n20,0,1230\n20,10,1230\n", name="small.csv")
