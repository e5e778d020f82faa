"""eval_workers=N: one batch scored across processes gives the single-process errors."""

import multiprocessing
import pickle

import gymnasium as gym
import numpy as np
import pytest
from helpers import SMALL

pytestmark = pytest.mark.slow


def batch(hand, truth, rng):
    shifted = truth.copy()
    shifted[0] += 120.0  # partly outside the region of interest: a full-frame fallback
    return np.clip(np.vstack([truth, truth + rng.normal(0, 3, (20, 26)), shifted]), hand.model.lower,
                   hand.model.upper)


def test_two_workers_give_the_single_process_errors(rng):
    terms, fallbacks = {}, {}
    for workers in (1, 2):
        env = gym.make("HandFit-v0", camera=SMALL, tessellation=(12, 6), eval_workers=workers)
        _, info = env.reset(seed=0)
        hand = env.unwrapped
        poses = batch(hand, info["initial_pose"], np.random.default_rng(3))
        first = hand.evaluate_terms(poses)
        fallbacks[workers] = hand.full_frame_renders
        env.step(poses[1])  # the next frame reaches the workers too
        terms[workers] = (first, hand.evaluate_terms(poses))
        assert hand.evaluations == {"frame": len(poses), "total": 2 * len(poses)}
        env.close()
    for a, b in zip(terms[1], terms[2], strict=True):
        np.testing.assert_array_equal(a.Es, b.Es)  # same pixels
        np.testing.assert_allclose(a.Ed, b.Ed, rtol=0, atol=0.01)  # tile rounding only
        np.testing.assert_array_equal(a.Em, b.Em)
    assert fallbacks[1] == fallbacks[2] >= 1


def test_workers_stop_on_close_and_bad_values_are_refused():
    before = set(multiprocessing.active_children())
    env = gym.make("HandFit-v0", camera=SMALL, eval_workers=2)
    env.reset(seed=0)
    processes = set(multiprocessing.active_children()) - before  # eval_workers=2: this process and one more
    assert len(processes) == 1 and all(p.is_alive() for p in processes)
    clone = pickle.loads(pickle.dumps(env))  # a pickled env makes its own workers on first use
    assert set(multiprocessing.active_children()) - before == processes
    clone.reset(seed=0)
    assert len(set(multiprocessing.active_children()) - before) == 2
    env.close()
    assert not any(p.is_alive() for p in processes)
    clone.close()
    assert not set(multiprocessing.active_children()) - before
    for bad in (0, 1.5, True):
        with pytest.raises(ValueError, match="eval_workers"):
            gym.make("HandFit-v0", camera=SMALL, eval_workers=bad)
