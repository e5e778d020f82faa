"""Single-frame problems (:mod:`hand_fit_env.problems`) as nevergrad ``ExperimentFunction`` objects, the kind
nevergrad's benchmark experiments take: ``FrameExperiment("fast-motion-noisy", 17)``.

Needs nevergrad (the ``[baselines]`` extra). Its benchmark runner and plots (``nevergrad.benchmark``) also
import requests, pandas and torchvision when imported (nevergrad 1.0.12); those are not dependencies of ours.
"""

from __future__ import annotations

import nevergrad as ng
import numpy as np
from nevergrad.functions import ExperimentFunction

from hand_fit_env.problems import FrameProblem, ProblemInstance


class FrameExperiment(ExperimentFunction):
    """One frame's matching error ``E`` over the 26-DOF pose box (an ``ng.p.Array`` bounded to it, initialised at
    the instance's start); descriptors name the sequence, frame, start and seed. ``evaluation_function`` is
    ``E`` itself (the frame's noise is fixed by the seed). Close it (:meth:`close`) to release its renderer."""

    def __init__(self, sequence: str, frame: int, start: str = "previous", seed: int = 0, budget: int = 1800) -> None:
        self.problem = FrameProblem(ProblemInstance(sequence, frame, start, seed, budget))
        parametrization = ng.p.Array(init=self.problem.start).set_bounds(self.problem.lower, self.problem.upper)
        super().__init__(self._score, parametrization.set_name(""))
        self.add_descriptors(sequence=sequence, frame=frame, start=start, seed=seed,
                             reference_value=self.problem.reference_value)

    def _score(self, x: np.ndarray) -> float:
        return float(self.problem(np.asarray(x, dtype=np.float64)))

    def evaluation_function(self, *recommendations: ng.p.Parameter) -> float:
        return min(self._score(r.value) for r in recommendations)

    def close(self) -> None:
        self.problem.close()
