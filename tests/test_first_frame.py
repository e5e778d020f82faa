"""A recording's first frame: no pose is known, so track() searches a coarse grid first and that frame longer."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from helpers import SMALL

import hand_fit_env
import optimizers
from hand_fit_env import HandModel
from hand_fit_env.render import EGLDepthRenderer
from hand_fit_env.sequences import DepthSequence
from hand_fit_env.tracking import FIRST_FRAME_ROUNDS, coarse_grids


@pytest.fixture(scope="module")
def rolled_recording():
    """Three frames of the open hand turned 60 degrees about the camera's axis, without ground truth."""
    hand = HandModel()
    pose = hand.rest_pose.copy()
    pose[hand.index("global_rz")] = 60.0
    with EGLDepthRenderer(hand, SMALL) as renderer:
        frames = renderer.render(np.stack([pose] * 3))
    return DepthSequence(frames, SMALL, None, "rolled"), pose


def test_the_grids_cover_places_then_rolls_tilts_and_flexion(hand):
    place, turn = coarse_grids(optimizers.SearchSpace.of(hand), hand.rest_pose)
    assert place.shape == (7 * 7 * 2, hand.dim) and turn.shape == (13 * 3 * 3 * 2, hand.dim)
    assert set(np.unique(place[:, hand.index("global_tx")] - hand.rest_pose[hand.index("global_tx")])) == \
        set(range(-30, 31, 10))
    assert set(np.unique(turn[:, hand.index("global_rz")])) == set(range(-90, 91, 15))
    assert set(np.unique(turn[:, hand.index("index_pip_flex")])) == {0.0, 40.0}
    for grid in (place, turn):
        assert np.all(grid >= hand.lower) and np.all(grid <= hand.upper)


def test_a_recording_starts_from_the_grids_best_and_spends_more_on_frame_0(rolled_recording):
    sequence, truth = rolled_recording
    env = gym.make("HandFit-v0", sequence=sequence, backend="raycast", threads=1)
    try:
        _, info = env.reset(seed=0)
        assert info["initial_pose_source"] == "centroid"
        result = hand_fit_env.track(env, optimizers.make("pso"), 300, seed=0)
    finally:
        env.close()
    hand = HandModel()
    place, turn = coarse_grids(optimizers.SearchSpace.of(hand), hand.rest_pose)
    spent = min(len(place), 149) + 1 + min(len(turn), 149) + 1 + FIRST_FRAME_ROUNDS  # + the rounds scored again
    assert result.evaluations.tolist() == [FIRST_FRAME_ROUNDS * 300 + spent, 300, 300]
    roll = result.estimates[0, hand.index("global_rz")]
    assert abs(roll - 60.0) < 10.0, roll  # the rest pose at the centroid has roll 0: 60 degrees off


def test_sequences_with_a_known_start_keep_the_plain_budget():
    env = gym.make("HandFit-v0", camera=SMALL, backend="raycast", threads=1)
    try:
        _, info = env.reset(seed=0)
        assert info["initial_pose_source"] == "ground_truth"
        result = hand_fit_env.track(env, optimizers.make("pso"), 120, seed=0, max_frames=2)
        assert result.evaluations.tolist() == [120, 120]
        _, info = env.reset(seed=0, options={"initial_pose": env.unwrapped.model.rest_pose})
        assert info["initial_pose_source"] == "option"
    finally:
        env.close()
