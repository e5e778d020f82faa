import os

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from hand_fit_env import Camera, HandModel  # noqa: E402
from hand_fit_env.render import EGLDepthRenderer  # noqa: E402

SMALL = Camera().scaled(0.25)  # 160 x 120: fast, still resolves the fingers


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


def install_fake_plugin(folder, monkeypatch, module: str, source: str, entry: str) -> None:
    """Make ``module`` (with ``source``) importable from ``folder`` and declare it as an installed
    distribution with the optimizer entry point ``entry`` (e.g. ``"tiny-pso = mod:make"``)."""
    (folder / f"{module}.py").write_text(source)
    dist = folder / f"{module}-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {module.replace('_', '-')}\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text(f"[hand_fit_env.optimizers]\n{entry}\n")
    monkeypatch.syspath_prepend(str(folder))
