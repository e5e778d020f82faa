"""End-to-end tracking on rendered frames: a small, fast version of the paper's Table 1 run."""

import gymnasium as gym
import numpy as np
import pytest

import hand_fit_env  # noqa: F401
import optimizers
from hand_fit_env import Camera, SyntheticSequence
from hand_fit_env.sequences import paper_key_poses


def fast_grasp(hand_model):
    # open hand -> grasp in 10 frames: fingers flex by up to 6.7 degrees per frame
    return SyntheticSequence.from_key_poses(paper_key_poses(hand_model)[:2], 10, name="fast-grasp")


@pytest.mark.slow
def test_psopf_tracks_better_than_pf_when_fingers_move_fast(hand):
    results = {}
    for method in ("pf", "psopf"):
        env = gym.make("HandFit-v0", sequence=fast_grasp(hand), camera=Camera().scaled(0.25), tessellation=(12, 6))
        try:
            results[method] = hand_fit_env.track(env, optimizers.make(method), evaluations_per_frame=600, seed=0)
        finally:
            env.close()
    pf, psopf = (results[m].summary()["joint_angle_error_deg_mean"] for m in ("pf", "psopf"))
    assert psopf < 0.7 * pf, (psopf, pf)
    assert results["psopf"].summary()["matching_error_mean"] < results["pf"].summary()["matching_error_mean"]
    np.testing.assert_array_equal(results["psopf"].evaluations, 600)
