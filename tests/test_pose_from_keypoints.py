"""A pose from 3-D keypoints: the truth's keypoints give back the truth's angles and fingertips; a track can
start from a dataset's first annotated frame."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from helpers import SMALL

import hand_fit_env
import optimizers
from hand_fit_env.pose_from_keypoints import fit_pose_to_keypoints, fit_sequence
from hand_fit_env.sequences import make_sequence


@pytest.mark.parametrize("name", ["paper-synthetic", "fast-motion", "wrist-turn", "crossing-fingers"])
def test_the_truth_s_keypoints_give_back_its_angles_and_fingertips(name, hand):
    truth = make_sequence(name, hand).ground_truth
    tips = [i for i, n in enumerate(hand.keypoint_names) if n.endswith("_tip")]
    for t in (len(truth) // 3, 2 * len(truth) // 3):  # each from the global search, no start
        fit = fit_pose_to_keypoints(hand, hand.keypoints(truth[t])[0], hand.keypoint_names)
        assert hand.joint_angle_error_deg(fit.pose, truth[t]) < 1.0
        assert fit.residual_mm[tips].max() < 1.0 and fit.mean_residual_mm < 0.1


def test_a_keypoint_sequence_becomes_joint_angles_frame_after_frame(hand):
    truth = make_sequence("wrist-turn", hand).ground_truth[:6]
    fits = fit_sequence(hand, hand.keypoints(truth), hand.keypoint_names)
    errors = [hand.joint_angle_error_deg(f.pose, p) for f, p in zip(fits, truth, strict=True)]
    assert len(fits) == 6 and max(errors) < 1.0


def test_a_subset_without_palm_points_still_fits(hand):
    """NYU's matched joints: tips, PIPs and two thumb joints, no palm point."""
    truth = make_sequence("paper-synthetic", hand).ground_truth[40]
    names = ("thumb_tip", "thumb_ip", "thumb_mcp", *(f"{f}_{j}" for f in ("index", "middle", "ring", "little")
                                                     for j in ("pip", "tip")))
    index = [hand.keypoint_names.index(n) for n in names]
    fit = fit_pose_to_keypoints(hand, hand.keypoints(truth)[0, index], names)
    assert fit.mean_residual_mm < 1.0


def test_bad_keypoints_are_refused(hand):
    with pytest.raises(ValueError, match="unknown keypoint names"):
        fit_pose_to_keypoints(hand, np.zeros((4, 3)), ["wrist", "a", "b", "c"])
    with pytest.raises(ValueError, match="at least 4 keypoints"):
        fit_pose_to_keypoints(hand, np.zeros((2, 3)), ["wrist", "index_tip"])
    with pytest.raises(ValueError, match="finite"):
        fit_pose_to_keypoints(hand, np.full((4, 3), np.nan), ["wrist", "index_mcp", "middle_mcp", "ring_mcp"])


def test_a_track_starts_from_the_first_annotated_frame(tmp_path, hand, caplog):
    """A recording with keypoints and no poses: start="keypoints" begins at the pose fitted to frame 0's
    keypoints (known, so no coarse search), and env.reset says how well it fitted."""
    from hand_fit_env import DepthSequence
    from hand_fit_env.sequences import save_png_folder

    sequence = make_sequence("paper-synthetic", hand)
    truth = sequence.ground_truth[:3]
    env = gym.make("HandFit-v0", sequence="paper-synthetic", backend="raycast", threads=1, camera=SMALL)
    frames = np.round(np.stack([env.unwrapped.observed_frame(t) for t in range(3)]))
    camera = env.unwrapped.camera
    env.close()
    recording = DepthSequence(frames, camera, keypoints=hand.keypoints(truth), keypoint_names=hand.keypoint_names)
    folder = save_png_folder(recording, tmp_path / "rec")
    env = gym.make("HandFit-v0", sequence=str(folder), backend="raycast", threads=1)
    try:
        _, info = env.reset(seed=0, options={"initial_pose_from": "keypoints"})
        assert info["initial_pose_source"] == "keypoints" and info["keypoint_fit_residual_mm"] < 0.1
        assert hand.joint_angle_error_deg(info["initial_pose"], truth[0]) < 1.0
        with caplog.at_level("INFO", logger="hand_fit_env"):
            result = hand_fit_env.track(env, optimizers.make("psopf"), 60, seed=0, max_frames=2, start="keypoints")
        assert result.evaluations[0] <= 60  # a known start: no coarse first-frame search
        assert "starts from the pose fitted to its keypoints: mean residual 0.00 mm" in caplog.text
        with pytest.raises(ValueError, match="initial_pose_from"):
            env.reset(options={"initial_pose_from": "centroid"})
    finally:
        env.close()


@pytest.mark.slow
def test_fitting_the_shape_too_recovers_a_shape_mismatch_member(hand):
    """Member 2 of the shape population, 5 frames: the pose alone leaves fingertips 4.4 mm off; with the shape
    fitted they and the shape come back (scripts/keypoint_fit.py: members 0-7)."""
    from hand_fit_env.pose_from_keypoints import fit_shape_and_poses
    from hand_fit_env.sequences import population_shape

    truth = make_sequence("paper-synthetic", hand).ground_truth[[10, 45, 80, 115, 140]]
    member = population_shape(2)
    keypoints = hand.with_shape(member).keypoints(truth)
    tips = [i for i, n in enumerate(hand.keypoint_names) if n.endswith("_tip")]
    alone = fit_sequence(hand, keypoints, hand.keypoint_names)
    assert max(f.residual_mm[tips].max() for f in alone) > 3.0
    fitted = fit_shape_and_poses(hand, keypoints, hand.keypoint_names)
    assert max(f.residual_mm[tips].max() for f in fitted.fits) < 3.0
    # every segment length but the distal ones, whose length trades with the width in the tip's position
    lengths = [i for i in range(15) if i % 3 != 2]
    np.testing.assert_allclose(fitted.shape.to_vector()[lengths], member.to_vector()[lengths], atol=0.01)
