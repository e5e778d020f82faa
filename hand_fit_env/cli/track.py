"""``hand-fit track``, ``demo`` (a preset of track) and ``show``: parse, build, translate errors."""

from __future__ import annotations

import argparse
import logging
import signal
import sys
import threading
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from hand_fit_env.cli.options import (
    add_env_options,
    add_method_param_option,
    check_scale_applies,
    default_scale,
    env_settings,
    method_params,
    non_negative_int,
    parse_int_list,
    parse_scale,
    positive_int,
)
from hand_fit_env.files import ResultWriteError
from hand_fit_env.model import HandModel
from hand_fit_env.render import BACKENDS
from hand_fit_env.runs import default_strip_frames, show_run, write_run
from hand_fit_env.sequences import MaskError, SequenceFileError, absolute_sequence_name
from hand_fit_env.settings import CLI_DEFAULTS, EnvSettings
from hand_fit_env.tracking import STARTS, track
from optimizers.tracking import TrackInterrupted

logger = logging.getLogger(__name__)

SEQUENCE_HELP = ("a suite name (paper-synthetic, fast-motion, wrist-turn, crossing-fingers, each also as "
                 "<name>@shape<k> drawn by member k of the shape population, with scene parts +arm, +body[<mm>], "
                 "+table and an event +jump or +leave, and ending -noisy (Kinect v1), -tof or -stereo), "
                 "a PNG folder, a .npy/.npz file, or nyu:FOLDER")


def add_track(command) -> argparse.ArgumentParser:
    track = command("track", run_track, help="track one sequence (a name or a recording) and write estimates, "
                                            "errors, a video and a picture strip")
    track.add_argument("--sequence", default="paper-synthetic", help=SEQUENCE_HELP)
    track.add_argument("--method", default="psopf", help="optimizer name (see hand-fit bench --list)")
    add_method_param_option(track)
    track.add_argument("--evaluations-per-frame", type=positive_int, default=1800,
                       help="matching-error evaluations per frame (the search budget)")
    track.add_argument("--seed", type=non_negative_int, default=0, help="seed of the method and of sensor noise")
    track.add_argument("--frames", type=positive_int, default=None, help="track only the first N frames (default: all)")
    track.add_argument("--reinitialise", default="auto", choices=("auto", "on", "off"),
                       help="re-initialise a lost track from the observed blob (auto: on for recordings and "
                            "sequences with a scene or a jump)")
    track.add_argument("--start", default="auto", choices=STARTS,
                       help="the first frame's start: auto (the ground truth where known, else a coarse search "
                            "from the depth centroid) or keypoints (the pose fitted to frame 0's annotated "
                            "keypoints, as the field's trackers start on a dataset)")
    track.add_argument("--strip-frames", type=parse_int_list, default=None,
                       help="frames pictured in strip.png (default: 4 spread over the run)")
    track.add_argument("--no-video", action="store_true", help="skip the video")
    track.add_argument("--quiet", action="store_true", help="print nothing but the summary, warnings and errors")
    track.add_argument("--out", default="run", help="run folder to write")
    add_env_options(track)
    return track


def add_demo(command, track: argparse.ArgumentParser) -> None:
    demo = command("demo", run_demo, help="track the start of the paper sequence: a preset of track",
                   description="hand-fit track with presets: the first frames of paper-synthetic, no video; "
                               "writes a run folder with strip.png (hand-fit show draws it again).")
    demo.add_argument("--out", default="hand-fit-demo", help="run folder to write (strip.png, errors.csv, ...)")
    demo.add_argument("--frames", type=positive_int, default=10,
                      help="frames to track, at most the sequence's 150 (4 of them are pictured)")
    demo.add_argument("--method", default="psopf", help="optimizer name (see hand-fit bench --list)")
    demo.add_argument("--evaluations-per-frame", type=positive_int, default=1800,
                      help="matching-error evaluations per frame (the search budget)")
    demo.add_argument("--scale", type=parse_scale, default=default_scale(), help="image scale of the 640x480 Kinect "
                      "camera")
    demo.add_argument("--backend", default=CLI_DEFAULTS.backend, choices=BACKENDS,
                      help="renderer: egl (the reference) or raycast (much faster on a CPU)")
    demo.add_argument("--quiet", action="store_true", help="print nothing but the summary, warnings and errors")
    demo.set_defaults(track_parser=track)


def add_show(command) -> None:
    show = command("show", run_show, help="draw a saved run (video and strip) again without tracking")
    show.add_argument("run", help="a folder written by hand-fit track")
    show.add_argument("--out", default=None, help="folder for the pictures (default: the run folder)")
    show.add_argument("--strip-frames", type=parse_int_list, default=None,
                      help="frames pictured in strip.png (default: 4 spread over the run)")
    show.add_argument("--no-video", action="store_true", help="skip the video")


def run_demo(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    """``hand-fit track`` with the demo's presets: the first frames of paper-synthetic, no video."""
    preset = args.track_parser.parse_args([])
    for name in ("out", "frames", "method", "evaluations_per_frame", "scale", "backend", "quiet"):
        setattr(preset, name, getattr(args, name))
    preset.no_video = True
    if args.frames > 150:
        parser.error(f"--frames {args.frames}: paper-synthetic has only 150 frames")
    return run_track(parser, preset)


def make_optimizer(parser: argparse.ArgumentParser, method: str, params: dict):
    """``optimizers.make(method, **params)``, or ``parser.error`` saying why not."""
    import optimizers

    if not optimizers.is_known(method):
        names = optimizers.available() + [f"{prefix}:<name>" for prefix in optimizers.families()]
        parser.error(f"unknown method {method!r}; available: {', '.join(names)}")
    try:
        return optimizers.make(method, **params)
    except ImportError as exc:
        parser.error(f"--method {method}: {exc}")
    except (TypeError, ValueError) as exc:
        parser.error(f"--method {method} with --method-param {params}: {exc}")


def _frames_to_track(parser: argparse.ArgumentParser, args: argparse.Namespace, sequence) -> tuple[int, list[int]]:
    if args.frames is not None and args.frames > len(sequence):
        parser.error(f"--frames {args.frames}: sequence {sequence.name} has only {len(sequence)} frames")
    frames = args.frames or len(sequence)
    strip = args.strip_frames if args.strip_frames is not None else default_strip_frames(frames)
    if not strip or any(not 0 <= t < frames for t in strip):
        parser.error(f"--strip-frames must be frame numbers in 0..{frames - 1}, got {strip}")
    return frames, strip


@contextmanager
def _interrupts_held():
    """Within the block, SIGINT is noted, not raised (the list it yields gets the signal); the handler before
    is restored after. In a thread other than the main one (where handlers cannot be set) nothing is held."""
    held: list[int] = []
    if threading.current_thread() is not threading.main_thread():
        yield held
        return
    before = signal.signal(signal.SIGINT, lambda number, frame: held.append(number))
    try:
        yield held
    finally:
        signal.signal(signal.SIGINT, before)


def _job_record(args: argparse.Namespace, params: dict, settings: EnvSettings, frames: int, base) -> dict:
    """The run as a bench job's record (:meth:`BenchJob.config`): the same format as a bench job file."""
    from hand_fit_env.benchmarks.jobs import BenchJob, method_digest, sequence_digest

    job = BenchJob(args.method, args.seed, args.evaluations_per_frame, settings, frames, params,
                   reinitialise=args.reinitialise, start=args.start,
                   content={"sequence": sequence_digest(base.sequence), "method": method_digest(args.method, params)})
    return job.config()


def run_track(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    import optimizers

    try:
        params = method_params(args.method_param)
        # a recording by absolute path, so that hand-fit show works from any folder
        settings = env_settings(args, absolute_sequence_name(args.sequence))  # checked as it is made
    except ValueError as exc:
        parser.error(str(exc))
    optimizer = make_optimizer(parser, args.method, params)
    try:
        sequence = settings.load_sequence(HandModel(settings.model_path, settings.shape))
    except MaskError as exc:
        parser.error(f"--mask {args.mask}: {exc}")
    except (ValueError, OSError) as exc:
        parser.error(f"--sequence {args.sequence}: {exc}")
    try:
        check_scale_applies(args, sequence)
    except ValueError as exc:
        parser.error(str(exc))
    settings = settings.for_sequence(sequence)
    frames, strip = _frames_to_track(parser, args, sequence)
    model = HandModel(settings.model_path, settings.shape)
    try:
        optimizers.check_budget(lambda: make_optimizer(parser, args.method, params), optimizers.SearchSpace.of(model),
                                args.evaluations_per_frame, model.rest_pose)
    except ValueError as exc:
        parser.error(f"--evaluations-per-frame {args.evaluations_per_frame}: {exc}")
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
           "evaluations_per_frame": args.evaluations_per_frame, "frames": frames, "reinitialise": args.reinitialise,
           "start": args.start}
    try:
        base = env.unwrapped
        logger.info(f"{base.sequence.name}: tracking {frames} of {base.num_frames} frames at {base.camera.width}x"
                    f"{base.camera.height} with {args.method!r}, {args.evaluations_per_frame} evaluations per frame, "
                    f"seed {args.seed}")
        reinitialise = {"auto": "auto", "on": True, "off": False}[args.reinitialise]
        done = [0]
        try:
            result = track(env, optimizer, args.evaluations_per_frame, seed=args.seed, max_frames=frames,
                           reinitialise=reinitialise, start=args.start,
                           progress=lambda k, _: done.__setitem__(0, k))
        except TrackInterrupted as exc:  # the frames tracked so far become a run of their own, written whole
            return _write_interrupted(out, env, exc, settings.to_json() | run, args, params, settings, strip, frames)
        except KeyboardInterrupt:
            print(f"\ninterrupted after {done[0]} of {frames} frames; nothing was written to {out} (no frame was "
                  "finished): run the same command again", file=sys.stderr)
            return 130
        except SequenceFileError as exc:  # a frame read on demand turned out damaged
            parser.exit(2, f"{parser.prog}: error: --sequence {args.sequence}: {exc} (after {done[0]} of {frames} "
                           f"frames; nothing was written to {out})\n")
        pixels = _observed_pixels(base, result.num_frames)
        with _interrupts_held() as held:  # a Ctrl-C while the files are written waits for the last one
            written = write_run(out, env, result, settings.to_json() | run, strip, video=not args.no_video,
                                observed_pixels=pixels, record=_job_record(args, params, settings, frames, base))
        if held:
            print(f"\ninterrupted; the run was written whole to {out} first", file=sys.stderr)
            return 130
    except OSError as exc:  # a full disk, a folder gone: the run is lost, say where and why
        parser.exit(1, f"{parser.prog}: error: {ResultWriteError(out, exc)}\n")
    finally:
        env.close()
    print(", ".join(f"{k} = {v:.3f}" for k, v in result.summary().items()))
    empty = [t for t, n in enumerate(pixels) if n == 0]
    if empty:
        logger.warning(f"no hand seen in frames {empty} (observed_pixels = 0 in errors.csv)")
    logger.info(f"wrote {', '.join(p.name for p in written)} in {out}")
    return 0


def _write_interrupted(out: Path, env, interrupted: TrackInterrupted, run: dict, args: argparse.Namespace,
                       params: dict, settings: EnvSettings, strip: list[int], frames: int) -> int:
    """A Ctrl-C during tracking: the frames committed before it written as a run of that many frames (its
    record is that of ``--frames k``, the same estimates), without a video; exit 130."""
    result = interrupted.result
    done = result.num_frames
    base = env.unwrapped
    kept = [t for t in strip if t < done] or default_strip_frames(done)
    pixels = _observed_pixels(base, done)
    with _interrupts_held():
        write_run(out, env, result, run | {"frames": done, "interrupted": {"frames_asked": frames}}, kept,
                  video=False, observed_pixels=pixels, record=_job_record(args, params, settings, done, base))
    print(f"\ninterrupted after {done} of {frames} frames; those {done} frames were written whole to {out} (a run "
          f"of --frames {done}, no video): run the command again for all {frames}", file=sys.stderr)
    return 130


def _observed_pixels(base, frames: int) -> list[int]:
    """The observed hand pixels of each of the first ``frames`` frames (``errors.csv``'s ``observed_pixels``)."""
    return [int(np.count_nonzero(base.observed_frame(t))) for t in range(frames)]


def run_show(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    try:
        written = show_run(Path(args.run), Path(args.out) if args.out else None, args.strip_frames,
                           video=not args.no_video)
    except (FileNotFoundError, ValueError) as exc:
        parser.error(str(exc))
    logger.info(f"wrote {', '.join(str(p) for p in written)}")
    return 0
