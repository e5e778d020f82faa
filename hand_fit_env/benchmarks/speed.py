"""Throughput of the batched objective: ``hand-fit speed`` / ``python -m hand_fit_env.benchmarks.speed``.

Measures, in one process on this machine:

1. ``evaluate()`` against the naive reference (:mod:`hand_fit_env.benchmarks.naive`: one
   ``mujoco.Renderer``, one pose at a time, MuJoCo's default visual quality, the same
   region of interest), interleaved: each repetition times the naive loop on
   ``--naive-poses`` hypotheses, then ``evaluate()`` on a batch of ``--batch``; the
   hypotheses are scattered (5 mm, 3 degrees) around the ground truth of a
   paper-synthetic frame. Reported: the medians of each rate and of the per-repetition ratio.
2. Tracking frames/s: PSOPF at ``--evaluations-per-frame`` on the first ``--track-frames``
   frames of paper-synthetic.
3. Memory: resident memory before and after 10,000 further evaluations, and the process's
   peak resident memory (which includes the naive renderer).
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import time
from pathlib import Path

import numpy as np

from hand_fit_env.benchmarks import parse_tessellation


def _rss_mb() -> float:
    return int(Path("/proc/self/statm").read_text().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def _scattered(hand, batch: int, seed: int) -> np.ndarray:
    truth = hand.sequence.ground_truth[hand.frame_index]
    sigma = np.where(np.isin(np.arange(hand.model.dim), hand.model.translation_dofs), 5.0, 3.0)
    rng = np.random.default_rng(seed)
    return np.clip(truth + rng.normal(size=(batch, hand.model.dim)) * sigma, hand.model.lower, hand.model.upper)


def measure(
    batch: int = 512,
    repeats: int = 5,
    scale: float = 0.5,
    tessellation: tuple[int, int] | None = (12, 6),
    naive_poses: int = 64,
    frame: int = 75,
    track_frames: int = 10,
    evaluations_per_frame: int = 1800,
    memory_evaluations: int = 10_000,
    seed: int = 0,
) -> dict[str, object]:
    """Run the measurements of the module docstring; returns a flat dict (rates per second, MB)."""
    import gymnasium as gym

    import hand_fit_env  # noqa: F401  (registers HandFit-v0)
    import optimizers
    from hand_fit_env.benchmarks.naive import NaiveEvaluator
    from hand_fit_env.camera import Camera

    out: dict[str, object] = {"batch": batch, "repeats": repeats, "naive_poses": naive_poses}
    env = gym.make("HandFit-v0", camera=Camera().scaled(scale), tessellation=tessellation)
    try:
        env.reset(seed=seed)
        hand = env.unwrapped
        for _ in range(frame):
            hand.step(hand.sequence.ground_truth[hand.frame_index])
        poses = _scattered(hand, batch, seed)
        region = hand._evaluator.region or hand.camera.full_region
        out.update(image=f"{hand.camera.width}x{hand.camera.height}", roi=f"{region.width}x{region.height}",
                   tessellation="x".join(map(str, tessellation)) if tessellation else "default (28x16)")
        hand.evaluate(poses[:8])  # warm-up
        fallbacks = hand.full_frame_renders
        fast, naive_rates, ratios = [], [], []
        with NaiveEvaluator(hand.model, hand.camera, region, hand.weights) as naive:
            naive.terms(hand._observed, poses[:2], hand.previous_estimate)  # warm-up
            for _ in range(repeats):
                start = time.perf_counter()
                naive.terms(hand._observed, poses[:naive_poses], hand.previous_estimate)
                naive_rates.append(naive_poses / (time.perf_counter() - start))
                start = time.perf_counter()
                hand.evaluate(poses)
                fast.append(batch / (time.perf_counter() - start))
                ratios.append(fast[-1] / naive_rates[-1])
        out.update(naive_per_s=float(np.median(naive_rates)), evaluate_per_s=float(np.median(fast)),
                   ratio=float(np.median(ratios)),
                   full_frame_fallbacks_per_call=(hand.full_frame_renders - fallbacks) / repeats)

        before = _rss_mb()
        for _ in range(-(-memory_evaluations // batch)):
            hand.evaluate(poses)
        out.update(rss_before_mb=before, rss_after_mb=_rss_mb(), memory_evaluations=memory_evaluations)
    finally:
        env.close()

    env = gym.make("HandFit-v0", camera=Camera().scaled(scale), tessellation=tessellation)
    try:
        start = time.perf_counter()
        result = optimizers.track(env, optimizers.make("psopf"), evaluations_per_frame, seed=seed,
                                  max_frames=track_frames)
        seconds = time.perf_counter() - start
    finally:
        env.close()
    out.update(track_frames=result.num_frames, evaluations_per_frame=evaluations_per_frame,
               track_frames_per_s=result.num_frames / seconds,
               peak_rss_mb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0)
    return out


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--batch", type=int, default=512, help="hypotheses per evaluate() call")
    parser.add_argument("--repeats", type=int, default=5, help="interleaved repetitions; medians are reported")
    parser.add_argument("--naive-poses", type=int, default=64, help="hypotheses the naive loop scores per repetition")
    parser.add_argument("--scale", type=float, default=0.5, help="image scale of the 640x480 Kinect camera")
    parser.add_argument("--tessellation", type=parse_tessellation, default=(12, 6),
                        help="evaluate()'s primitive meshes SLICESxSTACKS, or 'default' (28x16); the naive "
                             "reference always uses the model's own")
    parser.add_argument("--track-frames", type=int, default=10, help="paper-synthetic frames tracked with psopf")
    parser.add_argument("--evaluations-per-frame", type=int, default=1800)
    parser.add_argument("--memory-evaluations", type=int, default=10_000,
                        help="evaluations between the two resident-memory readings")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="hand-fit speed", description=__doc__.splitlines()[0])
    add_arguments(parser)
    return run(parser, parser.parse_args(argv))


def run(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    if min(args.batch, args.repeats, args.naive_poses, args.track_frames, args.evaluations_per_frame,
           args.memory_evaluations) < 1:
        parser.error("--batch, --repeats, --naive-poses, --track-frames, --evaluations-per-frame and "
                     "--memory-evaluations must be >= 1")
    if args.naive_poses > args.batch:
        parser.error("--naive-poses must not exceed --batch")
    r = measure(batch=args.batch, repeats=args.repeats, scale=args.scale, tessellation=args.tessellation,
                naive_poses=args.naive_poses, track_frames=args.track_frames,
                evaluations_per_frame=args.evaluations_per_frame, memory_evaluations=args.memory_evaluations)
    print(f"machine: {platform.machine()}, {os.cpu_count()} CPU cores, MUJOCO_GL={os.environ.get('MUJOCO_GL')}; "
          f"image {r['image']}, region of interest {r['roi']}")
    print(f"naive mujoco.Renderer loop (default quality): {r['naive_per_s']:.0f} evaluations/s "
          f"(median of {r['repeats']}, {r['naive_poses']} poses each)")
    print(f"evaluate() (batch {r['batch']}, tessellation {r['tessellation']}): {r['evaluate_per_s']:.0f} "
          f"evaluations/s (median of {r['repeats']}; {r['full_frame_fallbacks_per_call']:.0f} hypotheses per call "
          "re-rendered at full frame)")
    print(f"ratio evaluate() / naive: {r['ratio']:.1f}x (median of {r['repeats']} interleaved repetitions)")
    print(f"tracking: {r['track_frames_per_s']:.2f} frames/s (psopf, {r['evaluations_per_frame']} evaluations per "
          f"frame, {r['track_frames']} frames)")
    print(f"memory: {r['rss_before_mb']:.0f} MB resident before {r['memory_evaluations']} evaluations, "
          f"{r['rss_after_mb']:.0f} MB after; peak resident {r['peak_rss_mb']:.0f} MB")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
