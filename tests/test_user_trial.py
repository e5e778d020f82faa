"""The user-trial fixes: track() stops on truncated, clear errors for wrong arguments, the CLI's
--frames / --seed / --method-param / --mask / --depth-scale / --max-depth-mm checks, recordings in
run.json (absolute path, no scale) so that show works from anywhere, every default in --help, bench's
plain log, plan, estimate and file modes, and Warp's silenced no-driver line.

Everything runs on the raycast backend at 160 x 120 with one thread and budgets of 60 evaluations.
"""

from __future__ import annotations

import argparse
import csv
import json
import logging
import os
from pathlib import Path

import cv2
import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("numba", reason="the [raycast] extra (numba) is part of [dev]")

from helpers import SMALL  # noqa: E402

import hand_fit_env  # noqa: E402, F401  (registers HandFit-v0)
import optimizers  # noqa: E402
from hand_fit_env import Camera, DepthSequence, HandModel  # noqa: E402
from hand_fit_env.cli import build_parser, main  # noqa: E402
from hand_fit_env.render.raycast import RaycastDepthRenderer  # noqa: E402
from hand_fit_env.sequences import SyntheticSequence, save_npz  # noqa: E402

FAST = ["--backend", "raycast", "--threads", "1", "--method", "pso", "--evaluations-per-frame", "60"]
RECORDED_FRAMES = 4
COMMANDS = ("demo", "track", "show", "bench", "speed")


# --------------------------------------------------------------------------------------------- helpers
@pytest.fixture(scope="module")
def rendered() -> tuple[np.ndarray, np.ndarray]:
    """The first frames of paper-synthetic at 160 x 120 (ray cast, whole mm) and their poses."""
    hand = HandModel()
    poses = SyntheticSequence.paper(hand).ground_truth[:RECORDED_FRAMES]
    with RaycastDepthRenderer(hand, SMALL, threads=1) as renderer:
        frames = np.round(renderer.render(poses))
    assert np.count_nonzero(frames[0]) > 500  # the hand is in view
    return frames, np.asarray(poses)


@pytest.fixture
def recording(rendered, tmp_path) -> Path:
    """A .npz recording (depth, intrinsics, poses) in tmp_path/data/rec.npz."""
    frames, poses = rendered
    (tmp_path / "data").mkdir()
    return save_npz(DepthSequence(frames, SMALL, poses, name="rec"), tmp_path / "data" / "rec.npz")


def hand_mask(frames: np.ndarray) -> np.ndarray:
    """(H, W) bool: everything allowed except the left half of the hand's columns in frame 0."""
    columns = np.flatnonzero((frames[0] > 0).any(axis=0))
    mask = np.ones(frames.shape[1:], dtype=bool)
    mask[:, : (columns[0] + columns[-1]) // 2] = False
    return mask


def exit_code(argv: list[str]) -> int:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    return exc.value.code


def observed_pixels(run: Path) -> list[int]:
    with open(run / "errors.csv", newline="") as handle:
        return [int(row["observed_pixels"]) for row in csv.DictReader(handle)]


def run_settings(run: Path) -> dict:
    return json.loads((run / "run.json").read_text())


def same_image(a: Path, b: Path) -> bool:
    first, second = cv2.imread(str(a)), cv2.imread(str(b))
    assert first is not None and second is not None, (a, b)
    return first.shape == second.shape and bool(np.array_equal(first, second))


def subparsers() -> dict[str, argparse.ArgumentParser]:
    parser = build_parser()
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(action.choices)


def help_text(capsys, argv: list[str]) -> str:
    with pytest.raises(SystemExit) as exc:
        main([*argv, "--help"])
    assert exc.value.code == 0
    return capsys.readouterr().out


# ------------------------------------------------------------------------- 1. track stops on truncated
def test_track_stops_when_a_time_limit_truncates_the_episode():
    env = gym.make("HandFit-v0", backend="raycast", camera=SMALL, threads=1, max_episode_steps=3)
    try:
        assert env.unwrapped.num_frames == 150
        result = optimizers.track(env, optimizers.make("pso"), 60, seed=0)
        assert result.num_frames == 3
        assert result.estimates.shape == (3, env.unwrapped.model.dim)
        assert result.matching_error.shape == (3,) and result.evaluations.tolist() == [60, 60, 60]
        assert env.unwrapped.frame_index == 3  # three steps were taken, no more
    finally:
        env.close()


@pytest.mark.parametrize("with_truth", [False, True], ids=["no-ground-truth", "ground-truth"])
def test_track_progress_shows_joint_error_only_with_ground_truth(rendered, caplog, with_truth):
    frames, poses = rendered
    sequence = DepthSequence(frames, SMALL, poses if with_truth else None, name="rec")
    env = gym.make("HandFit-v0", sequence=sequence, backend="raycast", threads=1, max_episode_steps=3)
    try:
        with caplog.at_level(logging.INFO, logger="optimizers"):
            result = optimizers.track(env, optimizers.make("pso"), 60, seed=0)
    finally:
        env.close()
    assert result.num_frames == 3
    lines = [r.getMessage() for r in caplog.records if r.getMessage().startswith("[pso] frame ")]
    # the frame count shown is the TimeLimit's 3, not the recording's RECORDED_FRAMES
    assert [line.split(":")[0] for line in lines] == ["[pso] frame 1/3", "[pso] frame 3/3"]
    assert not any("nan" in line.lower() for line in lines), lines
    if with_truth:
        assert all(", joint error " in line and " deg" in line for line in lines), lines
        assert result.joint_angle_error_deg is not None and np.all(np.isfinite(result.joint_angle_error_deg))
    else:
        assert not any("joint error" in line for line in lines), lines
        assert result.joint_angle_error_deg is None


# ------------------------------------------------------------------------------ 2. track's arguments
def test_track_refuses_a_method_name_and_says_to_make_it():
    env = gym.make("HandFit-v0", backend="raycast", camera=SMALL, threads=1)
    try:
        with pytest.raises(TypeError) as exc:
            optimizers.track(env, "psopf", 60)
        assert "optimizers.make('psopf')" in str(exc.value)
        assert "optimizers.Optimizer" in str(exc.value)
    finally:
        env.close()


def test_track_refuses_a_negative_seed():
    env = gym.make("HandFit-v0", backend="raycast", camera=SMALL, threads=1)
    try:
        with pytest.raises(ValueError) as exc:
            optimizers.track(env, optimizers.make("pso"), 60, seed=-1)
        assert "seed must be an integer >= 0" in str(exc.value) and "-1" in str(exc.value)
    finally:
        env.close()


# -------------------------------------------------------------------------- 3. env and camera errors
def test_a_camera_that_is_not_a_camera_is_a_type_error_naming_camera():
    with pytest.raises(TypeError) as exc:
        gym.make("HandFit-v0", camera="kinect")
    assert "hand_fit_env.Camera" in str(exc.value) and "'kinect'" in str(exc.value)


def test_step_with_a_pose_of_the_wrong_length_names_one_pose_of_shape_26():
    env = gym.make("HandFit-v0", backend="raycast", camera=SMALL, threads=1)
    try:
        env.reset(seed=0)
        dim = env.unwrapped.model.dim
        assert dim == 26
        with pytest.raises(ValueError) as exc:
            env.step(np.zeros(dim - 1))
        message = str(exc.value)
        assert "one pose of shape (26,)" in message and "(25,)" in message
        assert "(N, 26)" not in message
    finally:
        env.close()


@pytest.mark.parametrize("factor", [0, 0.0, -1, float("nan"), float("inf")])
def test_camera_scaled_refuses_factors_that_are_not_positive_and_finite(factor):
    with pytest.raises(ValueError) as exc:
        Camera().scaled(factor)
    assert "must be a finite number > 0" in str(exc.value)


# ------------------------------------------------------------------------------------ 4. CLI checks
def test_demo_refuses_more_frames_than_the_sequence_has_before_tracking(tmp_path, capsys):
    out = tmp_path / "demo.png"
    assert exit_code(["demo", "--frames", "1000", "--scale", "0.25", "--out", str(out)]) == 2
    captured = capsys.readouterr()
    assert "--frames 1000" in captured.err and "only 150 frames" in captured.err
    assert "tracking" not in captured.out and not out.exists()


def test_track_refuses_more_frames_than_the_sequence_has(tmp_path, capsys):
    out = tmp_path / "run"
    assert exit_code(["track", *FAST, "--scale", "0.25", "--frames", "1000", "--quiet", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "--frames 1000" in err and "paper-synthetic has only 150 frames" in err
    assert not out.exists()


def test_track_refuses_a_negative_seed_on_the_command_line(tmp_path, capsys):
    out = tmp_path / "run"
    assert exit_code(["track", *FAST, "--scale", "0.25", "--frames", "1", "--seed", "-1", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "--seed" in err and "expected an integer >= 0, got -1" in err
    assert not out.exists()


def test_track_passes_method_params_and_records_them(tmp_path):
    from optimizers.results import TrackResult

    out = tmp_path / "run"
    assert main(["track", *FAST, "--scale", "0.25", "--frames", "2", "--method-param", "particles=10", "--no-video",
                 "--quiet", "--out", str(out)]) == 0
    settings = run_settings(out)
    assert settings["method"] == "pso" and settings["method_params"] == {"particles": 10}
    result = TrackResult.load(out / "estimates.npz")
    assert result.params["particles"] == 10 and result.params["iterations"] == 6  # 60 evaluations / 10
    assert result.evaluations.tolist() == [60, 60]


def test_track_refuses_a_method_param_the_method_does_not_take(tmp_path, capsys):
    out = tmp_path / "run"
    assert exit_code(["track", *FAST, "--scale", "0.25", "--frames", "1", "--method-param", "swarm=3",
                      "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "--method pso" in err and "--method-param" in err and "swarm" in err
    assert not out.exists()


def test_track_refuses_a_method_param_without_a_value(tmp_path, capsys):
    assert exit_code(["track", *FAST, "--frames", "1", "--method-param", "particles",
                      "--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err
    assert "--method-param" in err and "expected NAME=VALUE" in err and "'particles'" in err


# ------------------------------------------------------------------------ 5. recordings via the CLI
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


def test_an_nyu_recording_is_stored_by_absolute_path(rendered, tmp_path, monkeypatch, capsys):
    from hand_fit_env.sequences import save_nyu_folder

    frames, poses = rendered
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


def test_a_mask_removes_observed_pixels_and_show_applies_it_again(rendered, recording, tmp_path, monkeypatch):
    np.save(recording.parent / "mask.npy", hand_mask(rendered[0]))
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


def test_depth_in_metres_needs_depth_scale_1000(rendered, recording, tmp_path, capsys):
    metres = tmp_path / "data" / "metres.npy"
    np.save(metres, (rendered[0] / 1000.0).astype(np.float32))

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


# --------------------------------------------------------------------------------------------- 6. help
@pytest.mark.parametrize("command", COMMANDS)
def test_help_states_every_default(command, capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "200")
    text = help_text(capsys, [command])
    lines = text.splitlines()
    checked = 0
    for action in subparsers()[command]._actions:
        if not action.option_strings or action.default in (None, False, argparse.SUPPRESS):
            continue
        # the option's entry: its line (two spaces, then the option) and the deeper-indented lines after it
        start = next(i for i, line in enumerate(lines)
                     if line.startswith("  -") and not line.startswith("   ")
                     and any(line[2:].split()[0].rstrip(",") == s for s in action.option_strings))
        block = [lines[start]]
        for line in lines[start + 1:]:
            if not line.startswith("   "):
                break
            block.append(line)
        assert "(default:" in " ".join(block), (command, action.option_strings, block)
        checked += 1
    assert checked >= (0 if command == "show" else 3), command  # show's options all default to None or False


@pytest.mark.parametrize("argv", [[], *([c] for c in COMMANDS)], ids=["hand-fit", *COMMANDS])
def test_help_has_no_restructuredtext_literals(argv, capsys):
    text = help_text(capsys, argv)
    assert text.strip() and "``" not in text


def test_bench_help_estimates_the_default_run(capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "200")
    defaults = subparsers()["bench"].parse_args([])
    jobs = len(defaults.methods.split(",")) * defaults.seeds
    evaluations = jobs * 150 * defaults.evaluations_per_frame[0]
    text = " ".join(help_text(capsys, ["bench"]).split())
    assert f"The defaults run {jobs} jobs" in text
    assert f"{evaluations / 1e6:.1f} million evaluations" in text
    assert "with egl on 2 cores (58 minutes measured)" in text and "--backend raycast" in text
    assert "estimate of the time left after the first job" in text


# -------------------------------------------------------------------------------------------- 7. bench
def test_bench_log_without_a_terminal_plan_estimate_and_file_modes(tmp_path, capsys):
    out = tmp_path / "bench"
    mask = os.umask(0o002)  # a group-writable umask: files must follow it (0o664), not be 0o600
    try:
        assert main(["bench", "--backend", "raycast", "--threads", "1", "--methods", "pso", "--seeds", "2",
                     "--frames", "2", "--evaluations-per-frame", "60", "--no-plots", "--out", str(out)]) == 0
    finally:
        os.umask(mask)
    captured = capsys.readouterr()
    assert "\x1b[" not in captured.err and "\x1b[" not in captured.out and "\r" not in captured.err
    err = captured.err.splitlines()
    keys = ["paper-synthetic__pso__e60__seed0", "paper-synthetic__pso__e60__seed1"]
    done = [line for line in err if line.startswith("done ")]
    assert sorted(line.split(":")[0] for line in done) == [f"done {key}" for key in keys], err
    plan = [i for i, line in enumerate(err) if line.startswith("2 jobs: 0 already finished in ")]
    assert len(plan) == 1 and "2 to run (4 frames, 240 evaluations)" in err[plan[0]], err
    assert plan[0] < min(err.index(line) for line in done)
    estimate = [line for line in err if line.startswith("first job:")]
    assert len(estimate) == 1 and "left for 1 jobs" in estimate[0], err
    assert err.index(estimate[0]) > err.index(done[0])

    summary_mode = os.stat(out / "summary.csv").st_mode & 0o777
    assert summary_mode == 0o664
    files = sorted((out / "jobs").iterdir())
    assert [f.name for f in files] == sorted(f"{key}{suffix}" for key in keys for suffix in (".npz", ".timing.json"))
    assert {f.name: os.stat(f).st_mode & 0o777 for f in files} == {f.name: summary_mode for f in files}

    # rerun: everything is finished, no estimate
    assert main(["bench", "--backend", "raycast", "--threads", "1", "--methods", "pso", "--seeds", "2",
                 "--frames", "2", "--evaluations-per-frame", "60", "--no-plots", "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "2 jobs: 2 already finished" in err and "0 to run (0 frames, 0 evaluations)" in err
    assert "first job:" not in err and "done " not in err


def test_bench_job_files_of_a_family_method_have_no_colon(tmp_path, capsys):
    pytest.importorskip("nevergrad")
    out = tmp_path / "bench"
    assert main(["bench", "--backend", "raycast", "--threads", "1", "--methods", "ng:OnePlusOne", "--seeds", "1",
                 "--frames", "1", "--evaluations-per-frame", "60", "--no-plots", "--out", str(out)]) == 0
    err = capsys.readouterr().err
    names = sorted(f.name for f in (out / "jobs").iterdir())
    assert names == ["paper-synthetic__ng_OnePlusOne__e60__seed0.npz",
                     "paper-synthetic__ng_OnePlusOne__e60__seed0.timing.json"]
    assert not any(":" in name for name in names)
    assert "1 jobs: 0 already finished" in err and "first job:" not in err  # nothing left to estimate


# --------------------------------------------------------------------------------------------- 8. warp
NO_DRIVER = ("Warp CUDA warning: Could not find or load the NVIDIA CUDA driver. GPU execution will not be "
             "available.\n")


def test_init_warp_drops_only_the_no_driver_line(capfd):
    from hand_fit_env.render.warp import _init_warp

    class FakeWarp:
        calls = 0

        def init(self) -> None:
            FakeWarp.calls += 1
            os.write(2, b"something before\n")
            os.write(2, NO_DRIVER.encode())
            os.write(2, b"something else\n")

    _init_warp(FakeWarp())
    assert FakeWarp.calls == 1
    err = capfd.readouterr().err
    assert "Could not find or load the NVIDIA CUDA driver" not in err
    assert "something before\n" in err and "something else\n" in err
    assert err.index("something before") < err.index("something else")
    os.write(2, b"after\n")  # file descriptor 2 is restored
    assert capfd.readouterr().err == "after\n"
