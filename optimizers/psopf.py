"""The paper's improved PSOPF: Gaussian PSO inside a particle filter, with simulated-annealing
personal bests (eq. 6) and partial randomisation of finger joints (eq. 7).

Li Dong-nian, Zhou Yi-qi, "Three dimensional hand tracking by improved particle swarm optimized
particle filter", Optics and Precision Engineering 22(10), 2870, 2014 (doi 10.3788/OPE.20142210.2870),
section 4.3.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from optimizers.checks import integer, number, positive_number
from optimizers.common import normalised_weights, perturb, systematic_resample
from optimizers.protocol import SearchSpace
from optimizers.pso import GaussianPSO


def annealing_acceptance(candidate_errors: np.ndarray, personal_errors: np.ndarray, reference_error: float,
                         lambda_e: float, temperature: float) -> np.ndarray:
    """Eq. (6): probability of taking ``x`` as the new personal best, ``min(1, exp(-dD / T))``.

    ``dD = 1/f(x) - 1/f(p)`` with ``f = p(z|x) = c exp(-lambda_e E)``. The paper's
    likelihood is defined up to the constant ``c``; we fix ``c`` so that ``f = 1`` at
    ``reference_error`` (the frame's best error so far), which keeps ``dD`` finite and
    of order ``lambda_e * dE`` near the optimum.
    """
    a = lambda_e * (np.asarray(candidate_errors, np.float64) - reference_error)  # log(1/f(x))
    b = lambda_e * (np.asarray(personal_errors, np.float64) - reference_error)  # log(1/f(p))
    with np.errstate(over="ignore", invalid="ignore"):
        delta = np.exp(b) * np.expm1(np.maximum(a - b, 0.0))  # = 1/f(x) - 1/f(p) where a > b, overflow -> inf
        return np.where(a <= b, 1.0, np.exp(-delta / temperature))


def partial_randomisation(x: np.ndarray, finger_dofs: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                          probability: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Eq. (7): each finger coordinate of each particle is redrawn ``U(min_j, max_j)`` with ``probability``.

    Returns the new positions and the ``(N, F)`` bool mask of redrawn coordinates.
    """
    mask = rng.random((x.shape[0], finger_dofs.shape[0])) < probability
    low = lower[finger_dofs]
    # what rng.uniform(low, high, size) draws (low + (high - low) * U, U from random()), without its slow
    # per-element broadcasting of array bounds
    drawn = low + (upper[finger_dofs] - low) * rng.random(mask.shape)
    x = x.copy()
    x[:, finger_dofs] = np.where(mask, drawn, x[:, finger_dofs])
    return x, mask


class ImprovedPSOPF(GaussianPSO):
    """Improved PSOPF (Li & Zhou 2014, section 4.3: eq. 5, eq. 3-4, eq. 6, eq. 7, eq. 2, steps 1-5).

    Per frame: particles start at the previous frame's resampled personal bests plus
    ``N(0, Sigma)`` (eq. 5); ``iterations`` rounds of Gaussian PSO (eq. 3-4) on the new
    frame's ``E``, the first round being the evaluation of those starting positions;
    personal bests updated by simulated annealing (eq. 6, ``T_{k+1} = alpha T_k``);
    from the 3rd round on, partial randomisation of finger coordinates (eq. 7). Then
    weights ``w ∝ p(z|p_i)`` over the personal bests, the estimate is the MAP
    hypothesis (the best one evaluated this frame, ``g``), and the personal bests are
    resampled by their weights to seed the next frame.

    Paper values: ``particles=60``, ``iterations=30``, ``alpha=0.8``,
    ``randomisation_probability=0.01``, randomisation from the 3rd iteration, finger
    DOF only (section 4.3 and 5). Our choices: ``sigma`` (1 mm for translations, 1 deg for
    global rotations, 2 deg for finger joints; see :mod:`optimizers.common`), ``lambda_e=10``,
    ``initial_temperature=1`` (with the normalisation of :func:`annealing_acceptance`).

    Args:
        annealing: ``False`` replaces eq. (6) by the greedy personal-best rule.
        randomisation: ``False`` turns eq. (7) off. Both off is plain PSOPF.
        iterations: ``None``: ``budget // particles`` under :func:`~optimizers.track`, else 30.
    """

    def __init__(
        self,
        particles: int = 60,
        iterations: int | None = None,
        sigma: Any = None,
        lambda_e: float = 10.0,
        initial_temperature: float = 1.0,
        alpha: float = 0.8,
        randomisation_probability: float = 0.01,
        randomisation_from_iteration: int = 3,
        annealing: bool = True,
        randomisation: bool = True,
    ) -> None:
        super().__init__(particles, iterations, sigma)
        self.lambda_e = positive_number("lambda_e", lambda_e)
        self.initial_temperature = positive_number("initial_temperature", initial_temperature)
        self.alpha = number("alpha", alpha, 0, 1, exclusive_minimum=True, exclusive_maximum=True)
        self.randomisation_probability = number("randomisation_probability", randomisation_probability, 0, 1)
        self.randomisation_from_iteration = integer("randomisation_from_iteration", randomisation_from_iteration, 1,
                                                    whole_floats=True)
        self.annealing = bool(annealing)
        self.randomisation = bool(randomisation)
        self.randomised_fraction: float = 0.0  # of finger coordinates, over the last frame's eligible iterations

    def params(self) -> dict[str, Any]:
        return super().params() | {
            "lambda_e": self.lambda_e, "initial_temperature": self.initial_temperature, "alpha": self.alpha,
            "randomisation_probability": self.randomisation_probability,
            "randomisation_from_iteration": self.randomisation_from_iteration,
            "annealing": self.annealing, "randomisation": self.randomisation,
        }

    def start(self, space: SearchSpace, initial_pose: np.ndarray, budget: int, rng: np.random.Generator) -> None:
        super().start(space, initial_pose, budget, rng)
        self._fingers = np.asarray(space.finger_dofs, dtype=int)
        self._seeds = np.repeat(np.asarray(initial_pose, np.float64)[None], self.particles, axis=0)

    @property
    def temperature(self) -> float:
        """The annealing temperature ``T_k`` of the current iteration (eq. 6; ``T_{k+1} = alpha T_k``)."""
        return self._temperature

    def begin_frame(self) -> None:
        super().begin_frame()
        self._temperature = self.initial_temperature
        self._randomised = 0
        self._eligible = 0

    def tell(self, errors: np.ndarray) -> None:
        super().tell(errors)
        if self._k >= self._iterations:
            self._finish_frame()

    def initial_positions(self) -> np.ndarray:
        """Eq. (5): the previous frame's resampled personal bests plus ``N(0, Sigma)``."""
        return perturb(self._seeds, self._sigma, self._lower, self._upper, self._rng)

    def move(self, x: np.ndarray) -> np.ndarray:
        x = super().move(x)
        if self.randomisation and self._k + 1 >= self.randomisation_from_iteration:
            x, mask = partial_randomisation(x, self._fingers, self._lower, self._upper,
                                            self.randomisation_probability, self._rng)
            self._randomised += int(mask.sum())
            self._eligible += mask.size
        return x

    def update_personal_bests(self, errors: np.ndarray) -> None:
        if not self.annealing:
            super().update_personal_bests(errors)
            return
        self._temperature *= self.alpha
        reference = min(self._g_err, float(errors.min()))
        accept_p = annealing_acceptance(errors, self._p_err, reference, self.lambda_e, self._temperature)
        take = self._rng.random(errors.shape[0]) < accept_p
        self._p[take] = self._x[take]
        self._p_err[take] = errors[take]

    def update_global_best(self, errors: np.ndarray) -> None:
        # with annealing a personal best can get worse, so g comes from the positions just scored
        best = int(np.argmin(errors))
        if errors[best] < self._g_err:
            self._g, self._g_err = self._x[best].copy(), float(errors[best])

    def _finish_frame(self) -> None:
        self.weights = normalised_weights(self._p_err, self.lambda_e)
        self._seeds = self._p[systematic_resample(self.weights, self._rng)]
        self.randomised_fraction = self._randomised / self._eligible if self._eligible else 0.0
