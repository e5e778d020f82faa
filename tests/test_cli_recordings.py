"""Recordings through the hand-fit command: what --sequence names and how run.json keeps it (an absolute
path, so that show works from any folder), and the recording options --max-depth-mm, --mask and
--depth-scale.

Every run is on the ray caster at 160 x 120 with one thread and 60 evaluations per frame. Loading and
saving recordings as a library is in test_recorded.py.
"""

from __future__ import annotations

import csv
import os
from pathlib import Path

import cv2
import numpy as np
import pytest

pytest.importorskip("numba", reason="the [raycast] extra (numba) is part of [dev]")

from helpers import FAST, RECORDED_FRAMES, SMALL, exit_code, run_settings  # noqa: E402

from hand_fit_env import DepthSequence  # noqa: E402
from hand_fit_env.cli import main  # noqa: E402
from hand_fit_env.sequences import save_npz, save_nyu_folder  # noqa: E402


@pytest.fixture
def recording(paper_frames, tmp_path) -> Path:
    """A .npz recording (depth, intrinsics, poses) in tmp_path/data/rec.npz."""
    frames, poses = paper_frames
    (tmp_path / "data").mkdir()
    return save_npz(DepthSequence(frames, SMALL, poses, name="rec"), tmp_path / "data" / "rec.npz")


def hand_mask(frames: np.ndarray) -> np.ndarray:
    """(H, W) bool: everything allowed except the left half of the hand's columns in frame 0."""
    columns = np.flatnonzero((frames[0] > 0).any(axis=0))
    mask = np.ones(frames.shape[1:], dtype=bool)
    mask[:, : (columns[0] + columns[-1]) // 2] = False
    return mask


def observed_pixels(run: Path) -> list[int]:
    with open(run / "errors.csv", newline="") as handle:
        return [int(row["observed_pixels"]) for row in csv.DictReader(handle)]


def same_image(a: Path, b: Path) -> bool:
    first, second = cv2.imread(str(a)), cv2.imread(str(b))
    assert first is not None and second is not None, (a, b)
    return first.shape == second.shape and bool(np.array_equal(first, second))


# ------------------------------------------------------------------- what --sequence names, kept in run.json
def test_a_recording_is_stored_by_absolute_path_and_shows_from_another_folder(recording, tmp_path, monkeypatch):
    monkeypatch.chdir(recording.parent)
    run = tmp_path / "run"
    assert main(["track", *FAST, "--sequence", recording.name, "--frames", "2", "--max-depth-mm", "1500",
                 "--no-video", "--quiet", "--out", str(run)]) == 0
    settings = run_settings(run)
    assert os.path.isabs(settings["sequence"]) and settings["sequence"] == str(recording.resolve())
    assert settings["scale"] is None  # the recording's own camera, not --scale's 0.5
    assert settings["max_depth_mm"] == 1500.0
    assert settings["mask"] is None and settings["depth_scale"] is None

    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    assert main(["show", str(run), "--out", "pictures", "--no-video"]) == 0
    assert same_image(elsewhere / "pictures" / "strip.png", run / "strip.png")


def test_an_nyu_recording_is_stored_by_absolute_path(paper_frames, tmp_path, monkeypatch, capsys):
    frames, poses = paper_frames
    save_nyu_folder(DepthSequence(frames[:2], SMALL, poses[:2], name="nyu"), tmp_path / "data" / "nyu")
    monkeypatch.chdir(tmp_path / "data")
    run = tmp_path / "run"
    assert main(["track", *FAST, "--sequence", "nyu:nyu", "--no-video", "--quiet", "--out", str(run)]) == 0
    assert run_settings(run)["sequence"] == f"nyu:{(tmp_path / 'data' / 'nyu').resolve()}"
    monkeypatch.chdir(tmp_path)
    assert main(["show", str(run), "--out", "pictures", "--no-video"]) == 0


def test_a_suite_name_stays_a_name_beside_a_folder_of_that_name(tmp_path, monkeypatch):
    (tmp_path / "paper-synthetic").mkdir()
    monkeypatch.chdir(tmp_path)
    run = tmp_path / "run"
    assert main(["track", *FAST, "--scale", "0.25", "--frames", "1", "--no-video", "--quiet", "--out", str(run)]) == 0
    assert run_settings(run)["sequence"] == "paper-synthetic"


# ------------------------------------------------------------------------------------------ --max-depth-mm
def test_max_depth_mm_applies_to_a_recording(recording, tmp_path):
    frames = np.load(recording)["depth"]
    near = float(np.median(frames[frames > 0]))
    runs = {}
    for name, limit in (("default", None), ("near", near)):
        runs[name] = tmp_path / name
        extra = [] if limit is None else ["--max-depth-mm", str(limit)]
        assert main(["track", *FAST, "--sequence", str(recording), "--frames", "2", *extra, "--no-video", "--quiet",
                     "--out", str(runs[name])]) == 0
    assert run_settings(runs["default"])["max_depth_mm"] == 2000.0
    assert run_settings(runs["near"])["max_depth_mm"] == near
    wide, close = observed_pixels(runs["default"]), observed_pixels(runs["near"])
    assert all(0 < c < w for c, w in zip(close, wide, strict=True)), (close, wide)


# -------------------------------------------------------------------------------------------------- --mask
def test_a_mask_removes_observed_pixels_and_show_applies_it_again(paper_frames, recording, tmp_path, monkeypatch):
    np.save(recording.parent / "mask.npy", hand_mask(paper_frames[0]))
    monkeypatch.chdir(recording.parent)
    plain, masked = tmp_path / "plain", tmp_path / "masked"
    common = ["track", *FAST, "--sequence", str(recording), "--frames", "2", "--no-video", "--quiet"]
    assert main([*common, "--out", str(plain)]) == 0
    assert main([*common, "--mask", "mask.npy", "--out", str(masked)]) == 0

    without, with_mask = observed_pixels(plain), observed_pixels(masked)
    assert all(0 < m < p for m, p in zip(with_mask, without, strict=True)), (with_mask, without)
    settings = run_settings(masked)
    assert settings["mask"] == str((recording.parent / "mask.npy").resolve()) and os.path.isabs(settings["mask"])
    assert run_settings(plain)["mask"] is None
    assert not same_image(plain / "strip.png", masked / "strip.png")  # the mask shows in the picture

    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    assert main(["show", str(masked), "--out", "again", "--no-video"]) == 0
    assert same_image(elsewhere / "again" / "strip.png", masked / "strip.png")


def test_a_mask_of_another_shape_is_refused_naming_the_expected_one(recording, tmp_path, capsys):
    mask = tmp_path / "small.npy"
    np.save(mask, np.ones((60, 80), dtype=bool))
    out = tmp_path / "run"
    assert exit_code(["track", *FAST, "--sequence", str(recording), "--frames", "1", "--mask", str(mask),
                      "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "--mask" in err and "(60, 80)" in err and "(H, W) = (120, 160)" in err
    assert f"(T, H, W) = ({RECORDED_FRAMES}, 120, 160)" in err
    assert not out.exists()


def test_a_mask_on_a_synthetic_sequence_is_refused(tmp_path, capsys):
    mask = tmp_path / "mask.npy"
    np.save(mask, np.ones((120, 160), dtype=bool))
    out = tmp_path / "run"
    assert exit_code(["track", *FAST, "--scale", "0.25", "--frames", "1", "--mask", str(mask),
                      "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "--mask" in err and "applies to recordings" in err and "not synthetic" in err
    assert not out.exists()


# ------------------------------------------------------------------------------------------- --depth-scale
def test_depth_in_metres_needs_depth_scale_1000(paper_frames, recording, tmp_path, capsys):
    metres = tmp_path / "data" / "metres.npy"
    np.save(metres, (paper_frames[0] / 1000.0).astype(np.float32))

    out = tmp_path / "refused"
    assert exit_code(["track", *FAST, "--sequence", str(metres), "--frames", "1", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "metres" in err and "--depth-scale 1000" in err and str(metres) in err
    assert not out.exists()

    scaled, reference = tmp_path / "scaled", tmp_path / "reference"
    assert main(["track", *FAST, "--sequence", str(metres), "--depth-scale", "1000", "--frames", "2", "--no-video",
                 "--quiet", "--out", str(scaled)]) == 0
    assert run_settings(scaled)["depth_scale"] == 1000.0 and run_settings(scaled)["scale"] is None
    assert main(["track", *FAST, "--sequence", str(recording), "--frames", "2", "--no-video", "--quiet",
                 "--out", str(reference)]) == 0
    assert observed_pixels(scaled) == observed_pixels(reference)  # the same frames in mm
    assert min(observed_pixels(scaled)) > 500


# ------------------------------------------------------------------- options that do not apply, moved files
def test_options_that_do_not_apply_are_refused_not_dropped(recording, tmp_path, capsys):
    out = ["--frames", "1", "--no-video", "--quiet", "--out", str(tmp_path / "run")]
    for args, message in (
        (["--sequence", str(recording), "--scale", "0.25"], "--scale 0.25: rec keeps its own camera (160x120)"),
        (["--tessellation", "12x6"], "--tessellation 12x6 applies to --backend egl only"),
    ):
        with pytest.raises(SystemExit) as exc:
            main(["track", *FAST, *args, *out])
        assert exc.value.code == 2 and message in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["bench", "--methods", "pso", "--evaluations-per-frame", "60", "--backend", "raycast", "--sequence",
              str(recording), "--scale", "0.25", "--out", str(tmp_path / "bench")])
    assert "keep their own camera; --scale applies to synthetic sequences" in capsys.readouterr().err
    assert main(["track", *FAST, "--sequence", str(recording), *out]) == 0  # without them it runs


def test_show_says_where_the_moved_recording_was(recording, tmp_path, capsys):
    run = tmp_path / "run"
    assert main(["track", *FAST, "--sequence", str(recording), "--frames", "1", "--no-video", "--quiet", "--out",
                 str(run)]) == 0
    recording.rename(recording.with_name("moved.npz"))
    with pytest.raises(SystemExit):
        main(["show", str(run), "--no-video"])
    err = capsys.readouterr().err
    assert f"the run's recording {recording} is not there any more" in err and "run.json" in err


def test_a_mistyped_sequence_gets_a_suggestion(tmp_path, capsys):
    with pytest.raises(SystemExit):
        main(["track", *FAST, "--sequence", "paper-synthtic", "--out", str(tmp_path / "run")])
    assert "did you mean 'paper-synthetic'?" in capsys.readouterr().err


def test_gym_make_takes_a_recording_as_a_path(recording):
    import gymnasium as gym

    env = gym.make("HandFit-v0", sequence=recording, backend="raycast", threads=1)  # a pathlib.Path
    try:
        assert env.unwrapped.sequence.name == "rec" and env.unwrapped.settings.sequence == str(recording)
    finally:
        env.close()


def test_a_method_param_given_as_its_default_reuses_the_jobs(tmp_path, capsys):
    bench = ["bench", "--methods", "pso", "--seeds", "1", "--frames", "1", "--scale", "0.25", "--evaluations-per-frame",
             "60", "--backend", "raycast", "--threads", "1", "--no-plots", "--out", str(tmp_path / "out")]
    assert main(bench) == 0
    capsys.readouterr()
    assert main([*bench, "--method-param", "particles=60"]) == 0  # pso's default
    assert "1 already finished" in capsys.readouterr().err
    assert main([*bench, "--method-param", "particles=30"]) == 0  # another configuration: a job of its own
    assert "0 already finished" in capsys.readouterr().err
    assert len(list((tmp_path / "out" / "jobs").glob("*.npz"))) == 2
