"""Throughput of the batched objective: ``hand-fit speed`` / ``python -m hand_fit_env.benchmarks.speed``.

Scores batches of hypotheses scattered (5 mm, 3 degrees) around the ground truth of a paper-synthetic
frame with ``env.unwrapped.evaluate`` and reports evaluations per second (median
of several repetitions).
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

from hand_fit_env.benchmarks import parse_tessellation


def measure_evaluate(
    batch: int = 512,
    repeats: int = 5,
    scale: float = 1.0,
    frame: int = 75,
    seed: int = 0,
    roi_margin_px: int | None = 16,
    tessellation: tuple[int, int] | None = None,
) -> dict[str, float]:
    """Evaluations/s of ``evaluate()`` on ``batch`` hypotheses, median over ``repeats``."""
    import gymnasium as gym

    import hand_fit_env  # noqa: F401  (registers HandFit-v0)
    from hand_fit_env.camera import Camera

    env = gym.make("HandFit-v0", camera=Camera().scaled(scale), roi_margin_px=roi_margin_px,
                   tessellation=tessellation)
    try:
        env.reset(seed=seed)
        hand = env.unwrapped
        for _ in range(frame):
            hand.step(hand.sequence.ground_truth[hand.frame_index])
        truth = hand.sequence.ground_truth[hand.frame_index]
        rng = np.random.default_rng(seed)
        sigma = np.where(np.isin(np.arange(hand.model.dim), hand.model.translation_dofs), 5.0, 3.0)
        poses = np.clip(truth + rng.normal(size=(batch, hand.model.dim)) * sigma, hand.model.lower, hand.model.upper)
        hand.evaluate(poses[:8])  # warm-up
        fallbacks_before = hand.full_frame_renders
        times = []
        for _ in range(repeats):
            start = time.perf_counter()
            hand.evaluate(poses)
            times.append(time.perf_counter() - start)
        median = float(np.median(times))
        return {
            "batch": batch,
            "repeats": repeats,
            "image": f"{hand.camera.width}x{hand.camera.height}",
            "tessellation": "x".join(str(v) for v in tessellation) if tessellation else "default (28x16)",
            "seconds_per_call_median": median,
            "evaluations_per_second": batch / median,
            "full_frame_fallbacks_per_call": (hand.full_frame_renders - fallbacks_before) / repeats,
        }
    finally:
        env.close()


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--batch", type=int, default=512, help="hypotheses per evaluate() call")
    parser.add_argument("--repeats", type=int, default=5, help="timed calls; the median is reported")
    parser.add_argument("--scale", type=float, default=1.0, help="image scale of the 640x480 Kinect camera")
    parser.add_argument("--tessellation", type=parse_tessellation, default=None,
                        help="primitive meshes SLICESxSTACKS, or 'default' for the model's (28x16)")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="hand-fit speed", description=__doc__.splitlines()[0])
    add_arguments(parser)
    return run(parser, parser.parse_args(argv))


def run(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    if args.batch < 1 or args.repeats < 1:
        parser.error("--batch and --repeats must be >= 1")
    result = measure_evaluate(batch=args.batch, repeats=args.repeats, scale=args.scale,
                              tessellation=args.tessellation)
    print(f"machine: {platform.machine()}, {os.cpu_count()} CPU cores, MUJOCO_GL={os.environ.get('MUJOCO_GL')}")
    print(
        f"evaluate(): batch {result['batch']} at {result['image']}, tessellation {result['tessellation']}, "
        f"median of {result['repeats']}: "
        f"{result['seconds_per_call_median']:.3f} s per call, "
        f"{result['evaluations_per_second']:.0f} evaluations/s "
        f"({result['full_frame_fallbacks_per_call']:.0f} hypotheses per call re-rendered at full frame)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
