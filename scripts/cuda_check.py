"""The ray caster's CUDA path against its CPU path on one frame: agreement and hypotheses/s.

    python scripts/cuda_check.py [--scale 0.5] [--batch 4096] [--repeats 5]

On a machine with an NVIDIA GPU (numba's CUDA target) this measures the device; with
``NUMBA_ENABLE_CUDASIM=1`` it runs the same kernels in numba's simulator (use ``--scale 0.1 --batch 8``: the
simulator runs each thread as Python). Prints the largest differences of the pixel sums and of ``E`` over a
batch scattered about frame 75 of ``paper-synthetic-noisy``, then hypotheses/s of both paths (median of the repeats).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import hand_fit_env
from hand_fit_env.objective import ObjectiveWeights, combine
from hand_fit_env.render import make_renderer


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("--scale", type=float, default=0.5, help="scale of the 640x480 camera")
    parser.add_argument("--batch", type=int, default=4096, help="hypotheses per call")
    parser.add_argument("--repeats", type=int, default=5, help="timed calls of each path")
    args = parser.parse_args()
    camera = hand_fit_env.Camera().scaled(args.scale)
    env = hand_fit_env.EnvSettings(sequence="paper-synthetic-noisy", backend="raycast", camera=camera).make_env()
    env.reset(seed=0)
    base = env.unwrapped
    for _ in range(75):
        base.step(base.sequence.ground_truth[base.frame_index])
    observed, previous = base.observed_frame(base.frame_index), base.previous_estimate
    rng = np.random.default_rng(0)
    truth = base.sequence.ground_truth[base.frame_index]
    poses = np.clip(truth + rng.normal(0, 5, (args.batch, base.model.dim)), base.model.lower, base.model.upper)
    weights = ObjectiveWeights()
    cpu = make_renderer(base.model, camera, "raycast")
    gpu = make_renderer(base.model, camera, "raycast", device="cuda")
    try:
        prepared = cpu.observe(observed, weights.depth_clamp_mm)
        want = cpu.pixel_sums(poses, prepared)
        frame = gpu.observe(observed, weights.depth_clamp_mm)
        got = gpu.pixel_sums(poses, frame)
        for name in ("depth_residual", "union", "observed", "rendered", "missed", "extra"):
            a, b = getattr(want, name), getattr(got, name)
            print(f"{name}: largest difference {np.abs(a - b).max():.3g} (largest value {np.abs(a).max():.6g})")
        e_cpu, e_gpu = combine(want, poses, previous, weights).E, combine(got, poses, previous, weights).E
        print(f"E: largest difference {np.abs(e_cpu - e_gpu).max():.3g} over {args.batch} hypotheses "
              f"at {camera.width}x{camera.height}")
        for name, renderer, ready in (("cpu", cpu, prepared), ("cuda", gpu, frame)):
            times = []
            for _ in range(args.repeats):
                start = time.perf_counter()
                renderer.pixel_sums(poses, ready)
                times.append(time.perf_counter() - start)
            print(f"{name}: {args.batch / np.median(times):.0f} hypotheses/s (median of {args.repeats} calls of "
                  f"{args.batch})")
    finally:
        cpu.close()
        gpu.close()
        env.close()


if __name__ == "__main__":
    main()
