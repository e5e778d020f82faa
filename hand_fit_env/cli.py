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
    from hand_fit_env.camera import Camera

    out = Path(args.out)
    if out.parent and not out.parent.exists():
        out.parent.mkdir(parents=True, exist_ok=True)
    env = gym.make("HandFit-v0", camera=Camera().scaled(args.scale), render_mode="rgb_array")
    try:
        hand = env.unwrapped
        env.reset(seed=0)
        truth = hand.sequence.ground_truth
        stride = max(1, len(truth) // args.frames)
        rows = []
        print(f"paper-synthetic: {len(truth)} frames at {hand.camera.width}x{hand.camera.height}")
        print("no optimizer is bundled yet: committing the ground truth and scoring a perturbed pose too")
        for t in range(len(truth)):
            if t % stride == 0 and len(rows) < args.frames:
                wrong = truth[t].copy()
                wrong[hand.model.index("index_mcp_flex")] += 10.0
                wrong = np.clip(wrong, hand.model.lower, hand.model.upper)
                e_true, e_wrong = hand.evaluate(np.stack([truth[t], wrong]))
                print(f"frame {t:3d}: E(ground truth) = {e_true:.4f}   E(index MCP +10 deg) = {e_wrong:.4f}")
            _, _, terminated, _, _ = env.step(truth[t])
            if t % stride == 0 and len(rows) < args.frames:
                rows.append(_frame_picture(hand, truth[t], t))
            if terminated:
                break
        image = np.concatenate(rows, axis=0)
        if not cv2.imwrite(str(out), image[..., ::-1]):
            print(f"error: could not write {out}", file=sys.stderr)
            return 1
        print(f"wrote {out} ({image.shape[1]}x{image.shape[0]})")
        return 0
    finally:
        env.close()


def _frame_picture(hand, pose: np.ndarray, t: int) -> np.ndarray:
    from hand_fit_env.drawing import side_by_side

    observed = hand.sequence.observed_depth(t, hand._evaluator.draw_observation)
    rendered = hand._renderer.render(pose[None, :])[0]
    return side_by_side(observed, rendered, label=f"frame {t}")


def main(argv: list[str] | None = None) -> int:
    os.environ.setdefault("MUJOCO_GL", "egl")
    parser = argparse.ArgumentParser(prog="hand-fit", description="hand-fit-env: hand tracking from depth")
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help="render the paper sequence, score poses, write a PNG")
    demo.add_argument("--out", default="hand-fit-demo.png", help="PNG to write")
    demo.add_argument("--frames", type=int, default=4, help="frames shown in the picture")
    demo.add_argument("--scale", type=float, default=0.5, help="image scale of the 640x480 Kinect camera")
    from hand_fit_env.benchmarks import speed as speed_benchmark
    from hand_fit_env.benchmarks import table1

    speed = sub.add_parser("speed", help="measure evaluate() throughput")
    speed_benchmark.add_arguments(speed)
    track = sub.add_parser("track", help="track paper-synthetic with several methods and seeds; print Table 1")
    table1.add_arguments(track)
    args = parser.parse_args(argv)
    if args.command == "track":
        return table1.run(track, args)
    if args.command == "demo":
        if args.frames < 1:
            parser.error("--frames must be >= 1")
        return _demo(args)
    if args.command == "speed":
        return speed_benchmark.run(speed, args)
    return 2


if __name__ == "__main__":
    raise SystemExit(main())
