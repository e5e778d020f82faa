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
