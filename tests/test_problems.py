"""Single-frame problems: a plain function of a pose that scores what the tracker's env scores at that frame,
usable by optimisers that know nothing of tracking."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from helpers import SMALL

from hand_fit_env.problems import FrameProblem, ProblemInstance, suite_instances

pytest.importorskip("numba", reason="the problems default to the ray caster: the [raycast] extra")


@pytest.fixture(scope="module")
def problem():
    with FrameProblem(ProblemInstance("fast-motion-noisy", 9, "perturbed"), camera=SMALL) as made:
        yield made


def test_the_function_scores_what_a_tracker_s_env_scores_at_that_frame(problem):
    """The same env stepped on the truth to frame 9, then evaluate(): the same numbers, one pose or a batch."""
    env = gym.make("HandFit-v0", sequence="fast-motion-noisy", backend="raycast", threads=1, camera=SMALL,
                   out_of_bounds="clip").unwrapped
    try:
        env.reset(seed=0)
        truth = env.sequence.ground_truth
        for t in range(9):
            env.step(truth[t])
        poses = np.stack([problem.start, problem.reference_pose, truth[8]])
        np.testing.assert_array_equal(problem(poses), env.evaluate(poses))
    finally:
        env.close()
    assert problem(problem.reference_pose) == problem.reference_value
    assert problem.dimension == 26 and problem.budget == 1800
    assert np.all(problem.start >= problem.lower) and np.all(problem.start <= problem.upper)


def test_starts_are_the_previous_truth_or_a_seeded_step_from_it():
    with FrameProblem(ProblemInstance("wrist-turn", 5, "previous"), camera=SMALL) as previous, \
            FrameProblem(ProblemInstance("wrist-turn", 5, "perturbed"), camera=SMALL) as moved, \
            FrameProblem(ProblemInstance("wrist-turn", 5, "perturbed"), camera=SMALL) as again:
        np.testing.assert_array_equal(previous.start, previous._env.sequence.ground_truth[4])
        np.testing.assert_array_equal(moved.start, again.start)
        assert 3.0 < np.abs(moved.start - previous.start).mean() < 15.0


def test_scipy_s_nelder_mead_takes_the_function_and_counts_its_evaluations(problem):
    from scipy.optimize import minimize

    before, start = problem.evaluations, problem(problem.start)
    found = minimize(problem, problem.start, method="Nelder-Mead", options={"maxfev": 200})
    assert found.fun <= start and problem.evaluations - before - 1 == found.nfev


def test_the_suite_and_bad_instances():
    instances = suite_instances()
    assert len(instances) == 96 and len({i.name for i in instances}) == 96
    assert {i.start for i in instances} == {"previous", "perturbed"} and min(i.frame for i in instances) >= 1
    with pytest.raises(ValueError, match="start must be one of"):
        ProblemInstance("fast-motion", 3, "random")
    with pytest.raises(ValueError, match="frame"):
        ProblemInstance("fast-motion", 0)
    with pytest.raises(ValueError, match="frame must be 1.."):
        FrameProblem(ProblemInstance("fast-motion", 10_000), camera=SMALL)


def test_a_frame_is_a_nevergrad_experiment_function_its_optimisers_minimise():
    pytest.importorskip("nevergrad")
    import nevergrad as ng

    from hand_fit_env.nevergrad_problems import FrameExperiment

    function = FrameExperiment("wrist-turn-noisy", 12, "perturbed")
    copy = function.copy()
    try:
        assert isinstance(function, ng.functions.ExperimentFunction)
        assert function.descriptors["sequence"] == "wrist-turn-noisy" and function.descriptors["frame"] == 12
        start = function(function.parametrization.value)
        optimizer = ng.optimizers.NGOpt(parametrization=function.parametrization.copy(), budget=120)
        found = optimizer.minimize(function)
        assert function.evaluation_function(found) <= start
        assert copy(function.parametrization.value) == start  # the copy is the same problem
    finally:
        function.close()
        copy.close()


def test_a_short_sequence_is_one_nevergrad_function_whose_value_is_the_mean_of_its_frames():
    pytest.importorskip("nevergrad")
    import nevergrad as ng

    from hand_fit_env.nevergrad_problems import SequenceExperiment

    function = SequenceExperiment("fast-motion-noisy", first=8, frames=2, seed=3, budget=200)
    frames = [FrameProblem(ProblemInstance("fast-motion-noisy", t, "previous", 3)) for t in (8, 9)]
    try:
        assert function.dimension == 2 * frames[0].dimension
        np.testing.assert_array_equal(function.parametrization.value, np.tile(frames[0].start, 2))
        truths = np.concatenate([f.reference_pose for f in frames])
        assert function(truths) == pytest.approx(np.mean([f.reference_value for f in frames]), rel=1e-12)
        assert function.reference_value == pytest.approx(function(truths), rel=1e-12)
        mixed = np.concatenate([frames[0].start, frames[1].reference_pose])  # frame 8 off, frame 9 right
        assert function(mixed) == pytest.approx((frames[0](frames[0].start) + frames[1].reference_value) / 2)
        optimizer = ng.optimizers.OnePlusOne(parametrization=function.parametrization.copy(), budget=60)
        found = optimizer.minimize(function)
        assert function.evaluation_function(found) < function(function.parametrization.value)
        copy = function.copy()
        assert copy(mixed) == function(mixed)
        copy.close()
        with pytest.raises(RuntimeError):
            copy(mixed)
    finally:
        function.close()
        for f in frames:
            f.close()


def test_nevergrads_own_benchmark_runner_runs_our_experiments_and_draws_its_plots(tmp_path, monkeypatch):
    """Where ``nevergrad.benchmark`` imports (it needs torch, torchvision, matplotlib, pyproj and gym, which are
    not our dependencies; docs/problems.md says how the reported run was made)."""
    pytest.importorskip("nevergrad")
    try:
        from nevergrad.benchmark import __main__ as runner
        from nevergrad.benchmark import utils
    except ImportError as exc:
        pytest.skip(f"nevergrad.benchmark does not import here: {exc}")
    from pathlib import Path

    monkeypatch.chdir(tmp_path)
    script = Path(__file__).parents[1] / "scripts" / "nevergrad_benchmark.py"
    runner.repeated_launch("handfit_frames", seed=1, cap_index=3, output=tmp_path / "frames.csv",
                           plot=tmp_path / "plots", imports=[script])
    results = utils.Selector.read_csv(tmp_path / "frames.csv")
    assert len(results) == 3 and set(results["error"].fillna("")) == {""}
    assert (results["loss"] > 0).all() and (results["elapsed_budget"] == results["budget"]).all()
    assert list((tmp_path / "plots").rglob("*.png"))
