"""Anytime data: the best E within each frame at each evaluation that improved it, and the fixed-target
runtimes, aRT and ECDF read from it (hand_fit_env.benchmarks.anytime)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from helpers import SMALL

import hand_fit_env
import optimizers
from hand_fit_env.benchmarks.anytime import average_runtime, best_so_far, ecdf, runtimes
from optimizers.tracking import Anytime


def test_the_watcher_records_each_improvement_at_its_evaluation_within_each_frame():
    values = iter([np.array([5.0, 6.0, 4.0, 4.0]), np.array([4.5, 3.0]), np.array([7.0, 2.0])])
    watcher = Anytime(lambda poses: next(values))
    watcher(np.zeros((4, 2)))
    watcher(np.zeros((2, 2)))
    watcher.next_frame()
    watcher(np.zeros((2, 2)))
    np.testing.assert_array_equal(watcher.points(2), [[0, 1, 5.0], [0, 3, 4.0], [0, 6, 3.0], [1, 1, 7.0],
                                                      [1, 2, 2.0]])
    np.testing.assert_array_equal(watcher.points(1), [[0, 1, 5.0], [0, 3, 4.0], [0, 6, 3.0]])


def test_runtimes_art_and_ecdf_of_a_known_record():
    anytime = np.array([[0, 1, 5.0], [0, 3, 4.0], [0, 6, 3.0], [1, 1, 7.0], [1, 2, 2.0]])
    targets = np.array([[4.5, 3.5], [4.5, 3.5]])
    times = runtimes(anytime, targets)
    np.testing.assert_array_equal(times, [[3, 6], [2, 2]])
    np.testing.assert_array_equal(best_so_far(anytime, 2, np.array([1, 2, 5, 6])), [[5, 5, 4, 3], [7, 2, 2, 2]])
    unsolved = runtimes(anytime, np.array([[2.5, 3.5], [1.0, 3.5]]))
    np.testing.assert_array_equal(unsolved, [[np.inf, 6], [np.inf, 2]])
    art, successes = average_runtime(unsolved, np.array([10.0, 8.0]))
    assert art[0] == np.inf and successes.tolist() == [0, 2] and art[1] == (6 + 2) / 2
    art, _ = average_runtime(np.array([[3.0], [np.inf]]), np.array([10.0, 8.0]))
    assert art[0] == (3 + 8) / 1  # an unsuccessful frame's whole budget counts
    np.testing.assert_array_equal(ecdf(unsolved, np.array([1, 2, 6])), [0.0, 0.25, 0.5])


@pytest.mark.parametrize("method", ["psopf", "cma"])
def test_a_track_s_anytime_data_ends_at_each_frame_s_committed_best(method):
    pytest.importorskip("numba")
    if method == "cma":
        pytest.importorskip("cma")
    env = gym.make("HandFit-v0", sequence="fast-motion-noisy", backend="raycast", threads=1, camera=SMALL)
    try:
        result = hand_fit_env.track(env, optimizers.make(method), 120, seed=0, max_frames=3)
    finally:
        env.close()
    for t in range(3):
        rows = result.anytime[result.anytime[:, 0] == t]
        assert rows[-1, 1] <= result.evaluations[t] and np.all(np.diff(rows[:, 1]) > 0)
        assert np.all(np.diff(rows[:, 2]) < 0) and rows[-1, 2] <= result.matching_error[t]


def test_anytime_data_survives_the_job_file(tmp_path):
    pytest.importorskip("numba")
    env = gym.make("HandFit-v0", sequence="wrist-turn", backend="raycast", threads=1, camera=SMALL)
    try:
        result = hand_fit_env.track(env, optimizers.make("pso"), 60, seed=0, max_frames=2)
    finally:
        env.close()
    result.save(tmp_path / "r.npz")
    np.testing.assert_array_equal(hand_fit_env.TrackResult.load(tmp_path / "r.npz").anytime, result.anytime)


@pytest.mark.slow
def test_a_bench_writes_the_art_table_the_ecdf_and_the_anytime_curves(tmp_path):
    import json

    from hand_fit_env.cli import main

    pytest.importorskip("numba")
    out = tmp_path / "bench"
    assert main(["bench", "--methods", "psopf,pso", "--sequence", "fast-motion-noisy", "--seeds", "2", "--frames", "3",
                 "--evaluations-per-frame", "120", "--scale", "0.25", "--backend", "raycast", "--threads", "1",
                 "--out", str(out)]) == 0
    entries = json.loads((out / "anytime.json").read_text())["entries"]
    assert {e["method"] for e in entries} == {"psopf", "pso"} and all(e["reference"] == "ground truth" for e in entries)
    for e in entries:
        assert e["pairs"] == 4 and len(e["aRT"]) == len(e["target_deltas"]) == 7  # frames 1-2 of 2 seeds
        assert np.all(np.diff(e["ecdf"]) >= 0) and e["successes"] == sorted(e["successes"], reverse=True)
    assert "aRT" in (out / "anytime.md").read_text()
    assert (out / "anytime-fast-motion-noisy-e120.png").exists() and (out / "ecdf-fast-motion-noisy-e120.png").exists()
