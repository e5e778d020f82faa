"""A third-party optimizer written only against the public protocol: local random search.

Each frame it samples ``batch`` poses around its current best with a radius that
shrinks by ``shrink`` after every batch, and keeps the best. Use it like a built-in:

    import optimizers
    from random_search import RandomSearch

    optimizers.register("random-search", RandomSearch)
    result = hand_fit_env.track(env, optimizers.make("random-search"), evaluations_per_frame=1800)

``register`` reaches this process only. For the ``hand-fit`` commands (and bench worker
processes) a package declares it under the ``hand_fit_env.optimizers`` entry-point group::

    [project.entry-points."hand_fit_env.optimizers"]
    random-search = "random_search:RandomSearch"
"""

from __future__ import annotations

import numpy as np

from optimizers import Optimizer, SearchSpace


class RandomSearch(Optimizer):
    def __init__(self, batch: int = 100, radius: float = 3.0, shrink: float = 0.8) -> None:
        if batch < 1 or radius <= 0 or not 0 < shrink <= 1:
            raise ValueError("batch must be >= 1, radius > 0 and 0 < shrink <= 1")
        self.batch, self.radius, self.shrink = int(batch), float(radius), float(shrink)

    def params(self) -> dict:
        return {"batch": self.batch, "radius": self.radius, "shrink": self.shrink}

    def start(self, space: SearchSpace, initial_pose: np.ndarray, budget: int, rng: np.random.Generator) -> None:
        self.space, self.budget, self.rng = space, budget, rng
        self.best = np.asarray(initial_pose, dtype=np.float64).copy()

    def begin_frame(self) -> None:
        self.best_error = np.inf
        self.scale = self.radius
        self.spent = 0

    def ask(self) -> np.ndarray:
        k = min(self.batch, self.budget - self.spent)  # never more than the frame has left
        noise = self.rng.normal(size=(k, self.space.dim)) * self.scale
        self.last = np.clip(self.best + noise, self.space.lower, self.space.upper)
        return self.last

    def tell(self, errors: np.ndarray) -> None:  # track() hands over a (k,) float64 array
        i = int(np.argmin(errors))
        if errors[i] < self.best_error:
            self.best, self.best_error = self.last[i].copy(), float(errors[i])
        self.spent += errors.shape[0]
        self.scale *= self.shrink

    def estimate(self) -> np.ndarray:
        return self.best.copy()
