"""The ``hand-fit`` command: ``demo``, ``track``, ``show``, ``bench`` and ``speed``."""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
from pathlib import Path

import numpy as np


def _demo(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    """``hand-fit track`` with the demo's presets: the first frames of paper-synthetic, no video."""
    preset = args.track_parser.parse_args([])
    for name in ("out", "frames", "method", "evaluations_per_frame", "scale", "backend"):
        setattr(preset, name, getattr(args, name))
    preset.no_video, preset.segment_band_mm = True, "auto"
    if args.frames > 150:
        parser.error(f"--frames {args.frames}: paper-synthetic has only 150 frames")
    return _track(parser, preset)


def _check_method(parser: argparse.ArgumentParser, method: str) -> None:
    import optimizers

    if not optimizers.is_known(method):
        names = optimizers.available() + [f"{prefix}:<name>" for prefix in optimizers.families()]
        parser.error(f"unknown method {method!r}; available: {', '.join(names)}")


def _make_optimizer(parser: argparse.ArgumentParser, method: str, params: dict):
    import optimizers

    try:
        return optimizers.make(method, **params)
    except ImportError as exc:
        parser.error(f"--method {method}: {exc}")
    except (TypeError, ValueError) as exc:
        parser.error(f"--method {method} with --method-param {params}: {exc}")


def _track(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    import optimizers  # noqa: F401  (registers the built-in methods)
    from hand_fit_env.benchmarks import check_threads_option, method_params
    from hand_fit_env.model import HandModel
    from hand_fit_env.runs import MaskError, default_strip_frames, write_run
    from hand_fit_env.sequences import absolute_sequence_name
    from hand_fit_env.settings import EnvSettings

    _check_method(parser, args.method)
    try:
        params = method_params(args.method_param)
    except ValueError as exc:
        parser.error(str(exc))
    optimizer = _make_optimizer(parser, args.method, params)
    if not args.max_depth_mm > 0:
        parser.error(f"--max-depth-mm must be > 0, got {args.max_depth_mm}")
    check_threads_option(parser, args.threads, args.backend)
    settings = EnvSettings(
        sequence=absolute_sequence_name(args.sequence),  # so that hand-fit show works from any folder
        scale=args.scale, backend=args.backend,
        tessellation=args.tessellation if args.backend == "egl" else None,  # warp, raycast: exact primitives
        threads=args.threads, eval_workers=args.eval_workers, segment_band_mm=args.segment_band_mm,
        max_depth_mm=args.max_depth_mm, depth_scale=args.depth_scale,
        mask=str(Path(args.mask).resolve()) if args.mask else None)
    try:
        sequence = settings.load_sequence(HandModel())
    except MaskError as exc:
        parser.error(f"--mask {args.mask}: {exc}")
    except (ValueError, OSError) as exc:
        parser.error(f"--sequence {args.sequence}: {exc}")
    if sequence.camera is not None:
        settings = dataclasses.replace(settings, scale=None)  # a recording brings its own camera
    if args.frames is not None and args.frames > len(sequence):
        parser.error(f"--frames {args.frames}: sequence {sequence.name} has only {len(sequence)} frames")
    frames = args.frames or len(sequence)
    strip = args.strip_frames if args.strip_frames is not None else default_strip_frames(frames)
    if not strip or any(not 0 <= t < frames for t in strip):
        parser.error(f"--strip-frames must be frame numbers in 0..{frames - 1}, got {strip}")
    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        parser.error(f"--out {args.out}: {exc}")
    try:
        env = settings.make_env(sequence)
    except ValueError as exc:
        parser.error(str(exc))
    run = {"method": args.method, "method_params": params, "seed": args.seed,
           "evaluations_per_frame": args.evaluations_per_frame, "frames": frames}
    try:
        base = env.unwrapped
        print(f"{base.sequence.name}: tracking {frames} of {base.num_frames} frames at "
              f"{base.camera.width}x{base.camera.height} with {args.method!r}, {args.evaluations_per_frame} "
              f"evaluations per frame, seed {args.seed}", file=sys.stderr)
        result = optimizers.track(env, optimizer, args.evaluations_per_frame, seed=args.seed, max_frames=frames,
                                  progress=not args.quiet)
        pixels = [int(np.count_nonzero(base.observed_frame(t))) for t in range(result.num_frames)]
        written = write_run(out, env, result, settings.to_json() | run, strip, video=not args.no_video,
                            observed_pixels=pixels)
    finally:
        env.close()
    summary = result.summary()
    print(", ".join(f"{k} = {v:.3f}" for k, v in summary.items()))
    empty = [t for t, n in enumerate(pixels) if n == 0]
    if empty:
        print(f"warning: no hand seen in frames {empty} (observed_pixels = 0 in errors.csv)", file=sys.stderr)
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


def _bench(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    from hand_fit_env.benchmarks import bench

    return bench.run(parser, args)


def _speed(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    from hand_fit_env.benchmarks import speed

    return speed.run(parser, args)


def _check_scale(parser: argparse.ArgumentParser, scale: float) -> None:
    from hand_fit_env.camera import Camera

    try:
        Camera().scaled(scale)
    except ValueError as exc:
        parser.error(f"--scale {scale}: {exc}")


def _plain(text: str) -> str:
    """A docstring line for the terminal: no reStructuredText literals."""
    return text.replace("``", "")


def build_parser() -> argparse.ArgumentParser:
    """The ``hand-fit`` parser; each subcommand's ``func(parser, args)`` is in its defaults."""
    from hand_fit_env.benchmarks import (
        HelpFormatter,
        non_negative_int,
        parse_int_list,
        parse_method_param,
        parse_tessellation,
        positive_int,
    )
    from hand_fit_env.benchmarks import bench as bench_benchmark
    from hand_fit_env.benchmarks import speed as speed_benchmark
    from hand_fit_env.render import BACKENDS

    parser = argparse.ArgumentParser(prog="hand-fit", description="hand-fit-env: hand tracking from depth",
                                     formatter_class=HelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)

    def command(name: str, func, **kwargs) -> argparse.ArgumentParser:
        child = sub.add_parser(name, formatter_class=HelpFormatter, **kwargs)
        child.set_defaults(func=func, command_parser=child)
        return child

    demo = command("demo", _demo, help="track the start of the paper sequence: a preset of track",
                   description="hand-fit track with presets: the first frames of paper-synthetic, no video; "
                               "writes a run folder with strip.png (hand-fit show draws it again).")
    demo.add_argument("--out", default="hand-fit-demo", help="run folder to write (strip.png, errors.csv, ...)")
    demo.add_argument("--frames", type=positive_int, default=10,
                      help="frames to track, at most the sequence's 150 (4 of them are pictured)")
    demo.add_argument("--method", default="psopf", help="optimizer name (see hand-fit bench --list)")
    demo.add_argument("--evaluations-per-frame", type=positive_int, default=1800,
                      help="matching-error evaluations per frame (the search budget)")
    demo.add_argument("--scale", type=float, default=0.5, help="image scale of the 640x480 Kinect camera")
    demo.add_argument("--backend", default="egl", choices=BACKENDS,
                      help="renderer: egl (the reference) or raycast (much faster on a CPU)")

    speed = command("speed", _speed, help="measure evaluate() throughput",
                    description=_plain(speed_benchmark.__doc__.split("\n\n")[0]))
    speed_benchmark.add_arguments(speed)
    bench = command("bench", _bench, help="compare search methods over seeds and budgets; Table 1, summaries, plots",
                    description=_plain(bench_benchmark.__doc__.split("\n\n")[0]))
    bench_benchmark.add_arguments(bench)

    track = command("track", _track, help="track one sequence (a name or a recording) and write estimates, "
                                          "errors, a video and a picture strip")
    track.add_argument("--sequence", default="paper-synthetic",
                       help="a suite name (paper-synthetic, fast-motion, wrist-turn, crossing-fingers, each also "
                            "with -noisy), a PNG folder, a .npy/.npz file, or nyu:FOLDER")
    track.add_argument("--method", default="psopf", help="optimizer name (see hand-fit bench --list)")
    track.add_argument("--method-param", type=parse_method_param, action="append", default=None,
                       metavar="NAME=VALUE",
                       help="keyword argument for the method, e.g. particles=30 (JSON values); repeatable "
                            "(default: none, the method's defaults)")
    track.add_argument("--evaluations-per-frame", type=positive_int, default=1800,
                       help="matching-error evaluations per frame (the search budget)")
    track.add_argument("--seed", type=non_negative_int, default=0, help="seed of the method and of sensor noise")
    track.add_argument("--frames", type=positive_int, default=None,
                       help="track only the first N frames (default: all)")
    track.add_argument("--scale", type=float, default=0.5,
                       help="image scale of the 640x480 Kinect camera for synthetic sequences (recordings keep "
                            "their own camera)")
    track.add_argument("--tessellation", type=parse_tessellation, default=(12, 6),
                       help="egl only: primitive meshes SLICESxSTACKS, or 'default' for MuJoCo's 28x16 "
                            "(default: 12x6)")
    track.add_argument("--depth-scale", type=float, default=None,
                       help="recordings only: millimetres per stored depth unit, e.g. 1000 for depth in metres "
                            "(default: the recording's intrinsics.json value, else 1)")
    track.add_argument("--max-depth-mm", type=float, default=2000.0,
                       help="observed pixels farther than this are no data")
    track.add_argument("--segment-band-mm", type=float, default=None,
                       help="the hand's depth band behind its nearest pixel, for segmenting recordings "
                            "(default: 150 for recordings; synthetic frames are not segmented)")
    track.add_argument("--mask", default=None, metavar="FILE",
                       help="recordings only: where the hand may be, an (H, W) or (T, H, W) .npy or an 8-bit PNG "
                            "(non-zero = allowed) (default: no mask)")
    track.add_argument("--backend", default="egl", choices=BACKENDS,
                       help="renderer: egl (MuJoCo's OpenGL renderer, the reference), warp (the [warp] extra) or "
                            "raycast (analytic ray casting, the [raycast] extra; much the fastest on a CPU)")
    track.add_argument("--threads", type=positive_int, default=None,
                       help="raycast only: threads per evaluation process (default: all cores)")
    track.add_argument("--eval-workers", type=positive_int, default=1,
                       help="processes that score each batch, each with its own renderer")
    track.add_argument("--strip-frames", type=parse_int_list, default=None,
                       help="frames pictured in strip.png (default: 4 spread over the run)")
    track.add_argument("--no-video", action="store_true", help="skip the video")
    track.add_argument("--quiet", action="store_true", help="no per-frame progress")
    track.add_argument("--out", default="run", help="run folder to write")

    demo.set_defaults(track_parser=track)
    show = command("show", _show, help="draw a saved run (video and strip) again without tracking")
    show.add_argument("run", help="a folder written by hand-fit track")
    show.add_argument("--out", default=None, help="folder for the pictures (default: the run folder)")
    show.add_argument("--strip-frames", type=parse_int_list, default=None,
                      help="frames pictured in strip.png (default: 4 spread over the run)")
    show.add_argument("--no-video", action="store_true", help="skip the video")
    return parser


def main(argv: list[str] | None = None) -> int:
    os.environ.setdefault("MUJOCO_GL", "egl")
    parser = build_parser()
    args = parser.parse_args(argv)
    command_parser = args.command_parser
    if hasattr(args, "scale"):
        _check_scale(command_parser, args.scale)
    if getattr(args, "segment_band_mm", "unset") is None:
        args.segment_band_mm = "auto"
    try:
        return args.func(command_parser, args)
    except BrokenPipeError:  # the reader went away (e.g. `hand-fit bench --list ng | head`): stop quietly
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 1


if __name__ == "__main__":
    raise SystemExit(main())
