"""Foreign-hand sequences: depth drawn by the Shadow hand of gymnasium-robotics (docs/foreign-hand.md)."""

import importlib.util

import cv2
import numpy as np
import pytest

import hand_fit_env
from hand_fit_env import Camera
from hand_fit_env.keypoints import KEYPOINT_NAMES
from hand_fit_env.noise import SensorNoise
from hand_fit_env.sequences import foreign, load_recording

needs_package = pytest.mark.skipif(
    not foreign.is_available(),
    reason=f"the foreign hand is the Shadow hand of {foreign.PACKAGE}, not installed ({foreign.INSTALL_HINT})")

CAMERA = Camera().scaled(0.25)  # 160 x 120
PER_SEGMENT = 2  # 5 segments: 10 frames, one at each end of each segment
INDEX = {name: i for i, name in enumerate(KEYPOINT_NAMES)}


@pytest.fixture(scope="module")
def clean():
    return foreign.foreign_hand_sequence("shadow-hand", CAMERA, frames_per_segment=PER_SEGMENT)


@needs_package
def test_frames_keypoints_and_no_poses(clean):
    assert len(clean) == 5 * PER_SEGMENT
    assert clean.frames.shape == (len(clean), *CAMERA.shape) and clean.frames.dtype == np.float32
    assert clean.camera == CAMERA and clean.ground_truth is None and clean.noise is None
    assert clean.name == "shadow-hand"
    assert clean.keypoint_names == KEYPOINT_NAMES
    assert clean.keypoints.shape == (len(clean), len(KEYPOINT_NAMES), 3)
    assert np.all(np.isfinite(clean.keypoints))


@needs_package
def test_a_hand_sized_blob_and_nothing_else(clean):
    for t, frame in enumerate(clean.frames):
        hand = frame > 0
        z_m = frame[hand] / 1000.0
        area_m2 = float(np.sum(z_m**2) / (CAMERA.fx * CAMERA.fy))
        assert 0.006 < area_m2 < 0.03, (t, area_m2)  # a hand (0.015-0.02 flat), not a floor or a table
        assert 450 < frame[hand].min() and frame[hand].max() < 800, t
        points = CAMERA.backproject(*np.nonzero(hand)[::-1], frame[hand])
        assert np.all(np.ptp(points, axis=0) < 280), (t, np.ptp(points, axis=0))  # hand and wrist stub only
        assert cv2.connectedComponents(hand.astype(np.uint8))[0] - 1 <= 2, t  # one blob (a pixel may split off)


@needs_package
def test_keypoints_lie_on_the_silhouette(clean):
    for t, (frame, points) in enumerate(zip(clean.frames, clean.keypoints, strict=True)):
        hand = frame > 0
        uv = CAMERA.project(points)
        assert np.all((uv > -0.5) & (uv < np.array([CAMERA.width, CAMERA.height]) - 0.5)), t
        outside = cv2.distanceTransform((~hand).astype(np.uint8), cv2.DIST_L2, 5)
        pixel = np.round(uv).astype(int)
        assert outside[pixel[:, 1], pixel[:, 0]].max() <= 2.0, t  # every keypoint within 2 px of the hand
        depth = frame[hand]
        assert depth.min() - 30 < points[:, 2].min() and points[:, 2].max() < depth.max() + 30, t


@needs_package
def test_adult_hand_size(clean):
    open_hand = clean.keypoints[0]
    length = np.linalg.norm(open_hand[INDEX["middle_tip"]] - open_hand[INDEX["wrist"]])
    assert 170 < length < 220, length
    spread = clean.keypoints[3 * PER_SEGMENT]  # the spread-fingers key pose
    assert np.linalg.norm(spread[INDEX["middle_tip"]] - spread[INDEX["wrist"]]) == pytest.approx(length, abs=3)


@needs_package
def test_deterministic(clean):
    again = foreign.foreign_hand_sequence("shadow-hand", CAMERA, frames_per_segment=PER_SEGMENT)
    np.testing.assert_array_equal(again.frames, clean.frames)
    np.testing.assert_array_equal(again.keypoints, clean.keypoints)


@needs_package
def test_scale_scales_the_hand():
    sizes = []
    for scale in (1.0, 0.9):
        hand = foreign.ShadowHand(scale=scale)
        hand.pose(np.zeros(len(foreign.POSE_NAMES)))
        points = hand.keypoints()
        sizes.append(np.linalg.norm(points[INDEX["middle_tip"]] - points[INDEX["wrist"]]))
    assert sizes[1] == pytest.approx(0.9 * sizes[0], rel=1e-6)


@needs_package
def test_noisy_variant_is_the_same_frames_with_sensor_noise(clean):
    noisy = foreign.foreign_hand_sequence("shadow-hand-noisy", CAMERA, frames_per_segment=PER_SEGMENT)
    assert noisy.name == "shadow-hand-noisy" and noisy.noise == SensorNoise()
    np.testing.assert_array_equal(noisy.frames, clean.frames)


@needs_package
def test_environment_tracks_it_and_scores_keypoints(clean):
    pytest.importorskip("numba", reason="the [raycast] extra (numba) is part of [dev]")
    import gymnasium as gym

    import optimizers

    noisy = foreign.foreign_hand_sequence("shadow-hand-noisy", CAMERA, frames_per_segment=PER_SEGMENT)
    first_depth = []
    for sequence in (clean, noisy):
        env = gym.make("HandFit-v0", sequence=sequence, backend="raycast", threads=1)
        try:
            observation, _ = env.reset(seed=0)
            first_depth.append(observation["depth"])
            assert env.unwrapped.keypoint_names == KEYPOINT_NAMES
            result = hand_fit_env.track(env, optimizers.make("psopf-refine"), 200, seed=0, max_frames=2)
        finally:
            env.close()
        summary = result.summary()
        assert np.isfinite(summary["keypoint_error_mm_mean"]) and summary["keypoint_error_mm_mean"] < 100
    assert np.count_nonzero(first_depth[0]) > 500
    assert not np.array_equal(first_depth[0], first_depth[1])  # the env drew the noise


@needs_package
def test_recording_folder_loads_back_with_its_licenses(clean, tmp_path):
    folder = foreign.save_foreign_recording(clean, tmp_path / "shadow")
    loaded = load_recording(folder)
    np.testing.assert_array_equal(loaded.frames, np.round(clean.frames))
    assert loaded.camera == CAMERA and loaded.ground_truth is None
    assert loaded.keypoint_names == KEYPOINT_NAMES
    np.testing.assert_allclose(loaded.keypoints, clean.keypoints)
    assert "MIT License" in (folder / f"LICENSE-{foreign.PACKAGE}.txt").read_text()
    assert "Apache License" in (folder / f"LICENSE-{foreign.PACKAGE}-assets.md").read_text()
    readme = (folder / "README.md").read_text()
    assert foreign.PACKAGE in readme and foreign.package_version() in readme and "MIT" in readme


def test_a_missing_package_says_how_to_install_it(monkeypatch):
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == foreign.MODULE else real(name, *a))
    assert not foreign.is_available()
    with pytest.raises(foreign.ForeignHandUnavailable, match="pip install gymnasium-robotics"):
        foreign.foreign_hand_sequence("shadow-hand", CAMERA, frames_per_segment=PER_SEGMENT)


def test_unknown_names_are_refused():
    assert foreign.FOREIGN_SEQUENCES == ("shadow-hand", "shadow-hand-noisy", "shadow-hand+arm", "shadow-hand+arm-noisy")
    assert foreign.is_foreign_name("shadow-hand-noisy") and not foreign.is_foreign_name("paper-synthetic")
    with pytest.raises(ValueError, match="unknown foreign-hand sequence"):
        foreign.foreign_hand_sequence("mano-hand")
