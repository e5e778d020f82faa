import os

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from helpers import RECORDED_FRAMES, SMALL  # noqa: E402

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


@pytest.fixture(scope="session")
def paper_frames(hand) -> tuple[np.ndarray, np.ndarray]:
    """The first RECORDED_FRAMES frames of paper-synthetic at 160 x 120 (ray cast, whole mm) and their poses."""
    pytest.importorskip("numba", reason="the [raycast] extra (numba) is part of [dev]")
    from hand_fit_env.render.raycast import RaycastDepthRenderer
    from hand_fit_env.sequences import SyntheticSequence

    poses = SyntheticSequence.paper(hand).ground_truth[:RECORDED_FRAMES]
    with RaycastDepthRenderer(hand, SMALL, threads=1) as renderer:
        frames = np.round(renderer.render(poses))
    assert np.count_nonzero(frames[0]) > 500  # the hand is in view
    return frames, np.asarray(poses)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)
