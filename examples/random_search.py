"""A third-party optimizer written only against the public protocol: local random search.

Each frame it samples ``batch`` poses around its current best with a radius that
shrinks by ``shrink`` after every batch, and keeps the best. Use it like a built-in:

    import optimizers
    from random_search import RandomSearch

    optimizers.register("random-search", RandomSearch)
    result = optimizers.track(env, optimizers.make("random-search"), evaluations_per_frame=1800)

A package can instead declare it under the ``hand_fit_env.optimizers`` entry-point group::

    [project.entry-points."hand_fit_env.optimizers"]
    random-search = "random_search:RandomSearch"
"""

from __future__ import annotations

import numpy as np

from optimizers import Optimizer


class RandomSearch(Optimizer):
    def __init__(self, batch: int = 100, radius: float = 3.0, shrink: float = 0.8) -> None:
        if batch < 1 or radius <= 0 or not 0 < shrink <= 1:
            raise ValueError("batch must be >= 1, radius > 0 and 0 < shrink <= 1")
        self.batch, self.radius, self.shrink = int(batch), float(radius), float(shrink)
        self.budget = None

    def params(self) -> dict:
        return {"batch": self.batch, "radius": self.radius, "shrink": self.shrink}

    def set_budget(self, evaluations_per_frame: int) -> None:
        self.budget = evaluations_per_frame

    def start(self, lower, upper, initial_pose, finger_dofs, rng) -> None:
        self.lower, self.upper, self.rng = np.asarray(lower), np.asarray(upper), rng
        self.best = np.asarray(initial_pose, dtype=np.float64).copy()

    def begin_frame(self) -> None:
        self.best_error = np.inf
        self.scale = self.radius
        self.spent = 0
        self.last = None

    def ask(self) -> np.ndarray:
        k = self.batch if self.budget is None else min(self.batch, self.budget - self.spent)
        noise = self.rng.normal(size=(k, self.best.shape[0])) * self.scale
        self.last = np.clip(self.best + noise, self.lower, self.upper)
        return self.last

    def tell(self, errors) -> None:
        errors = np.asarray(errors, dtype=np.float64)
        if errors.shape != (self.last.shape[0],):
            raise ValueError(f"tell() expects {self.last.shape[0]} errors, got shape {errors.shape}")
        i = int(np.argmin(errors))
        if errors[i] < self.best_error:
            self.best, self.best_error = self.last[i].copy(), float(errors[i])
        self.spent += errors.shape[0]
        self.scale *= self.shrink

    def frame_done(self) -> bool:
        return self.budget is not None and self.spent >= self.budget

    def estimate(self) -> np.ndarray:
        return self.best.copy()
