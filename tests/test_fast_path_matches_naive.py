"""The fast path (tiles, region of interest, batch) gives the simple path's errors."""

import gymnasium as gym
import numpy as np
import pytest
from helpers import SMALL

from hand_fit_env.benchmarks.naive import NaiveEvaluator


def mixed_batch(hand, truth, rng):
    """Near and far hypotheses, some partly or wholly outside the region of interest."""
    poses = [truth]
    for shift in ([0, 0, 0], [15, 0, 0], [0, 0, 200], [0, 0, -150], [90, 0, 0], [0, 70, 0], [400, 0, 0]):
        pose = truth.copy()
        pose[:3] += shift
        poses.append(pose)
    poses += list(truth + rng.normal(0, 3, (9, hand.model.dim)))
    return np.clip(np.array(poses), hand.model.lower, hand.model.upper)


@pytest.mark.parametrize("frame", [0, 100])
def test_evaluate_equals_the_naive_renderer_loop(frame, rng):
    env = gym.make("HandFit-v0", camera=SMALL)  # the model's own tessellation, like the naive loop
    env.reset(seed=0)
    hand = env.unwrapped
    for _ in range(frame):
        hand.step(hand.sequence.ground_truth[hand.frame_index])
    poses = mixed_batch(hand, hand.sequence.ground_truth[frame], rng)
    before = hand.full_frame_renders
    fast = hand.evaluate_terms(poses)
    assert hand.full_frame_renders - before >= 3  # the batch really leaves the region
    with NaiveEvaluator(hand.model, hand.camera, weights=hand.weights) as naive:
        slow = naive.terms(hand.observed_frame(hand.frame_index), poses, hand.previous_estimate)
    env.close()
    # stated tolerance: rasteriser rounding only (same pixels, depth within 0.01 mm)
    np.testing.assert_allclose(fast.Es, slow.Es, rtol=0, atol=1e-3)
    np.testing.assert_allclose(fast.Ed, slow.Ed, rtol=0, atol=0.01)
    np.testing.assert_allclose(fast.E, slow.E, rtol=0, atol=0.01)
    np.testing.assert_array_equal(fast.Em, slow.Em)
    assert slow.E.min() < 0.01 and slow.E.max() > 10  # the batch spans good and hopeless hypotheses
