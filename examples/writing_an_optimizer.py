import numpy as np

import optimizers


class HillClimber(optimizers.Optimizer):
    """Batches of 20 poses around the best so far; the step halves when none is better."""

    def start(self, space, initial_pose, budget, rng):
        self.space, self.budget, self.rng, self.best = space, budget, rng, np.array(initial_pose)

    def begin_frame(self):
        self.error, self.step, self.spent = np.inf, 2.0, 0

    def ask(self):
        noise = self.rng.normal(size=(min(20, self.budget - self.spent), self.space.dim)) * self.step
        self.asked = np.clip(self.best + noise, self.space.lower, self.space.upper)
        return self.asked

    def tell(self, errors):
        self.spent, better = self.spent + len(errors), errors.min() < self.error
        if better:
            self.best, self.error = self.asked[errors.argmin()].copy(), errors.min()
        self.step = self.step if better else self.step / 2

    def estimate(self):
        return self.best
