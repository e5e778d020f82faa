import numpy as np
import pytest

from hand_fit_env import Camera, DepthSequence, SyntheticSequence, make_sequence
from hand_fit_env.sequences import interpolate_key_poses, paper_key_poses


def test_interpolation_segments_end_on_their_key_poses():
    keys = np.array([[0.0, 0.0], [10.0, -5.0], [10.0, 20.0]])
    poses = interpolate_key_poses(keys, [3, 6])
    assert poses.shape == (9, 2)
    np.testing.assert_allclose(poses[:3], [[0, 0], [5, -2.5], [10, -5]])
    np.testing.assert_allclose(poses[3], keys[1])
    np.testing.assert_allclose(poses[-1], keys[2])
    np.testing.assert_allclose(np.diff(poses[3:, 1]), 5.0)


def test_interpolation_rejects_bad_input():
    with pytest.raises(ValueError, match="at least 2 key poses"):
        interpolate_key_poses(np.zeros((1, 26)), 50)
    with pytest.raises(ValueError, match="segment lengths"):
        interpolate_key_poses(np.zeros((3, 26)), [50])
    with pytest.raises(ValueError, match=">= 2 frames"):
        interpolate_key_poses(np.zeros((3, 26)), 1)
    with pytest.raises(ValueError, match="NaN"):
        interpolate_key_poses(np.full((3, 26), np.nan), 5)


def test_paper_sequence_protocol(hand):
    seq = make_sequence("paper-synthetic", hand)
    assert seq.name == "paper-synthetic" and len(seq) == 150
    gt = seq.ground_truth
    keys = paper_key_poses(hand)
    np.testing.assert_array_equal(gt[[0, 49, 99, 149]], keys)
    assert np.all((gt >= hand.lower) & (gt <= hand.upper))
    spread = np.ptp(keys, axis=0)
    flexion = [hand.index(n) for n in hand.dof_names if n.endswith("_flex")]
    abduction = [hand.index(n) for n in hand.dof_names if n.endswith("_abd")]
    rotation = [hand.index(n) for n in ("global_rx", "global_ry", "global_rz")]
    assert spread[flexion].max() >= 60 and spread[abduction].max() >= 15 and spread[rotation].max() >= 20
    # deterministic
    np.testing.assert_array_equal(make_sequence("paper-synthetic", hand).ground_truth, gt)


def test_unknown_sequence_name(hand):
    with pytest.raises(ValueError, match="unknown sequence 'nyu'.*paper-synthetic"):
        make_sequence("nyu", hand)


def test_synthetic_render_gives_an_in_memory_sequence(hand, renderer):
    seq = SyntheticSequence.from_key_poses(paper_key_poses(hand)[:2], 3, name="tiny")
    frames = seq.render(renderer)
    assert isinstance(frames, DepthSequence) and len(frames) == 3
    assert frames.frames.shape == (3, 120, 160)
    np.testing.assert_array_equal(frames.ground_truth, seq.ground_truth)
    assert (frames.frames[0] > 0).sum() > 100


def test_depth_sequence_validation():
    cam = Camera(width=4, height=3, cx=1.5, cy=1.0)
    DepthSequence(np.zeros((2, 3, 4), np.uint16), cam)
    with pytest.raises(ValueError, match=r"\(T, H, W\)"):
        DepthSequence(np.zeros((3, 4)), cam)
    with pytest.raises(ValueError, match="camera"):
        DepthSequence(np.zeros((2, 4, 3)), cam)
    with pytest.raises(ValueError, match=">= 0"):
        DepthSequence(-np.ones((2, 3, 4)), cam)
    with pytest.raises(ValueError, match="ground_truth"):
        DepthSequence(np.zeros((2, 3, 4)), cam, ground_truth=np.zeros((3, 26)))
    with pytest.raises(TypeError, match="dtype"):
        DepthSequence(np.zeros((2, 3, 4), dtype=bool), cam)
