"""How far EGL's tile rounding moves the matching error: the same poses scored in one batch and in chunks.

MuJoCo's EGL renderer draws a batch into tiles of one offscreen buffer; the rasteriser's arithmetic depends
on where a tile lies, so a pose can score slightly differently in two batches. This scores 20,000 poses
around paper-synthetic's first frame (320x240, tessellation 12x6, the command line's defaults) once in one
call and once in chunks of 1800 (a frame's budget), and prints how many poses change silhouette (Es) and the
largest changes of Es and Ed. docs/backends.md quotes its output.

    MUJOCO_GL=egl python scripts/egl_tile_rounding.py      # about 90 s on 2 cores
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np

import hand_fit_env  # noqa: F401  (registers HandFit-v0)
from hand_fit_env.settings import CLI_DEFAULTS


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("--poses", type=int, default=20000, help="poses scored")
    parser.add_argument("--chunk", type=int, default=1800, help="poses per call in the chunked pass")
    parser.add_argument("--seed", type=int, default=1, help="seed of the pose perturbations")
    args = parser.parse_args()
    env = gym.make("HandFit-v0", camera=CLI_DEFAULTS.camera, tessellation=CLI_DEFAULTS.tessellation)
    try:
        env.reset(seed=0)
        base = env.unwrapped
        sigma = np.r_[np.full(3, 15.0), np.full(3, 8.0), np.full(base.model.dim - 6, 10.0)]  # mm, degrees
        noise = np.random.default_rng(args.seed).normal(size=(args.poses, base.model.dim)) * sigma
        poses = np.clip(base.sequence.ground_truth[0] + noise, base.model.lower, base.model.upper)
        started = time.perf_counter()
        whole = base.evaluate_terms(poses)
        parts = [base.evaluate_terms(poses[i:i + args.chunk]) for i in range(0, len(poses), args.chunk)]
        seconds = time.perf_counter() - started
    finally:
        env.close()
    d_es = np.abs(np.concatenate([p.Es for p in parts]) - whole.Es)
    d_ed = np.abs(np.concatenate([p.Ed for p in parts]) - whole.Ed)
    print(f"{args.poses} poses, one batch against chunks of {args.chunk} ({seconds:.0f} s):")
    print(f"  silhouette changed (Es differs): {np.count_nonzero(d_es)} poses, max |dEs| {d_es.max():.2g}")
    print(f"  max |dEd| {d_ed.max():.3g} mm (99.9th percentile {np.quantile(d_ed, 0.999):.3g} mm); "
          f"where the silhouettes agree {d_ed[d_es == 0].max():.3g} mm")


if __name__ == "__main__":
    main()
