import os

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from helpers import SMALL  # noqa: E402

from hand_fit_env import Camera, HandModel  # noqa: E402
from hand_fit_env.render import EGLDepthRenderer  # noqa: E402


@pytest.fixture(scope="session")
def hand() -> HandModel:
    return HandModel()


@pytest.fixture(scope="session")
def small_camera() -> Camera:
    return SMALL


@pytest.fixture(scope="module")
def renderer(hand):
    with EGLDepthRenderer(hand, SMALL) as r:
        yield r


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)
