"""The search package stands alone: ``optimizers.track`` drives any :class:`optimizers.TrackedEnv` (here a
double of a few lines, no Gymnasium), ``import optimizers`` loads nothing of the environment, and importing
``hand_fit_env`` loads no search method."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import optimizers
from optimizers import SearchSpace, TrackedEnv


class Quadratic:
    """A :class:`TrackedEnv` of ``frames`` frames: ``E(x) = |x - target_t|^2`` with a target that moves; the
    first pose is a guess (``known=False``) so the loop asks for the wide search."""

    def __init__(self, frames: int = 3, known: bool = True, jump_at: int | None = None,
                 absent: tuple[int, ...] = ()) -> None:
        self.targets = np.linspace(0.0, 1.0, frames)[:, None] + np.array([1.0, -2.0, 0.5])
        if jump_at is not None:  # the target jumps 5.7 units across: the method's small budget cannot follow
            self.targets[jump_at:, :2] += np.array([-4.0, 4.0])
        for t in absent:  # "out of view": nothing near the last target scores well, relocate() finds nothing
            self.targets[t, :2] += np.array([4.0, 4.0])
        self.absent, self.relocations = absent, []
        self.known, self.t, self.wide_searches, self.scored = known, 0, [], 0

    def search_space(self) -> SearchSpace:
        return SearchSpace.box([-5.0] * 3, [5.0] * 3, finger_dofs=[2])

    def reset(self, seed):
        self.t = 0
        return np.zeros(3), self.known

    def frames(self) -> int:
        return self.targets.shape[0]

    def score(self, poses):
        self.scored += len(poses)
        return np.sum((poses - self.targets[self.t]) ** 2, axis=1)

    def initial_search(self, pose, budget):
        self.wide_searches.append(budget)
        return self.targets[0].copy(), 7  # the answer, for 7 evaluations

    def relocate(self, budget):
        self.relocations.append((self.t, budget))
        if self.t in self.absent:
            return None
        return self.targets[self.t].copy(), 5  # found, for 5 evaluations

    def commit(self, pose):
        value = float(self.score(pose[None])[0])
        self.scored -= 1
        self.t += 1
        return value, {"frame": self.t - 1}, self.t >= self.frames()

    def frame_note(self, info):
        return f", frame {info['frame']}"


def test_the_loop_runs_on_any_tracked_env():
    env = Quadratic()
    assert isinstance(env, TrackedEnv)
    record = optimizers.track(env, optimizers.make("pso", particles=10), evaluations_per_frame=100, seed=0)
    assert record.num_frames == 3 and record.estimates.shape == (3, 3)
    assert record.evaluations.tolist() == [100, 100, 100] and env.scored == 300
    assert [info["frame"] for info in record.infos] == [0, 1, 2]
    assert np.all(record.values < 0.5) and record.method == "pso" and record.params["particles"] == 10
    again = optimizers.track(Quadratic(), optimizers.make("pso", particles=10), evaluations_per_frame=100, seed=0)
    assert np.array_equal(again.estimates, record.estimates)


def test_a_guessed_first_pose_gets_the_wide_search_and_the_rounds():
    env = Quadratic(known=False)
    record = optimizers.track(env, optimizers.make("pso", particles=10), evaluations_per_frame=50, seed=0)
    assert env.wide_searches == [50]
    rounds = optimizers.tracking.FIRST_FRAME_ROUNDS
    assert record.evaluations.tolist() == [7 + rounds * 50 + rounds, 50, 50]  # the round estimates scored again


def test_the_log_line_carries_the_env_s_note(caplog):
    import logging

    with caplog.at_level(logging.INFO, logger="optimizers"):
        optimizers.track(Quadratic(frames=1), optimizers.make("pso", particles=10), evaluations_per_frame=20, seed=0)
    (line,) = [r.getMessage() for r in caplog.records]
    assert line.startswith("[pso] frame 1/1: E = ") and ", frame 0, " in line


def _tracked(env, loss_test, budget=30):
    return optimizers.track(env, optimizers.make("pso", particles=10), evaluations_per_frame=budget, seed=0,
                            loss_test=loss_test)


def test_a_lost_track_is_found_again_in_the_same_frame_within_its_budget():
    env = Quadratic(frames=12, jump_at=8)
    record = _tracked(env, optimizers.LossTest(min_frames=3, floor=5.0, margin=0.0))
    assert record.relocated == [8]  # its first batch (10 poses about the last estimate) is far off
    assert env.relocations == [(8, 10)]  # half of what the first batch left for the wide search
    assert np.all(record.values[8:] < 0.5) and record.values[:8].max() < 0.5
    assert np.all(record.evaluations <= 30) and 15 < record.evaluations[8] <= 30


def test_without_a_loss_test_the_track_stays_lost():
    env = Quadratic(frames=12, jump_at=8)
    record = _tracked(env, None)
    assert env.relocations == [] and record.relocated == [] and record.values[8] > 1.5


def test_a_hand_out_of_view_is_held_and_searched_for_until_it_is_back():
    env = Quadratic(frames=14, absent=(8, 9, 10))
    record = _tracked(env, optimizers.LossTest(min_frames=3, floor=5.0, margin=0.0))
    assert [t for t, _ in env.relocations] == [8, 9, 10, 11] and record.relocated == [11]
    assert record.evaluations[8:11].tolist() == [10, 0, 0]  # the first batch of frame 8, then no search
    assert np.array_equal(record.estimates[10], record.estimates[7]) and np.all(record.values[11:] < 0.5)


@pytest.mark.parametrize("budget", [11, 14, 20, 30, 45, 100])
def test_several_starts_are_refined_within_the_frame_s_budget(budget):
    class ThreeStarts(Quadratic):  # the target among two decoys, for 2 evaluations at most
        def relocate(self, budget):
            self.relocations.append((self.t, budget))
            decoys = self.targets[self.t] + np.array([[3.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, -3.0, 0.0]])
            return decoys, min(2, budget)

    env = ThreeStarts(frames=12, jump_at=8)
    record = _tracked(env, optimizers.LossTest(min_frames=3, floor=5.0, margin=0.0), budget=budget)
    assert np.all(record.evaluations <= budget)
    if budget >= 20:  # room for the three starts to be scored: the one on the target wins
        assert record.relocated == [8] and record.values[8] < 0.5
    else:  # 11: one evaluation left after the first batch, so frame 9 is re-initialised; 14: too few to compare
        assert record.relocated == ([9] if budget == 11 else [8])


def test_a_lasting_change_of_level_is_relearnt_not_relocated_for_ever():
    class Offset(Quadratic):  # from frame 5 on the best value is 4, not 0: the level changed, not the track
        def score(self, poses):
            return super().score(poses) + (4.0 if self.t >= 5 else 0.0)

    env = Offset(frames=30)
    test = optimizers.LossTest(min_frames=3, window=4, margin=0.0)
    record = _tracked(env, test)
    assert len(record.relocated) <= test.window and max(record.relocated) < 5 + test.window + 1
    assert np.median(record.values[-10:]) < 5.0  # tracked at the new level (4)


def test_a_value_far_above_the_median_in_ratio_but_not_in_margin_is_not_lost():
    test = optimizers.LossTest()  # factor 3, margin 10, floor 1.5
    history = [0.8, 0.9, 0.7, 0.8]
    assert not test.lost(history, 4.6)  # 5.8 times the median, 3.8 above it: a fast frame, not a lost track
    assert test.lost(history, 11.0) and not test.lost([5.0] * 4, 14.0)  # 14 > 5 + 10 but < 3 x 5
    assert not optimizers.LossTest(margin=0.0).lost(history, 1.4) and optimizers.LossTest(margin=0.0).lost(
        history, 2.6)  # below the floor (1.5) / above the floor, 3x and any margin


@pytest.mark.parametrize("field, value", [("factor", 1.0), ("window", 0), ("floor", -1.0), ("margin", -0.5),
                                          ("share", 1.0),
                                          ("share", 0.0), ("min_frames", 0)])
def test_a_loss_test_out_of_range_is_refused(field, value):
    with pytest.raises(ValueError, match=field):
        optimizers.LossTest(**{field: value})


def test_a_broken_optimizer_is_named_before_any_frame():
    with pytest.raises(TypeError, match="optimizers.make"):
        optimizers.track(Quadratic(), "pso", 10)


def _modules_after(statement: str) -> set[str]:
    code = f"import sys\n{statement}\nprint(' '.join(sorted(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    return set(out.split())


def test_importing_optimizers_loads_nothing_of_the_environment():
    loaded = _modules_after("import optimizers")
    assert not {m for m in loaded if m.split(".")[0] in ("mujoco", "cv2", "gymnasium", "hand_fit_env", "numba")}
    methods = {"optimizers.psopf", "optimizers.pso", "optimizers.pf", "optimizers.cma_es", "optimizers.refined"}
    assert not loaded & methods  # a method's module is imported when it is made or named
    assert "optimizers.psopf" in _modules_after("import optimizers; optimizers.make('psopf')")
    assert "optimizers.psopf" in _modules_after("from optimizers import ImprovedPSOPF")


def test_importing_the_environment_loads_no_search_method():
    loaded = _modules_after("import hand_fit_env")
    assert {m for m in loaded if m.startswith("optimizers.")} <= {
        "optimizers.builtins", "optimizers.checks", "optimizers.protocol", "optimizers.registry",
        "optimizers.tracking"}


def test_an_estimate_of_complex_numbers_is_refused_as_ask_refuses_them():

    import optimizers

    class Complex(optimizers.Optimizer):
        def start(self, space, initial_pose, budget, rng):
            self.pose = np.asarray(initial_pose, dtype=float)

        def begin_frame(self):
            pass

        def ask(self):
            return self.pose[None, :]

        def tell(self, errors):
            pass

        def estimate(self):
            return self.pose + 0j

    with pytest.raises(optimizers.OptimizerError, match="estimate\\(\\) returned dtype complex128"):
        optimizers.track(Quadratic(), Complex(), 4, seed=0)
