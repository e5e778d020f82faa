"""Single-frame problems and short sequences (:mod:`hand_fit_env.problems`) as nevergrad ``ExperimentFunction``
objects, the kind nevergrad's benchmark experiments take: ``FrameExperiment("fast-motion-noisy", 17)``,
``SequenceExperiment("wrist-turn-noisy", first=10, frames=3)``.

Needs nevergrad (the ``[baselines]`` extra). Its benchmark runner and plots (``nevergrad.benchmark``) import
far more when imported (nevergrad 1.0.12: requests, pandas, pillow, matplotlib, pyproj, gym, torch and
torchvision); those are not dependencies of ours. ``scripts/nevergrad_benchmark.py`` registers experiments on
these functions for that runner (docs/problems.md).

nevergrad copies a function for every run (``copy()`` builds it again from its arguments); each copy holds a
renderer, released by :meth:`close` or when the copy is collected.
"""

from __future__ import annotations

import weakref

import nevergrad as ng
import numpy as np
from nevergrad.functions import ExperimentFunction

from hand_fit_env.problems import FrameProblem, ProblemInstance
from optimizers.checks import integer


class FrameExperiment(ExperimentFunction):
    """One frame's matching error ``E`` over the 26-DOF pose box (an ``ng.p.Array`` bounded to it, initialised at
    the instance's start); descriptors name the sequence, frame, start and seed; ``reference_value`` is the
    truth's ``E`` (not a descriptor: nevergrad names its plot files by the descriptors). ``evaluation_function``
    is ``E`` itself (the frame's noise is fixed by the seed)."""

    def __init__(self, sequence: str, frame: int, start: str = "previous", seed: int = 0, budget: int = 1800) -> None:
        self.problem = FrameProblem(ProblemInstance(sequence, frame, start, seed, budget))
        self._release = weakref.finalize(self, self.problem.close)
        parametrization = ng.p.Array(init=self.problem.start).set_bounds(self.problem.lower, self.problem.upper)
        super().__init__(self._score, parametrization.set_name(""))
        self.reference_value = self.problem.reference_value
        self.add_descriptors(sequence=sequence, frame=frame, start=start, seed=seed)

    def _score(self, x: np.ndarray) -> float:
        return float(self.problem(np.asarray(x, dtype=np.float64)))

    def evaluation_function(self, *recommendations: ng.p.Parameter) -> float:
        return min(self._score(r.value) for r in recommendations)

    def close(self) -> None:
        """Release the renderer."""
        self._release()


class SequenceExperiment(ExperimentFunction):
    """Tracking ``frames`` consecutive frames of ``sequence`` offline, as one problem: the poses of frames
    ``first .. first + frames - 1`` side by side, ``(frames * 26,)`` (mm, degrees), each frame's pose in the pose
    box; the value is the mean over those frames of each frame's ``E`` (observed as in :class:`FrameExperiment`,
    where a tracker that got every earlier frame right sees it). Every frame starts at the truth of frame
    ``first - 1`` (where a tracker stands before the first of them), so the optimiser must follow the motion
    through all of them. Descriptors name the sequence, the frames and the seed; ``reference_value`` is the
    mean ``E`` of the frames' truths."""

    def __init__(self, sequence: str, first: int = 1, frames: int = 3, seed: int = 0, budget: int = 5400) -> None:
        integer("first", first, 1)
        integer("frames", frames, 1)
        self.problems = []
        try:
            for t in range(first, first + frames):
                self.problems.append(FrameProblem(ProblemInstance(sequence, t, "previous", seed, budget)))
        except BaseException:
            for problem in self.problems:
                problem.close()
            raise
        self._release = weakref.finalize(self, _close_all, list(self.problems))
        start = self.problems[0].start
        lower, upper = self.problems[0].lower, self.problems[0].upper
        parametrization = ng.p.Array(init=np.tile(start, frames)).set_bounds(np.tile(lower, frames),
                                                                            np.tile(upper, frames))
        super().__init__(self._score, parametrization.set_name(""))
        self.reference_value = float(np.mean([problem.reference_value for problem in self.problems]))
        self.add_descriptors(sequence=sequence, first=first, frames=frames, seed=seed)

    def _score(self, x: np.ndarray) -> float:
        poses = np.asarray(x, dtype=np.float64).reshape(len(self.problems), -1)
        return float(np.mean([problem(pose) for problem, pose in zip(self.problems, poses, strict=True)]))

    def evaluation_function(self, *recommendations: ng.p.Parameter) -> float:
        return min(self._score(r.value) for r in recommendations)

    def close(self) -> None:
        """Release the renderers."""
        self._release()


def _close_all(problems: list[FrameProblem]) -> None:
    for problem in problems:
        problem.close()
