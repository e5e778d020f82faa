"""What recording the anytime data costs: the time the watcher (optimizers.tracking.Anytime) spends beside the
scoring it wraps, as a share of the tracking's wall time, for psopf and psopf-map at 1800 evaluations per frame
on fast-motion-noisy (320 x 240, the ray caster, one thread), three runs each:
``python scripts/anytime_cost.py``."""

from __future__ import annotations

import time

import gymnasium as gym
import numpy as np

import hand_fit_env
import optimizers
from hand_fit_env.camera import Camera
from optimizers import tracking

own = [0.0]
call = tracking.Anytime.__call__


def timed(self, poses):
    start = time.perf_counter()
    inner = self._score
    scored = [0.0]

    def score(batch):
        begun = time.perf_counter()
        try:
            return inner(batch)
        finally:
            scored[0] += time.perf_counter() - begun

    self._score = score
    try:
        return call(self, poses)
    finally:
        self._score = inner
        own[0] += time.perf_counter() - start - scored[0]


tracking.Anytime.__call__ = timed
for method in ("psopf", "psopf-map"):
    shares = []
    for _ in range(3):
        env = gym.make("HandFit-v0", sequence="fast-motion-noisy", backend="raycast", threads=1,
                       camera=Camera().scaled(0.5))
        own[0] = 0.0
        start = time.perf_counter()
        hand_fit_env.track(env, optimizers.make(method), 1800, seed=0, max_frames=30)
        wall = time.perf_counter() - start
        env.close()
        shares.append(own[0] / wall)
    print(f"{method}: the watcher's own time {100 * np.median(shares):.2f} % of the tracking's wall time (median of "
          f"3; runs {', '.join(f'{100 * s:.2f} %' for s in shares)})")
