"""optimizers.track on HandFit-v0 itself (the ray caster at 160 x 120, one thread, 60 evaluations per
frame): where the episode ends, the progress lines, and the arguments it refuses.

The tracking loop on a cheap stand-in environment is in test_optimizers.py.
"""

from __future__ import annotations

import logging

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("numba", reason="the [raycast] extra (numba) is part of [dev]")

from helpers import SMALL  # noqa: E402

import hand_fit_env  # noqa: E402, F401  (registers HandFit-v0)
import optimizers  # noqa: E402
from hand_fit_env import DepthSequence  # noqa: E402


# ------------------------------------------------------------------------------- where the episode ends
def test_track_stops_when_a_time_limit_truncates_the_episode():
    env = gym.make("HandFit-v0", backend="raycast", camera=SMALL, threads=1, max_episode_steps=3)
    try:
        assert env.unwrapped.num_frames == 150
        result = hand_fit_env.track(env, optimizers.make("pso"), 60, seed=0)
        assert result.num_frames == 3
        assert result.estimates.shape == (3, env.unwrapped.model.dim)
        assert result.matching_error.shape == (3,) and result.evaluations.tolist() == [60, 60, 60]
        assert env.unwrapped.frame_index == 3  # three steps were taken, no more
    finally:
        env.close()


# ------------------------------------------------------------------------------------- progress lines
@pytest.mark.parametrize("with_truth", [False, True], ids=["no-ground-truth", "ground-truth"])
def test_track_progress_shows_joint_error_only_with_ground_truth(paper_frames, caplog, with_truth):
    frames, poses = paper_frames
    sequence = DepthSequence(frames, SMALL, poses if with_truth else None, name="rec")
    env = gym.make("HandFit-v0", sequence=sequence, backend="raycast", threads=1, max_episode_steps=3)
    try:
        with caplog.at_level(logging.INFO, logger="optimizers"):
            result = hand_fit_env.track(env, optimizers.make("pso"), 60, seed=0)
    finally:
        env.close()
    assert result.num_frames == 3
    lines = [r.getMessage() for r in caplog.records if r.getMessage().startswith("[pso] frame ")]
    # the frame count shown is the TimeLimit's 3, not the recording's RECORDED_FRAMES
    assert [line.split(":")[0] for line in lines] == ["[pso] frame 1/3", "[pso] frame 3/3"]
    assert not any("nan" in line.lower() for line in lines), lines
    if with_truth:
        assert all(", joint error " in line and " deg" in line for line in lines), lines
        assert result.joint_angle_error_deg is not None and np.all(np.isfinite(result.joint_angle_error_deg))
    else:
        assert not any("joint error" in line for line in lines), lines
        assert result.joint_angle_error_deg is None


# ------------------------------------------------------------------------------- arguments it refuses
def test_track_refuses_a_method_name_and_says_to_make_it():
    env = gym.make("HandFit-v0", backend="raycast", camera=SMALL, threads=1)
    try:
        with pytest.raises(TypeError) as exc:
            hand_fit_env.track(env, "psopf", 60)
        assert "optimizers.make('psopf')" in str(exc.value)
        assert "optimizers.Optimizer" in str(exc.value)
    finally:
        env.close()


def test_track_refuses_a_negative_seed():
    env = gym.make("HandFit-v0", backend="raycast", camera=SMALL, threads=1)
    try:
        with pytest.raises(ValueError) as exc:
            hand_fit_env.track(env, optimizers.make("pso"), 60, seed=-1)
        assert "seed must be an integer >= 0" in str(exc.value) and "-1" in str(exc.value)
    finally:
        env.close()
