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
    from hand_fit_env.runs import default_strip_frames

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
        rows = [side_by_side(hand.observed_frame(t), hand.render_pose(result.estimates[t]), label=f"frame {t}")
                for t in default_strip_frames(frames)]
        image = np.concatenate(rows, axis=0)
        if not cv2.imwrite(str(out), image[..., ::-1]):
            print(f"error: could not write {out}", file=sys.stderr)
            return 1
        print(f"wrote {out} ({image.shape[1]}x{image.shape[0]}): observed depth | estimate | overlay")
        return 0
    finally:
        env.close()


def _track(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    import optimizers
    from hand_fit_env.benchmarks import check_threads_option
    from hand_fit_env.model import HandModel
    from hand_fit_env.runs import default_strip_frames, make_env, write_run
    from hand_fit_env.sequences import make_sequence

    if args.method not in optimizers.available():
        parser.error(f"unknown method {args.method!r}; available: {', '.join(optimizers.available())}")
    if args.evaluations_per_frame < 1 or (args.frames is not None and args.frames < 1):
        parser.error("--evaluations-per-frame and --frames must be >= 1")
    try:
        sequence = make_sequence(args.sequence, HandModel())
    except (ValueError, OSError) as exc:
        parser.error(f"--sequence {args.sequence}: {exc}")
    frames = min(args.frames or len(sequence), len(sequence))
    strip = args.strip_frames if args.strip_frames is not None else default_strip_frames(frames)
    if not strip or any(not 0 <= t < frames for t in strip):
        parser.error(f"--strip-frames must be frame numbers in 0..{frames - 1}, got {strip}")
    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        parser.error(f"--out {args.out}: {exc}")
    if args.backend != "egl":
        args.tessellation = None  # warp and raycast trace exact primitives
    if args.eval_workers < 1:
        parser.error("--eval-workers must be >= 1")
    check_threads_option(parser, args.threads, args.backend)
    settings = {"sequence": args.sequence, "scale": args.scale, "tessellation": args.tessellation,
                "backend": args.backend, "threads": args.threads, "eval_workers": args.eval_workers,
                "segment_band_mm": args.segment_band_mm, "method": args.method, "seed": args.seed,
                "evaluations_per_frame": args.evaluations_per_frame, "frames": frames}
    try:
        env = make_env(settings, sequence)
    except ValueError as exc:
        parser.error(str(exc))
    try:
        hand = env.unwrapped
        print(f"{hand.sequence.name}: tracking {frames} of {hand.num_frames} frames at "
              f"{hand.camera.width}x{hand.camera.height} with {args.method!r}, {args.evaluations_per_frame} "
              f"evaluations per frame, seed {args.seed}", file=sys.stderr)
        result = optimizers.track(env, optimizers.make(args.method), args.evaluations_per_frame, seed=args.seed,
                                  max_frames=frames, progress=not args.quiet)
        pixels = [int(np.count_nonzero(hand.observed_frame(t))) for t in range(result.num_frames)]
        written = write_run(out, env, result, settings, strip, video=not args.no_video, observed_pixels=pixels)
    finally:
        env.close()
    summary = result.summary()
    print(", ".join(f"{k} = {v:.3f}" for k, v in summary.items()))
    empty = [t for t, n in enumerate(pixels) if n == 0]
    if empty:
        print(f"warning: no hand in the depth band in frames {empty} (observed_pixels = 0 in errors.csv)",
              file=sys.stderr)
    print(f"wrote {', '.join(p.name for p in written)} in {out}", file=sys.stderr)
    return 0


def _show(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    from hand_fit_env.runs import show_run

    try:
        written = show_run(Path(args.run), Path(args.out) if args.out else None, args.strip_frames,
                           video=not args.no_video)
    except (FileNotFoundError, ValueError) as exc:
        parser.error(str(exc))
    print(f"wrote {', '.join(str(p) for p in written)}", file=sys.stderr)
    return 0


def _check_scale(parser: argparse.ArgumentParser, scale: float) -> None:
    from hand_fit_env.camera import Camera

    try:
        Camera().scaled(scale)
    except ValueError as exc:
        parser.error(f"--scale {scale}: {exc}")


def main(argv: list[str] | None = None) -> int:
    os.environ.setdefault("MUJOCO_GL", "egl")
    from hand_fit_env.benchmarks import bench as bench_benchmark
    from hand_fit_env.benchmarks import parse_int_list, parse_tessellation
    from hand_fit_env.benchmarks import speed as speed_benchmark
    from hand_fit_env.render import BACKENDS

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
    track = sub.add_parser("track", help="track one sequence (a name or a recording) and write estimates, "
                                         "errors, a video and a picture strip")
    track.add_argument("--sequence", default="paper-synthetic",
                       help="paper-synthetic, paper-synthetic-noisy, a PNG folder, a .npy/.npz file, or nyu:FOLDER")
    track.add_argument("--method", default="psopf", help="optimizer name (see hand-fit bench --list)")
    track.add_argument("--evaluations-per-frame", type=int, default=1800)
    track.add_argument("--seed", type=int, default=0)
    track.add_argument("--frames", type=int, default=None, help="track only the first N frames")
    track.add_argument("--scale", type=float, default=0.5, help="image scale for synthetic sequences")
    track.add_argument("--tessellation", type=parse_tessellation, default=(12, 6),
                       help="primitive meshes SLICESxSTACKS, or 'default'")
    track.add_argument("--segment-band-mm", type=float, default=None,
                       help="hand depth band for recorded frames (default: 150 for recordings, none for synthetic)")
    track.add_argument("--backend", default="egl", choices=BACKENDS,
                       help="renderer: egl (MuJoCo's OpenGL renderer, the reference), warp (the [warp] extra) or "
                            "raycast (analytic ray casting, the [raycast] extra; much the fastest on a CPU) "
                            "(default: egl)")
    track.add_argument("--threads", type=int, default=None,
                       help="raycast only: threads per evaluation process (default: all cores)")
    track.add_argument("--eval-workers", type=int, default=1,
                       help="processes that score each batch, each with its own renderer")
    track.add_argument("--strip-frames", type=parse_int_list, default=None, help="frames in strip.png (default: 4)")
    track.add_argument("--no-video", action="store_true", help="skip the video")
    track.add_argument("--quiet", action="store_true", help="no per-frame progress")
    track.add_argument("--out", default="run", help="run folder to write")
    show = sub.add_parser("show", help="draw a saved run (video and strip) again without tracking")
    show.add_argument("run", help="a folder written by hand-fit track")
    show.add_argument("--out", default=None, help="folder for the pictures (default: the run folder)")
    show.add_argument("--strip-frames", type=parse_int_list, default=None)
    show.add_argument("--no-video", action="store_true")
    args = parser.parse_args(argv)
    if args.command in ("demo", "speed", "bench", "track"):
        _check_scale({"demo": demo, "speed": speed, "bench": bench, "track": track}[args.command], args.scale)
    if args.command == "bench":
        return bench_benchmark.run(bench, args)
    if args.command == "track":
        if args.segment_band_mm is None:
            args.segment_band_mm = "auto"
        return _track(track, args)
    if args.command == "show":
        return _show(show, args)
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
