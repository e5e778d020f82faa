"""Keypoints in mm in the camera frame: the model's, a recording's, the errors the env, track(), errors.csv and the
bench report give; the shape-mismatch sequences that make them matter."""

from __future__ import annotations

import csv
import json

import gymnasium as gym
import numpy as np
import pytest
from helpers import SMALL

import hand_fit_env
import optimizers
from hand_fit_env import HandModel
from hand_fit_env.cli import main
from hand_fit_env.keypoints import KEYPOINT_NAMES, TIP_NAMES
from hand_fit_env.results import TrackResult
from hand_fit_env.sequences import (
    SHAPE_SUITE,
    DepthSequence,
    SequenceFileError,
    load_recording,
    make_sequence,
    population_shape,
    save_npz,
    save_png_folder,
)
from hand_fit_env.shape import SCALE_BOUNDS


# ----------------------------------------------------------------------------------------- the model's
def test_names_and_the_rest_pose_geometry(hand):
    assert hand.keypoint_names == KEYPOINT_NAMES and len(KEYPOINT_NAMES) == 21
    assert KEYPOINT_NAMES[0] == "wrist" and set(TIP_NAMES) <= set(KEYPOINT_NAMES)
    points = hand.keypoints(hand.rest_pose)
    assert points.shape == (1, 21, 3)
    p = dict(zip(KEYPOINT_NAMES, points[0], strict=True))
    # the bundled hand at rest: palm centre at z = 600 mm, fingers along -y; index: MCP 45 mm above the palm
    # centre, phalanges 40, 24 and 11.2 mm, tip radius 7.8 mm
    np.testing.assert_allclose(p["index_mcp"], [29.0, -45.0, 600.0], atol=1e-9)
    np.testing.assert_allclose(p["index_pip"], [29.0, -85.0, 600.0], atol=1e-9)
    np.testing.assert_allclose(p["index_tip"], [29.0, -45.0 - 40.0 - 24.0 - 11.2 - 7.8, 600.0], atol=1e-9)
    np.testing.assert_allclose(p["wrist"], [0.0, 47.0, 600.0], atol=1e-9)
    assert 180.0 < p["wrist"][1] - p["middle_tip"][1] < 195.0  # hand length about 185 mm


def test_keypoints_follow_the_pose(hand):
    moved = hand.rest_pose.copy()
    moved[hand.index("global_tx")] += 10.0
    np.testing.assert_allclose(hand.keypoints(moved)[0] - hand.keypoints(hand.rest_pose)[0], [[10.0, 0, 0]] * 21,
                               atol=1e-9)
    curled = hand.rest_pose.copy()
    curled[hand.index("index_pip_flex")] = 90.0
    a, b = hand.keypoints(np.stack([hand.rest_pose, curled]))
    changed = [n for n, x, y in zip(KEYPOINT_NAMES, a, b, strict=True) if not np.allclose(x, y)]
    assert changed == ["index_dip", "index_tip"]
    distal = b[KEYPOINT_NAMES.index("index_tip")] - b[KEYPOINT_NAMES.index("index_pip")]
    # 90 degrees of PIP flexion turn the middle and distal phalanges towards the palm, which faces the camera (-z)
    assert distal[2] < -30.0 and abs(distal[1]) < 10.0


# ------------------------------------------------------------------------------ the shape population
def test_the_population_is_seeded_and_within_its_documented_ranges():
    members = [population_shape(k) for k in range(5)]
    assert all(population_shape(k) == members[k] for k in range(5))
    assert len({m for m in members}) == 5
    for m in members:
        assert np.all(np.abs(m.lengths - 1.0) <= 0.15 + 1e-12) and np.all(np.abs(m.widths - 1.0) <= 0.15)
        assert all(abs(v - 1.0) <= 0.1 for v in (m.palm_length, m.palm_width, m.palm_thickness))
        assert np.all(np.abs(m.thumb_base_mm) <= 5.0) and SCALE_BOUNDS[0] <= m.lengths.min()
    assert len(SHAPE_SUITE) == 10 and all("@shape" in name for name in SHAPE_SUITE)


def test_a_mismatch_sequence_is_drawn_by_its_own_hand(hand):
    name = "paper-synthetic@shape0"
    sequence = make_sequence(name, hand)
    assert sequence.shape == population_shape(0) and sequence.name == name
    plain = gym.make("HandFit-v0", camera=SMALL)
    other = gym.make("HandFit-v0", sequence=name, camera=SMALL)
    try:
        truth = other.unwrapped.sequence.ground_truth[0]
        obs_plain, obs_other = plain.reset(seed=0)[0]["depth"], other.reset(seed=0)[0]["depth"]
        assert not np.array_equal(obs_plain, obs_other)
        assert plain.unwrapped.evaluate(truth[None])[0] == 0.0
        assert other.unwrapped.evaluate(truth[None])[0] > 0.5  # the tracker's hand cannot reach E = 0
        # the truth's keypoints are the other hand's: the true pose on the tracker's hand is millimetres off
        errors = other.unwrapped.keypoint_errors_mm(truth, 0)
        assert errors.shape == (21,) and 1.0 < errors.mean() < 30.0
        assert plain.unwrapped.keypoint_errors_mm(truth, 0).max() == 0.0
    finally:
        plain.close()
        other.close()


def test_noisy_mismatch_names_parse_and_odd_ones_do_not(hand, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    noisy = make_sequence("wrist-turn@shape2-noisy", hand)
    assert noisy.noise is not None and noisy.shape == population_shape(2)
    for bad in ("wrist-turn@shape", "wrist-turn@shape02", "wrist-turn@shape-1", "nope@shape1"):
        with pytest.raises(ValueError, match="unknown sequence"):
            make_sequence(bad, hand)


# ------------------------------------------------------------------------ the errors, frame by frame
def test_step_track_and_the_result_give_keypoint_errors():
    env = gym.make("HandFit-v0", sequence="fast-motion@shape1", camera=SMALL, backend="raycast", threads=1)
    try:
        result = hand_fit_env.track(env, optimizers.make("pso"), 60, seed=0, max_frames=3)
        base = env.unwrapped
        assert base.keypoint_names == KEYPOINT_NAMES
        expected = np.stack([base.keypoint_errors_mm(result.estimates[t], t) for t in range(3)])
    finally:
        env.close()
    assert result.keypoint_names == list(KEYPOINT_NAMES)
    np.testing.assert_array_equal(result.keypoint_errors_mm, expected)
    np.testing.assert_array_equal(result.keypoint_error_mm, expected.mean(axis=1))
    summary = result.summary()
    assert summary["keypoint_error_mm_mean"] == pytest.approx(expected.mean())
    assert summary["keypoint_error_mm_max"] == pytest.approx(expected.max())
    tips = [KEYPOINT_NAMES.index(t) for t in TIP_NAMES]
    assert summary["tip_error_mm_mean"] == pytest.approx(expected[:, tips].mean())
    assert summary["index_tip_error_mm_mean"] == pytest.approx(expected[:, KEYPOINT_NAMES.index("index_tip")].mean())


def test_the_fraction_of_frames_within_x_mm_by_hand():
    errors = np.array([[1.0, 3.0], [2.0, 12.0], [30.0, 5.0], [4.0, 4.0]])  # worst per frame: 3, 12, 30, 4
    result = TrackResult("m", "s", 0, 1, ["x"], np.zeros((4, 1)), np.zeros(4), None, np.ones(4, dtype=np.int64),
                         None, keypoint_errors_mm=errors, keypoint_names=["wrist", "index_tip"])
    np.testing.assert_array_equal(result.fraction_within_mm(np.array([0.0, 3.0, 4.0, 11.9, 12.0, 30.0, 80.0])),
                                  [0.0, 0.25, 0.5, 0.5, 0.75, 1.0, 1.0])
    assert result.fraction_within_mm().shape == (81,)


def test_results_with_keypoints_round_trip_and_without_keep_their_bytes(tmp_path):
    errors = np.array([[1.0, 2.0], [3.0, 4.0]])
    kwargs = dict(method="m", sequence="s", seed=0, evaluations_per_frame=1, dof_names=["x"],
                  estimates=np.zeros((2, 1)), matching_error=np.zeros(2), joint_angle_error_deg=None,
                  evaluations=np.ones(2, dtype=np.int64), wall_time_s=None)
    with_points = TrackResult(**kwargs, keypoint_errors_mm=errors, keypoint_names=["wrist", "thumb_tip"])
    for suffix in (".npz", ".json"):
        loaded = TrackResult.load(with_points.save(tmp_path / f"r{suffix}"))
        np.testing.assert_array_equal(loaded.keypoint_errors_mm, errors)
        assert loaded.keypoint_names == ["wrist", "thumb_tip"]
    without = TrackResult(**kwargs)
    assert "keypoint" not in without.npz_bytes().decode("latin-1")  # files of sequences without keypoints as before
    assert TrackResult.load(without.save(tmp_path / "w.npz")).keypoint_errors_mm is None


# ------------------------------------------------------------------------------------- recordings
@pytest.fixture
def recording_with_keypoints(hand):
    from hand_fit_env.render import EGLDepthRenderer
    from hand_fit_env.sequences import SyntheticSequence

    poses = SyntheticSequence.paper(hand).ground_truth[:3]
    with EGLDepthRenderer(hand, SMALL) as renderer:
        sequence = SyntheticSequence(poses).render(renderer)
    names = ["wrist", "index_tip", "thumb_tip"]
    picked = [KEYPOINT_NAMES.index(n) for n in names]
    return DepthSequence(np.round(sequence.frames), SMALL, poses, "rec", keypoints=sequence.keypoints[:, picked],
                         keypoint_names=names)


def test_recordings_carry_keypoints_through_their_files(recording_with_keypoints, tmp_path):
    seq = recording_with_keypoints
    folder = save_png_folder(seq, tmp_path / "png")
    assert json.loads((folder / "keypoints.json").read_text()) == {"names": ["wrist", "index_tip", "thumb_tip"]}
    (tmp_path / "npz").mkdir()
    npz = save_npz(seq, tmp_path / "npz" / "rec.npz")
    for loaded in (load_recording(folder), load_recording(npz)):
        np.testing.assert_array_equal(loaded.keypoints, seq.keypoints)
        assert loaded.keypoint_names == ("wrist", "index_tip", "thumb_tip")
    # a second .npz in the same folder, without keypoints, is its own recording
    plain = DepthSequence(seq.frames, seq.camera, None, "plain")
    assert load_recording(save_npz(plain, tmp_path / "npz" / "plain.npz")).keypoints is None
    assert load_recording(npz).keypoint_names == ("wrist", "index_tip", "thumb_tip")


def test_bad_keypoint_files_name_the_file(recording_with_keypoints, tmp_path):
    folder = save_png_folder(recording_with_keypoints, tmp_path / "png")
    (folder / "keypoints.json").write_text(json.dumps({"names": ["wrist", "index_tip", "elbow"]}))
    with pytest.raises(SequenceFileError, match=r"keypoints.json: unknown keypoint names \['elbow'\]"):
        load_recording(folder)
    (folder / "keypoints.json").unlink()
    with pytest.raises(SequenceFileError, match="keypoints need their names"):
        load_recording(folder)
    np.save(folder / "keypoints.npy", np.zeros((2, 3, 3)))
    (folder / "keypoints.json").write_text(json.dumps({"names": ["wrist", "index_tip", "thumb_tip"]}))
    with pytest.raises(SequenceFileError, match=r"must be \(T, K, 3\) mm with T = 3 frames"):
        load_recording(folder)
    (folder / "keypoints.json").write_text(json.dumps({"names": "wrist"}))
    with pytest.raises(SequenceFileError, match="keypoint names must be a list of strings"):
        load_recording(folder)


def test_track_writes_the_keypoint_error_column_for_a_recording(recording_with_keypoints, tmp_path):
    folder = save_png_folder(recording_with_keypoints, tmp_path / "png")
    out = tmp_path / "run"
    assert main(["track", "--sequence", str(folder), "--method", "pso", "--evaluations-per-frame", "60",
                 "--backend", "raycast", "--threads", "1", "--no-video", "--quiet", "--out", str(out)]) == 0
    with open(out / "errors.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == 3 and all(float(r["keypoint_error_mm"]) >= 0.0 for r in rows)
    result = TrackResult.load(out / "estimates.npz")
    assert result.keypoint_names == ["wrist", "index_tip", "thumb_tip"]
    np.testing.assert_allclose([float(r["keypoint_error_mm"]) for r in rows], result.keypoint_error_mm, atol=1e-4)


def test_a_model_without_the_bundled_names_has_no_keypoints(tmp_path, hand):
    xml = hand.path.read_text().replace('name="palm"', 'name="hand"')
    path = tmp_path / "renamed.xml"
    path.write_text(xml)
    with pytest.raises(ValueError, match="keypoints need the bundled hand's names"):
        HandModel(path).keypoints(hand.rest_pose)
    env = gym.make("HandFit-v0", model_path=str(path), camera=SMALL)
    try:
        assert env.unwrapped.keypoint_names == ()
    finally:
        env.close()
