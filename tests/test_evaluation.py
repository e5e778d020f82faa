import numpy as np
import pytest

from hand_fit_env import FrameEvaluator
from hand_fit_env.objective import ObjectiveWeights, matching_error
from hand_fit_env.sequences import SyntheticSequence


@pytest.fixture(scope="module")
def frame_pose(hand):
    return SyntheticSequence.paper(hand).ground_truth[60]


def mixed_batch(hand, truth, rng):
    """Near hypotheses, far ones, ones partly or wholly outside the region, one behind the camera."""
    near = truth + rng.normal(0, 2, (6, hand.dim))
    far = truth + rng.normal(0, 25, (6, hand.dim))
    shifted = np.repeat(truth[None], 5, axis=0)
    shifted[:, 0] += [40.0, -45.0, 60.0, 150.0, 280.0]  # mm sideways: partly, then wholly outside the ROI
    shifted[:, 1] += [0.0, 30.0, -50.0, 0.0, 0.0]
    close = truth.copy()
    close[2] = 260.0  # very near the camera: fills much of the image
    batch = np.concatenate([near, far, shifted, close[None]])
    return np.clip(batch, hand.lower, hand.upper)


@pytest.mark.parametrize("rim, strip", [(0, False), (3, False), (0, True)])
def test_region_errors_equal_full_frame_errors(hand, renderer, frame_pose, rng, rim, strip):
    weights = ObjectiveWeights(dropout_rim_px=rim)
    full = FrameEvaluator(renderer, weights, roi_margin_px=None)
    roi = FrameEvaluator(renderer, weights, roi_margin_px=4)
    observed = full.draw_observation(frame_pose)
    observed[(rng.random(observed.shape) < 0.3) & (observed > 0)] = 0.0  # holes, some of them unknown
    one_sided = None
    if strip:  # the lower rows of the hand count only where drawn, as the forearm cut's strip
        rows = np.flatnonzero((observed > 0).any(axis=1))
        one_sided = (observed > 0) & (np.arange(observed.shape[0])[:, None] > np.percentile(rows, 75))
    previous = frame_pose + 1.0
    full.set_frame(observed, previous, one_sided)
    roi.set_frame(observed, previous, one_sided)
    assert roi.region is not None and roi.region.width < renderer.camera.width
    batch = mixed_batch(hand, frame_pose, rng)
    a, b = full.terms(batch), roi.terms(batch)
    assert roi.full_frame_renders >= 6  # the shifted and far ones were re-rendered at full frame
    np.testing.assert_array_equal(a.Es, b.Es)  # silhouettes are identical
    np.testing.assert_allclose(a.Ed, b.Ed, atol=0.01)  # depth differs by rasteriser rounding only
    np.testing.assert_allclose(a.E, b.E, atol=0.01)
    np.testing.assert_array_equal(a.Em, b.Em)


def test_ground_truth_scores_zero_through_the_region_path(renderer, frame_pose):
    ev = FrameEvaluator(renderer, roi_margin_px=16)
    observed = ev.draw_observation(frame_pose)
    ev.set_frame(observed, frame_pose)
    terms = ev.terms(frame_pose[None])
    assert terms.Ed[0] == 0.0 and terms.Es[0] == 0.0 and terms.E[0] == 0.0
    batch = ev.terms(np.repeat(frame_pose[None], 40, axis=0))  # the same pose in 40 different tiles
    assert np.all(batch.Es == 0.0) and batch.Ed.max() < 0.01


def test_margin_is_validated(renderer):
    for bad in (0, -3, 2.5):
        with pytest.raises(ValueError, match="roi_margin_px"):
            FrameEvaluator(renderer, roi_margin_px=bad)


def test_scoring_before_a_frame_is_set(renderer, hand):
    with pytest.raises(RuntimeError, match="set_frame"):
        FrameEvaluator(renderer).terms(hand.rest_pose[None])


def test_chunked_scoring_matches_one_batch(hand, renderer, frame_pose, rng):
    whole = FrameEvaluator(renderer, chunk_size=1000)
    chunked = FrameEvaluator(renderer, chunk_size=7)
    observed = whole.draw_observation(frame_pose)
    for ev in (whole, chunked):
        ev.set_frame(observed, frame_pose)
    batch = mixed_batch(hand, frame_pose, rng)
    a, b = whole.terms(batch), chunked.terms(batch)
    np.testing.assert_array_equal(a.Es, b.Es)
    np.testing.assert_allclose(a.E, b.E, atol=0.01)
    np.testing.assert_array_equal(a.E[:7], b.E[:7])  # the first chunk lands in the same tiles
    assert chunked.terms(batch[:0]).E.shape == (0,)
    with pytest.raises(ValueError, match="chunk_size"):
        FrameEvaluator(renderer, chunk_size=0)


def test_the_dropout_rim_leaves_the_rim_out_of_the_frame_errors(hand, renderer, frame_pose, rng):
    weights = ObjectiveWeights(dropout_rim_px=2)
    ev = FrameEvaluator(renderer, weights, roi_margin_px=None)
    observed = ev.draw_observation(frame_pose)
    observed[(rng.random(observed.shape) < 0.5) & (observed > 0)] = 0.0
    ev.set_frame(observed, None)
    batch = mixed_batch(hand, frame_pose, rng)
    expected = matching_error(observed, renderer.render(batch), batch, None, weights)
    np.testing.assert_allclose(ev.terms(batch).E, expected.E, rtol=1e-12)
    paper = matching_error(observed, renderer.render(batch), batch)
    near = slice(0, 6)  # the near hypotheses cover many of the lost pixels, which cost T_d each in the paper's E
    assert np.all(expected.E[near] < paper.E[near] - 5.0)
