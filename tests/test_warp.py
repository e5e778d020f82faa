"""The MuJoCo Warp backend: it agrees with EGL (runs on Warp's CPU device; slow on first use: kernels
compile), and Warp's start-up line about a missing CUDA driver is silenced (needs no Warp)."""

import os

import gymnasium as gym
import numpy as np
import pytest
from helpers import SMALL

from hand_fit_env.render import RendererError, make_renderer


@pytest.fixture(scope="module")
def mujoco_warp():
    """The tests that use Warp are skipped without it."""
    return pytest.importorskip("mujoco_warp", reason="the [warp] extra is part of [dev]; CI installs it")


@pytest.fixture(scope="module")
def warp_renderer(mujoco_warp, hand):
    with make_renderer(hand, SMALL, "warp") as renderer:
        yield renderer


# --------------------------------------------------------------------------------------- agreement with EGL
@pytest.mark.slow
@pytest.mark.usefixtures("mujoco_warp")
def test_depth_and_silhouettes_agree_with_egl(hand, renderer, warp_renderer, rng):
    poses = np.clip(hand.rest_pose + rng.normal(0, 4, (12, hand.dim)), hand.lower, hand.upper)
    gl, traced = renderer.render(poses), warp_renderer.render(poses)
    np.testing.assert_array_equal(warp_renderer.render(poses), traced)  # deterministic
    assert traced.shape == gl.shape and traced.dtype == np.float32
    both, either = (gl > 0) & (traced > 0), (gl > 0) | (traced > 0)
    iou = both.sum(axis=(1, 2)) / either.sum(axis=(1, 2))
    assert iou.min() >= 0.99, iou
    assert np.percentile(np.abs(gl - traced)[both], 95) <= 1.0  # mm
    region = SMALL.region_around(gl[0] > 0, 8)
    cut = warp_renderer.render(poses[:3], region)
    full = traced[:3][:, region.slices[0], region.slices[1]]
    np.testing.assert_array_equal(cut > 0, full > 0)  # a region is the full image's pixels there
    np.testing.assert_allclose(cut, full, rtol=0, atol=0.05)  # float32 rays: depth within 0.05 mm


@pytest.mark.slow
@pytest.mark.usefixtures("mujoco_warp")
def test_matching_errors_agree_within_one_percent(rng):
    errors = {}
    noise = rng.normal(0, 3, (10, 26))
    for backend in ("egl", "warp"):
        env = gym.make("HandFit-v0", camera=SMALL, backend=backend)
        _, info = env.reset(seed=0)
        hand = env.unwrapped
        truth = info["initial_pose"]
        shifted = truth.copy()
        shifted[0] += 120.0  # partly outside the region of interest
        poses = np.clip(np.vstack([truth + noise, shifted]), hand.model.lower, hand.model.upper)
        errors[backend] = hand.evaluate(poses)
        assert hand.evaluate(truth[None])[0] == 0.0  # its own synthetic frame, drawn by the same renderer
        env.close()
    np.testing.assert_allclose(errors["warp"], errors["egl"], rtol=0.01, atol=0.01)


# ------------------------------------------------------------------------------------------ bad options
@pytest.mark.slow
@pytest.mark.usefixtures("mujoco_warp")
def test_bad_options_are_refused(hand):
    with pytest.raises(ValueError, match="tessellation applies to the 'egl' backend"):
        gym.make("HandFit-v0", camera=SMALL, backend="warp", tessellation=(12, 6))
    from hand_fit_env.render.warp import WarpDepthRenderer

    with pytest.raises(RendererError, match="no device"):
        WarpDepthRenderer(hand, SMALL, device="cuda:7")


# ------------------------------------------------------------------------ Warp's no-driver line, silenced
NO_DRIVER = ("Warp CUDA warning: Could not find or load the NVIDIA CUDA driver. GPU execution will not be "
             "available.\n")


def test_init_warp_drops_only_the_no_driver_line(capfd):
    from hand_fit_env.render.warp import _init_warp

    class FakeWarp:
        calls = 0

        def init(self) -> None:
            FakeWarp.calls += 1
            os.write(2, b"something before\n")
            os.write(2, NO_DRIVER.encode())
            os.write(2, b"something else\n")

    _init_warp(FakeWarp())
    assert FakeWarp.calls == 1
    err = capfd.readouterr().err
    assert "Could not find or load the NVIDIA CUDA driver" not in err
    assert "something before\n" in err and "something else\n" in err
    assert err.index("something before") < err.index("something else")
    os.write(2, b"after\n")  # file descriptor 2 is restored
    assert capfd.readouterr().err == "after\n"
