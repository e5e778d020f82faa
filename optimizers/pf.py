"""Standard SIR particle filter, the paper's baseline (Li & Zhou 2014, sections 4.1 and 5; eq. 2)."""

from __future__ import annotations

from typing import Any

import numpy as np

from optimizers.checks import integer, positive_number
from optimizers.common import (
    check_sigma_argument,
    check_told,
    normalised_weights,
    perturb,
    resolve_sigma,
    systematic_resample,
)
from optimizers.protocol import Optimizer, SearchSpace


class ParticleFilter(Optimizer):
    """SIR particle filter: predict ``x_t = x_{t-1} + N(0, Sigma)``, weight by ``p(z|x)``, MAP, resample.

    One ask per frame with all particles; the estimate is the particle of highest
    weight (MAP); particles are then resampled systematically.

    Args:
        particles: number of particles (paper: 1800). ``None``: the per-frame budget
            given by :func:`~optimizers.track` (1800 if none is given).
        sigma: transition std devs ``(D,)`` or a scalar (ours: 1 mm for translations, 1 deg for
            global rotations, 2 deg for finger joints, see :mod:`optimizers.common`); predictions
            are clipped into the bounds.
        lambda_e: likelihood sharpness of eq. (2) (ours: 10, as the environment's).
    """

    def __init__(self, particles: int | None = None, sigma: Any = None, lambda_e: float = 10.0) -> None:
        self.particles = integer("particles", particles, 1, allow_none=True, none_means="the budget",
                                 whole_floats=True)
        check_sigma_argument(sigma)
        self.sigma = sigma
        self.lambda_e = positive_number("lambda_e", lambda_e)
        self._budget: int | None = None
        self._n: int | None = None  # particles in use, fixed at start()

    def params(self) -> dict[str, Any]:
        return {"particles": self._n or self.particles,
                "sigma": None if self.sigma is None else np.asarray(self.sigma).tolist(), "lambda_e": self.lambda_e}

    def start(self, space: SearchSpace, initial_pose: np.ndarray, budget: int, rng: np.random.Generator) -> None:
        self._lower, self._upper, self._rng = space.lower, space.upper, rng
        self._budget = int(budget)
        self._n = self.particles or self._budget
        self._sigma = resolve_sigma(self.sigma, space.dim, space.finger_dofs)
        self._x = np.repeat(np.asarray(initial_pose, np.float64)[None], self._n, axis=0)
        self._estimate = np.asarray(initial_pose, np.float64).copy()
        self._told = True

    def begin_frame(self) -> None:
        self._x = perturb(self._x, self._sigma, self._lower, self._upper, self._rng)
        self._told = False

    def ask(self) -> np.ndarray:
        return self._x.copy()

    def tell(self, errors: np.ndarray) -> None:
        errors = check_told(errors, self._n)
        weights = normalised_weights(errors, self.lambda_e)
        self._estimate = self._x[np.argmax(weights)].copy()
        self._x = self._x[systematic_resample(weights, self._rng)]
        self._told = True

    def frame_done(self) -> bool:
        return self._told

    def estimate(self) -> np.ndarray:
        return self._estimate.copy()
