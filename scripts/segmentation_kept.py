"""The fraction of the hand's pixels the segmentation keeps, per frame, on the foreign-hand sequences (the only
suite sequences that are segmented: they are recordings), against the same frames unsegmented (sensor noise
included), seeds 0-2: ``python scripts/segmentation_kept.py``."""

import gymnasium as gym
import numpy as np

from hand_fit_env import HandModel
from hand_fit_env.sequences import make_sequence

for name, seeds in (("shadow-hand", (0,)), ("shadow-hand-noisy", (0, 1, 2))):
    sequence = make_sequence(name, HandModel())
    for seed in seeds:
        segmented = gym.make("HandFit-v0", sequence=sequence, backend="raycast", threads=1)
        raw = gym.make("HandFit-v0", sequence=sequence, backend="raycast", threads=1, segment_band_mm=None)
        segmented.reset(seed=seed)
        raw.reset(seed=seed)
        kept = []
        for t in range(len(sequence)):
            drawn = raw.unwrapped.observed_frame(t) > 0
            kept.append(np.count_nonzero((segmented.unwrapped.observed_frame(t) > 0) & drawn) / drawn.sum())
        shrunk = segmented.unwrapped.shrunk_frames
        segmented.close()
        raw.close()
        kept = np.array(kept)
        print(f"{name} seed {seed}: kept min {kept.min():.3f}, mean {kept.mean():.4f}, frames below 90 %: "
              f"{int((kept < 0.9).sum())}, frames flagged as shrunk: {shrunk}")
