"""``hand-fit calibrate``: estimate the hand's shape from a few frames (:func:`hand_fit_env.calibration.calibrate`)
and write it as a shape file for ``--shape``."""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

import numpy as np

from hand_fit_env.calibration import DEFAULT_FRAMES, DEFAULT_SPAN, DEFAULT_SWEEPS, calibrate
from hand_fit_env.cli.options import add_env_options, check_scale_applies, env_settings, non_negative_int, positive_int
from hand_fit_env.cli.track import SEQUENCE_HELP
from hand_fit_env.files import writable_folder
from hand_fit_env.model import HandModel
from hand_fit_env.sequences import MaskError, absolute_sequence_name
from hand_fit_env.settings import CLI_DEFAULTS

logger = logging.getLogger(__name__)

#: calibration scores thousands of candidate shapes: the ray caster is its default backend
CALIBRATE_DEFAULTS = CLI_DEFAULTS.replace(backend="raycast", tessellation=None)


def add_calibrate(command) -> None:
    parser = command("calibrate", run_calibrate, help="estimate the hand's shape from a few frames; writes a "
                                                      "shape file for --shape",
                     description="Estimate the hand's shape (segment lengths, finger widths, palm, thumb base) with "
                                 "the poses from a few frames of a sequence, on the tracking objective E; writes it "
                                 "as JSON for --shape (docs/calibration.md).")
    parser.add_argument("--sequence", default="paper-synthetic", help=SEQUENCE_HELP)
    parser.add_argument("--frames", type=positive_int, default=DEFAULT_FRAMES,
                        help="frames used, spread over the first --span frames")
    parser.add_argument("--span", type=positive_int, default=DEFAULT_SPAN,
                        help="the frames are chosen among the first this many")
    parser.add_argument("--sweeps", type=positive_int, default=DEFAULT_SWEEPS, help="sweeps of the shape search")
    parser.add_argument("--evaluations-per-frame", type=positive_int, default=1800,
                        help="budget per frame of the initial tracking")
    parser.add_argument("--seed", type=non_negative_int, default=0, help="seed of the tracking and of sensor noise")
    parser.add_argument("--out", default="shape.json", help="the shape file to write")
    parser.add_argument("--quiet", action="store_true", help="print nothing but the result, warnings and errors")
    add_env_options(parser, CALIBRATE_DEFAULTS)


def _keypoint_errors(settings, result) -> np.ndarray | None:
    """``(K, keypoints)`` mm: the calibrated poses' keypoints against the sequence's at the chosen frames, at
    the calibrated shape; ``None`` where the sequence has no keypoints."""
    env = settings.replace(shape=result.shape).make_env()
    try:
        base = env.unwrapped
        if not base.keypoint_names:
            return None
        return np.stack([base.keypoint_errors_mm(pose, int(t)) for pose, t in zip(result.poses, result.frames,
                                                                                 strict=True)])
    finally:
        env.close()


def _check_writable(parser: argparse.ArgumentParser, out: Path) -> None:
    """``parser.error`` unless a file can be written where ``out`` goes (checked before the calibration runs)."""
    try:
        writable_folder(out.parent)
    except OSError as exc:
        parser.error(f"--out {out}: cannot write in {out.parent} ({exc.strerror or exc})")


def run_calibrate(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    try:
        settings = env_settings(args, absolute_sequence_name(args.sequence))  # checked as it is made
        check_scale_applies(args, settings.load_sequence(HandModel(settings.model_path, settings.shape)))
    except MaskError as exc:
        parser.error(f"--mask {args.mask}: {exc}")
    except (ValueError, OSError) as exc:
        parser.error(str(exc))
    out = Path(args.out)
    if out.suffix != ".json":
        parser.error(f"--out {args.out}: a shape file is JSON; name it e.g. shape.json")
    _check_writable(parser, out)
    try:
        result = calibrate(settings, args.frames, span=args.span, sweeps=args.sweeps,
                           evaluations_per_frame=args.evaluations_per_frame, seed=args.seed)
    except MaskError as exc:
        parser.error(f"--mask {args.mask}: {exc}")
    except (ValueError, OSError) as exc:
        parser.error(str(exc))
    except KeyboardInterrupt:
        print(f"\ninterrupted while calibrating; nothing was written to {out}", file=sys.stderr)
        return 130
    try:
        result.shape.save(out)
    except OSError as exc:
        parser.error(f"--out {args.out}: {exc}")
    print(f"frames {result.frames.tolist()}: summed E {result.error_before:.3f} -> {result.error_after:.3f}, "
          f"{result.shape_evaluations} shapes scored in {result.seconds:.1f} s")
    errors = _keypoint_errors(settings, result)
    if errors is not None:
        print(f"keypoints at those frames, at the calibrated shape: mean {np.mean(errors):.1f} mm, worst "
              f"{np.max(errors):.1f} mm (the sequence's {errors.shape[1]} known keypoints)")
    logger.info(f"wrote {out}; use it with --shape {out}")
    return 0
