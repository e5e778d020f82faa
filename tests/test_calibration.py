"""Calibration: the shape search finds the direction of a real shape difference, keeps what is right, is
deterministic, and ``hand-fit calibrate`` writes a shape file that ``--shape`` reads."""

from __future__ import annotations

import importlib.util
import re

import gymnasium as gym
import numpy as np
import pytest
from helpers import SMALL, job_file, readable

import hand_fit_env
from hand_fit_env import CLI_DEFAULTS, HandModel, HandShape, calibrate
from hand_fit_env.cli import main
from hand_fit_env.sequences import SyntheticSequence, interpolate_key_poses

pytestmark = pytest.mark.skipif(importlib.util.find_spec("numba") is None, reason="calibration runs on the ray caster")

LONGER = HandShape(lengths=np.full((5, 3), 1.15))


def _settings(shape: HandShape | None):
    """An open hand that turns a little and flexes its fingers, drawn at ``shape``, seen at 160 x 120."""
    hand = HandModel()
    keys = np.stack([hand.rest_pose, hand.rest_pose])
    keys[1, hand.index("global_rx")] = 20.0
    for finger in ("index", "middle", "ring", "little"):
        keys[1, hand.index(f"{finger}_mcp_flex")] = 30.0
    sequence = SyntheticSequence(interpolate_key_poses(keys, 8), name="open", shape=shape)
    return CLI_DEFAULTS.replace(sequence=sequence, camera=SMALL, backend="raycast", tessellation=None, threads=1)


def test_a_longer_hand_comes_out_longer_and_scores_lower():
    result = calibrate(_settings(LONGER), frames=3, span=8, sweeps=2, evaluations_per_frame=300, seed=0)
    assert result.error_after < 0.7 * result.error_before
    assert np.mean(result.shape.lengths) > 1.05  # from 1.0 towards the truth's 1.15
    assert result.frames.tolist() == [0, 4, 7] and result.poses.shape == (3, 26)
    assert result.history[-1] == result.error_after and result.shape_evaluations > 10
    again = calibrate(_settings(LONGER), frames=3, span=8, sweeps=2, evaluations_per_frame=300, seed=0)
    assert again.shape == result.shape and again.error_after == result.error_after


def test_the_right_shape_stays_near_itself():
    result = calibrate(_settings(None), frames=3, span=8, sweeps=1, evaluations_per_frame=300, seed=0)
    assert result.error_after <= result.error_before
    assert np.max(np.abs(result.shape.lengths - 1.0)) <= 0.061  # at most one first step from the identity


def test_bad_arguments_are_refused():
    with pytest.raises(ValueError, match="frames must be an integer >= 1"):
        calibrate(_settings(None), frames=0)
    with pytest.raises(ValueError, match="sweeps must be an integer >= 1"):
        calibrate(_settings(None), sweeps=0)


def test_the_command_writes_a_shape_file_that_track_reads(tmp_path, capsys):
    out = tmp_path / "shape.json"
    assert main(["calibrate", "--sequence", "paper-synthetic@shape1", "--frames", "2", "--span", "4", "--sweeps",
                 "1", "--scale", "0.25", "--threads", "1", "--evaluations-per-frame", "120", "--quiet",
                 "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "summed E" in printed
    keypoints = re.search(r"keypoints at those frames, at the calibrated shape: mean ([0-9.]+) mm, worst ([0-9.]+)",
                          printed)
    assert keypoints is not None and 0 < float(keypoints.group(1)) <= float(keypoints.group(2)), printed
    shape = HandShape.load(out)
    env = gym.make("HandFit-v0", shape=str(out), camera=SMALL, backend="raycast", threads=1)
    try:
        assert env.unwrapped.model.shape == (None if shape.is_identity else shape)
    finally:
        env.close()
    with pytest.raises(SystemExit):
        main(["calibrate", "--out", str(tmp_path / "shape.txt")])
    assert "a shape file is JSON" in capsys.readouterr().err


@pytest.mark.slow
def test_bench_calibrate_adds_calibrated_rows_and_reuses_the_shape(tmp_path, capsys):
    argv = ["bench", "--methods", "pso", "--sequence", "fast-motion@shape1", "--seeds", "1", "--frames", "2",
            "--evaluations-per-frame", "60", "--backend", "raycast", "--threads", "1", "--scale", "0.25",
            "--calibrate", "--no-plots", "--quiet", "--out", str(tmp_path)]
    assert main(argv) == 0
    shape_file = tmp_path / "calibration" / "fast-motion_shape1.json"
    shape = HandShape.load(shape_file)
    jobs = sorted(readable(p.name) for p in (tmp_path / "jobs").glob("*.npz"))
    assert jobs == ["fast-motion_shape1__calibrated__pso__e60__seed0.npz", "fast-motion_shape1__pso__e60__seed0.npz"]
    import json

    rows = json.loads((tmp_path / "summary.json").read_text())["rows"]
    assert [r["sequence"] for r in rows] == ["fast-motion@shape1", "fast-motion@shape1 [calibrated]"]

    meta = hand_fit_env.TrackResult.load_meta(job_file(tmp_path, jobs[0].removesuffix(".npz")))["bench_job"]
    assert meta["variant"] == "calibrated" and HandShape.from_json(meta["shape"]) == shape
    before = shape_file.stat().st_mtime_ns
    assert main(argv) == 0  # a rerun reuses the shape and the jobs
    assert shape_file.stat().st_mtime_ns == before
