"""Gaussian PSO (Krohling 2004) as a single-hypothesis tracker, and the swarm step it shares with PSOPF."""

from __future__ import annotations

from typing import Any

import numpy as np

from optimizers.checks import integer
from optimizers.common import check_sigma_argument, check_told, perturb, resolve_sigma
from optimizers.protocol import Optimizer, SearchSpace


def gaussian_swarm_step(x: np.ndarray, personal_best: np.ndarray, global_best: np.ndarray, lower: np.ndarray,
                        upper: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Eq. (3)-(4): ``v = |randn| (p - x) + |randn| (g - x)``, ``x <- x + v``, kept inside the bounds."""
    # standard_normal draws what normal(size=) draws (loc 0, scale 1), with less overhead per call; the
    # in-place steps and minimum/maximum compute what the plain expressions and np.clip compute
    r1 = np.abs(rng.standard_normal(x.shape))
    r2 = np.abs(rng.standard_normal(x.shape))
    velocity = np.multiply(r1, personal_best - x, out=r1)
    velocity += np.multiply(r2, global_best - x, out=r2)
    velocity += x
    return np.minimum(np.maximum(velocity, lower, out=velocity), upper, out=velocity)


class GaussianPSO(Optimizer):
    """Single-hypothesis Gaussian PSO tracker (Li & Zhou 2014, section 4.2, eq. 3-4).

    Each frame the swarm is seeded around the previous estimate with ``N(0, Sigma)``,
    the seeds are evaluated (iteration 1), then ``iterations - 1`` swarm steps follow.
    ``g`` is the best position ever found in the frame and is the estimate.

    Extension points for swarm variants (public, overridden by the PSOPF variants):
    :meth:`initial_positions` (a new frame's swarm ``(n, D)``), :meth:`move` (one swarm step),
    :meth:`update_personal_bests` and :meth:`update_global_best` (after each ``tell``).

    Args:
        particles: swarm size (paper: 60).
        iterations: evaluations rounds per frame including the seeding (paper: 30);
            ``None``: ``budget // particles`` under :func:`~optimizers.track`, else 30.
        sigma: seeding std devs ``(D,)`` or a scalar (ours, see :mod:`optimizers.common`).
    """

    def __init__(self, particles: int = 60, iterations: int | None = None, sigma: Any = None) -> None:
        self.particles = integer("particles", particles, 1, whole_floats=True)
        self.iterations = integer("iterations", iterations, 1, allow_none=True, none_means="from the budget",
                                  whole_floats=True)
        check_sigma_argument(sigma)
        self.sigma = sigma
        self._budget: int | None = None

    def params(self) -> dict[str, Any]:
        return {"particles": self.particles, "iterations": self._resolved_iterations(),
                "sigma": None if self.sigma is None else np.asarray(self.sigma).tolist()}

    def _resolved_iterations(self) -> int:
        """``iterations`` if given, else as many whole iterations as the budget holds (30 without one)."""
        if self.iterations is not None:
            return self.iterations
        if self._budget is None:
            return 30
        if self._budget < self.particles:
            raise ValueError(
                f"a budget of {self._budget} evaluations per frame is less than one iteration of "
                f"{self.particles} particles; use fewer particles or a larger budget"
            )
        return self._budget // self.particles

    def start(self, space: SearchSpace, initial_pose: np.ndarray, budget: int, rng: np.random.Generator) -> None:
        self._lower, self._upper, self._rng = space.lower, space.upper, rng
        self._budget = int(budget)
        self._iterations = self._resolved_iterations()
        self._sigma = resolve_sigma(self.sigma, space.dim, space.finger_dofs)
        self._g = np.asarray(initial_pose, np.float64).copy()

    def begin_frame(self) -> None:
        self._x = self.initial_positions()
        self._p = None
        self._p_err = None
        self._g_err = np.inf
        self._k = 0

    def ask(self) -> np.ndarray:
        if self._k > 0:
            self._x = self.move(self._x)
        return self._x.copy()

    def tell(self, errors: np.ndarray) -> None:
        errors = check_told(errors, self._x.shape[0])
        if self._p is None:
            self._p, self._p_err = self._x.copy(), errors.copy()
        else:
            self.update_personal_bests(errors)
        self.update_global_best(errors)
        self._k += 1

    def frame_done(self) -> bool:
        return self._k >= self._iterations

    @property
    def personal_best_errors(self) -> np.ndarray | None:
        """``(n,)`` errors of the particles' personal bests this frame (``None`` before the first ``tell``)."""
        return None if self._p_err is None else self._p_err.copy()

    def estimate(self) -> np.ndarray:
        return self._g.copy()

    # the extension points: the steps a swarm variant (ImprovedPSOPF, RefinedPSOPF) may override
    def initial_positions(self) -> np.ndarray:
        """The swarm of a new frame: the previous estimate plus ``N(0, Sigma)``."""
        seeds = np.repeat(self._g[None], self.particles, axis=0)
        return perturb(seeds, self._sigma, self._lower, self._upper, self._rng)

    def move(self, x: np.ndarray) -> np.ndarray:
        """One swarm step of the positions ``x`` ``(n, D)`` (eq. 3-4)."""
        return gaussian_swarm_step(x, self._p, self._g, self._lower, self._upper, self._rng)

    def update_personal_bests(self, errors: np.ndarray) -> None:
        """Keep each particle's better position: ``errors`` ``(n,)`` of the current positions."""
        better = errors < self._p_err
        self._p[better] = self._x[better]
        self._p_err[better] = errors[better]

    def update_global_best(self, errors: np.ndarray) -> None:
        """``g``: the best personal best ever seen in the frame (the estimate)."""
        best = int(np.argmin(self._p_err))
        if self._p_err[best] < self._g_err:
            self._g, self._g_err = self._p[best].copy(), float(self._p_err[best])
