"""HandCrop: a small observation around the hand for learning agents, and Gymnasium's wrapper contract."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.wrappers import RescaleAction
from helpers import SMALL

import hand_fit_env  # noqa: F401  (registers HandFit-v0)
from hand_fit_env.wrappers import HandCrop, hand_square


@pytest.fixture()
def cropped():
    env = HandCrop(RescaleAction(gym.make("HandFit-v0", backend="raycast", threads=1, camera=SMALL), -1.0, 1.0),
                   size=32)
    yield env
    env.close()


def test_the_cropped_env_passes_gymnasium_s_checker_and_keeps_rewards_and_infos(cropped):
    check_env(cropped, skip_render_check=True)
    plain = RescaleAction(gym.make("HandFit-v0", backend="raycast", threads=1, camera=SMALL), -1.0, 1.0)
    try:
        obs, info = cropped.reset(seed=0)
        plain_obs, plain_info = plain.reset(seed=0)
        assert obs["depth"].shape == (32, 32) and obs["depth"].dtype == np.float32
        assert cropped.observation_space.contains(obs)
        np.testing.assert_array_equal(obs["previous_estimate"], plain_obs["previous_estimate"])
        action = np.zeros(26)
        _, reward, *_, step_info = cropped.step(action)
        _, plain_reward, *_, plain_step_info = plain.step(action)
        assert reward == plain_reward and step_info["matching_error"] == plain_step_info["matching_error"]
        assert sum(v.nbytes for v in obs.values()) == 32 * 32 * 4 + 4 * 4 + 26 * 8
    finally:
        plain.close()


def test_the_crop_is_the_square_around_the_hand_relative_to_its_median_depth():
    depth = np.zeros((40, 60), np.float32)
    depth[10:20, 30:40] = 600.0
    depth[10:12, 30:40] = 750.0  # 150 mm behind: +1
    square, box = hand_square(depth, margin=0.0)
    assert box == (30, 10, 10) and square.shape == (10, 10) and np.all(square > 0)
    env = HandCrop(gym.make("HandFit-v0", camera=SMALL), size=10, margin=0.0, band_mm=150.0)
    try:
        obs = env.observation({"depth": depth, "previous_estimate": np.zeros(26)})
    finally:
        env.close()
    np.testing.assert_array_equal(obs["crop"], [30, 10, 10, 600])
    assert np.all(obs["depth"][2:] == 0.0) and np.all(obs["depth"][:2] == 1.0)


def test_a_hand_at_the_border_is_padded_with_no_data_and_no_hand_is_ones():
    depth = np.zeros((40, 60), np.float32)
    depth[0:6, 0:4] = 500.0
    square, (u0, v0, side) = hand_square(depth, margin=0.5)
    assert side == 12 and u0 < 0 and v0 < 0 and np.count_nonzero(square) == 24
    env = HandCrop(gym.make("HandFit-v0", camera=SMALL), size=16)
    try:
        empty = env.observation({"depth": np.zeros((40, 60), np.float32), "previous_estimate": np.zeros(26)})
    finally:
        env.close()
    assert np.all(empty["depth"] == 1.0) and np.all(empty["crop"] == 0.0)


@pytest.mark.parametrize(("kwargs", "message"), [({"size": 4}, "size"), ({"margin": -0.1}, "margin"),
                                                 ({"band_mm": 0}, "band_mm")])
def test_bad_crop_settings_are_refused(kwargs, message):
    env = gym.make("HandFit-v0", camera=SMALL)
    try:
        with pytest.raises(ValueError, match=message):
            HandCrop(env, **kwargs)
    finally:
        env.close()
