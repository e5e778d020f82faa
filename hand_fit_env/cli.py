"""The ``hand-fit`` command."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np


def _demo(args: argparse.Namespace) -> int:
    import cv2
    import gymnasium as gym

    import hand_fit_env  # noqa: F401
    import optimizers
    from hand_fit_env.camera import Camera
    from hand_fit_env.drawing import side_by_side

    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    env = gym.make("HandFit-v0", camera=Camera().scaled(args.scale), tessellation=(12, 6))
    try:
        hand = env.unwrapped
        frames = min(args.frames, hand.num_frames)
        print(f"paper-synthetic: tracking frames 0-{frames - 1} of {hand.num_frames} at "
              f"{hand.camera.width}x{hand.camera.height} with {args.method!r}, "
              f"{args.evaluations_per_frame} evaluations per frame, from frame 0's ground truth")
        result = optimizers.track(env, optimizers.make(args.method), args.evaluations_per_frame, seed=0,
                                  max_frames=frames)
        for t in range(frames):
            print(f"frame {t:3d}: E = {result.matching_errors[t]:.3f}  "
                  f"joint-angle error = {result.joint_angle_errors[t]:.2f} deg")
        shown = np.linspace(0, frames - 1, min(4, frames)).round().astype(int)
        rows = [side_by_side(hand.observed_frame(t), hand.render_pose(result.estimates[t]), label=f"frame {t}")
                for t in sorted(set(shown.tolist()))]
        image = np.concatenate(rows, axis=0)
        if not cv2.imwrite(str(out), image[..., ::-1]):
            print(f"error: could not write {out}", file=sys.stderr)
            return 1
        print(f"wrote {out} ({image.shape[1]}x{image.shape[0]}): observed depth | estimate | overlay")
        return 0
    finally:
        env.close()


def _check_scale(parser: argparse.ArgumentParser, scale: float) -> None:
    from hand_fit_env.camera import Camera

    try:
        Camera().scaled(scale)
    except ValueError as exc:
        parser.error(f"--scale {scale}: {exc}")


def main(argv: list[str] | None = None) -> int:
    os.environ.setdefault("MUJOCO_GL", "egl")
    from hand_fit_env.benchmarks import bench as bench_benchmark
    from hand_fit_env.benchmarks import speed as speed_benchmark

    parser = argparse.ArgumentParser(prog="hand-fit", description="hand-fit-env: hand tracking from depth")
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help="track the start of the paper sequence and write a PNG of the result")
    demo.add_argument("--out", default="hand-fit-demo.png", help="PNG to write")
    demo.add_argument("--frames", type=int, default=10, help="frames to track (4 of them are pictured)")
    demo.add_argument("--method", default="psopf", help="optimizer name (see optimizers.available())")
    demo.add_argument("--evaluations-per-frame", type=int, default=1800)
    demo.add_argument("--scale", type=float, default=0.5, help="image scale of the 640x480 Kinect camera")

    speed = sub.add_parser("speed", help="measure evaluate() throughput")
    speed_benchmark.add_arguments(speed)
    bench = sub.add_parser("bench", help="compare search methods over seeds and budgets; Table 1, summaries, plots",
                           description=bench_benchmark.__doc__.split("\n\n")[0])
    bench_benchmark.add_arguments(bench)
    args = parser.parse_args(argv)
    _check_scale({"demo": demo, "speed": speed, "bench": bench}[args.command], args.scale)
    if args.command == "bench":
        return bench_benchmark.run(bench, args)
    if args.command == "demo":
        import optimizers

        if args.frames < 1 or args.evaluations_per_frame < 1:
            parser.error("--frames and --evaluations-per-frame must be >= 1")
        if args.method not in optimizers.available():
            parser.error(f"unknown method {args.method!r}; available: {', '.join(optimizers.available())}")
        return _demo(args)
    if args.command == "speed":
        return speed_benchmark.run(speed, args)
    return 2


if __name__ == "__main__":
    raise SystemExit(main())
