"""A tracking run on disk: ``hand-fit track`` writes one, ``hand-fit show`` draws it again.

A run folder holds:

- ``run.json``: how to recreate the environment (sequence, by absolute path for a recording;
  camera scale, ``null`` for a recording's own camera; renderer backend, tessellation, raycast
  threads, segmentation band, maximum depth, depth scale, mask file) and the run (method and its
  parameters, seed, evaluations per frame, frames);
- ``estimates.npz``: the :class:`~hand_fit_env.results.TrackResult` (poses, per-frame errors,
  evaluations, wall times) with the run's job record in its metadata (``"bench_job"``, the format of a bench
  job file: :mod:`hand_fit_env.benchmarks.jobs`);
- ``estimates.csv``: one row per frame, ``frame`` then the pose in the model's DOF names (mm, degrees);
- ``errors.csv``: per frame ``matching_error``, ``joint_angle_error_deg`` (empty without ground
  truth), ``keypoint_error_mm`` (the mean 3-D error over the sequence's keypoints; empty without
  them), ``evaluations``, ``wall_time_s``, ``observed_pixels`` (0: no hand seen in that frame), ``relocated``
  (1: the frame was re-initialised after a lost track; empty where re-initialisation was off);
- where the sequence has keypoints, ``keypoints.csv`` (each keypoint's mean 3-D error in mm and whether it is
  in a dataset's standard evaluation subset) and ``keypoint_curve.csv`` (the field's curve: the fraction
  of frames whose worst keypoint is within 0, 1, ..., 80 mm; ``keypoint_curve.png`` its plot, where matplotlib
  is installed);
- ``tracking.mp4`` (OpenCV ``mp4v``; ``tracking.avi`` with Motion-JPEG where no MP4 encoder
  exists) and ``strip.png``: observed depth with the estimate's contour | rendered estimate |
  silhouette overlay, under a header with column titles, the overlay legend, a depth colour bar and the
  crop; the frame number on the first panel of each row, with "re-initialised" where it was (the paper's
  Fig. 8; ``docs/pictures.md``).
"""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from hand_fit_env.drawing import View, draw_rows, make_view
from hand_fit_env.files import atomic_path, read_json, write_atomic
from hand_fit_env.results import CURVE_THRESHOLDS_MM, TrackResult
from hand_fit_env.settings import EnvSettings

RUN_FILE = "run.json"


def write_run(out: Path, env: Any, result: Any, settings: dict[str, Any], strip_frames: Sequence[int] | None = None,
              video: bool = True, observed_pixels: Sequence[int] | None = None,
              record: dict[str, Any] | None = None) -> list[Path]:
    """Write a run folder for ``result`` (tracked on ``env``), every file atomically; returns the files written.
    ``record``: the run's job record (:meth:`~hand_fit_env.benchmarks.jobs.BenchJob.config`), kept in
    ``estimates.npz``'s metadata under ``"bench_job"`` as a bench job file keeps it."""
    out.mkdir(parents=True, exist_ok=True)
    base = env.unwrapped
    result.save(out / "estimates.npz", extra_meta=None if record is None else {"bench_job": record})
    write_atomic(out / RUN_FILE, json.dumps(settings, indent=1) + "\n")
    poses = ([t, *(f"{v:.6f}" for v in pose)] for t, pose in enumerate(result.estimates))
    write_atomic(out / "estimates.csv", _csv(["frame", *base.model.dof_names], poses))
    write_atomic(out / "errors.csv", _csv(ERRORS_COLUMNS, _error_rows(result, observed_pixels)))
    written = [out / RUN_FILE, out / "estimates.npz", out / "estimates.csv", out / "errors.csv"]
    if getattr(result, "keypoint_errors_mm", None) is not None:
        subset = set(getattr(result, "subset_keypoints", ()))
        rows = ([name, f"{error:.4f}", int(name in subset)] for name, error in result.per_keypoint_mm().items())
        write_atomic(out / "keypoints.csv", _csv(["keypoint", "error_mm_mean", "in_subset"], rows))
        curve = zip(CURVE_THRESHOLDS_MM, result.fraction_within_mm(), strict=True)
        write_atomic(out / "keypoint_curve.csv", _csv(["within_mm", "fraction_of_frames"],
                                                      ([f"{x:g}", f"{f:.4f}"] for x, f in curve)))
        written += [out / "keypoints.csv", out / "keypoint_curve.csv"]
        written += _curve_plot(out, result)
    return written + write_pictures(out, env, result.estimates, strip_frames, video,
                                    relocated=_relocated_of(result))


def _curve_plot(out: Path, result: Any) -> list[Path]:
    """``keypoint_curve.png`` where matplotlib is installed (the ``[bench]`` extra), else nothing."""
    try:
        from hand_fit_env.benchmarks.plots import check_available, keypoint_curve_plot

        check_available()
    except ImportError:
        return []
    title = f"{result.sequence}: {result.method}, {result.evaluations_per_frame} evaluations/frame"
    return [keypoint_curve_plot(out / "keypoint_curve.png", {result.method: result.fraction_within_mm()}, title)]


#: the columns of ``errors.csv``
ERRORS_COLUMNS = ("frame", "matching_error", "joint_angle_error_deg", "keypoint_error_mm", "evaluations",
                  "wall_time_s", "observed_pixels", "relocated")


def _relocated_of(result: Any) -> tuple[int, ...]:
    """The frames ``result`` re-initialised (none where it has no such record)."""
    frames = getattr(result, "relocated_frames", None)
    return () if frames is None else tuple(int(t) for t in frames)


def _error_rows(result: Any, observed_pixels: Sequence[int] | None):
    keypoints = result.keypoint_error_mm
    relocated = None if getattr(result, "relocated_frames", None) is None else set(_relocated_of(result))
    for t in range(result.num_frames):
        joint = "" if result.joint_angle_error_deg is None else f"{result.joint_angle_error_deg[t]:.6f}"
        keypoint = "" if keypoints is None else f"{keypoints[t]:.4f}"
        wall = "" if result.wall_time_s is None else f"{result.wall_time_s[t]:.4f}"
        pixels = "" if observed_pixels is None else int(observed_pixels[t])
        again = "" if relocated is None else int(t in relocated)
        yield [t, f"{result.matching_error[t]:.6f}", joint, keypoint, int(result.evaluations[t]), wall, pixels, again]


def _csv(header: Sequence[str], rows) -> str:
    text = io.StringIO()
    writer = csv.writer(text)
    writer.writerow(header)
    writer.writerows(rows)
    return text.getvalue()


def default_strip_frames(frames: int, count: int = 4) -> list[int]:
    return sorted(set(np.linspace(0, frames - 1, min(count, frames)).round().astype(int).tolist()))


VIEW_SAMPLE_FRAMES = 32
"""How many frames, evenly spread over a run, :func:`run_view` reads besides the strip frames."""


def run_view(env: Any, estimates: np.ndarray, strip_frames: Sequence[int],
             sample: int = VIEW_SAMPLE_FRAMES) -> tuple[View, dict[int, tuple[np.ndarray, np.ndarray]]]:
    """The one :class:`~hand_fit_env.drawing.View` (depth range and crop) of a run's strip and video.

    Made from the observed and rendered depth of the strip frames and of ``sample`` frames evenly spread
    over the run (not every frame, to keep it cheap: a video frame whose hand leaves the sampled frames'
    box plus margin is cut at the crop's edge). Returns the view and the strip frames' ``(observed,
    rendered)`` depth ``(H, W)`` mm, drawn already.
    """

    base = env.unwrapped
    frames = len(estimates)
    sampled = sorted(set(strip_frames) | set(np.linspace(0, frames - 1, min(sample, frames)).round().astype(int)))
    strip: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    def depths():
        for t in sampled:
            pair = base.observed_frame(t), base.render_pose(estimates[t])
            if t in strip_frames:
                strip[t] = pair
            yield from pair

    return make_view(depths()), strip


def _even(picture: np.ndarray) -> np.ndarray:
    """``picture`` padded (black) to an even height and width, as video encoders want."""
    height, width = picture.shape[:2]
    return np.pad(picture, ((0, height % 2), (0, width % 2), (0, 0)))


def write_pictures(out: Path, env: Any, estimates: np.ndarray, strip_frames: Sequence[int] | None = None,
                   video: bool = True, fps: float = 30.0, relocated: Sequence[int] = ()) -> list[Path]:
    """``strip.png`` of ``strip_frames`` (default: 4 spread over the run) and, with ``video``, the video; the
    frames in ``relocated`` are labelled as re-initialised.

    Both are :func:`~hand_fit_env.drawing.draw_rows` pictures (header with column titles, depth colour
    bar, overlay legend and the crop) sharing one view from :func:`run_view`: one depth range and one
    crop for every strip row and every video frame.
    """

    base = env.unwrapped
    frames = len(estimates)
    strip_frames = default_strip_frames(frames) if strip_frames is None else list(strip_frames)
    bad = [t for t in strip_frames if not 0 <= t < frames]
    if bad:
        raise ValueError(f"strip frames {bad} are not in 0..{frames - 1}")
    view, drawn = run_view(env, estimates, strip_frames)

    def label(t: int) -> str:
        return f"frame {t}, re-initialised" if t in relocated else f"frame {t}"

    def picture(t: int) -> np.ndarray:
        return _even(draw_rows([(base.observed_frame(t), base.render_pose(estimates[t]), label(t))], view))

    written = []
    if video:
        written.append(_write_video(out, (picture(t) for t in range(frames)), fps))
    strip = draw_rows([(*drawn[t], label(t)) for t in strip_frames], view)
    ok, png = cv2.imencode(".png", strip[..., ::-1])
    if not ok:
        raise OSError(f"could not encode {out / 'strip.png'}")
    write_atomic(out / "strip.png", png.tobytes())
    written.append(out / "strip.png")
    return written


def _write_video(out: Path, pictures, fps: float) -> Path:
    pictures = iter(pictures)
    first = next(pictures)
    size = (first.shape[1], first.shape[0])
    for name, codec in (("tracking.mp4", "mp4v"), ("tracking.avi", "MJPG")):
        try:
            with atomic_path(out / name) as temporary:
                writer = cv2.VideoWriter(str(temporary), cv2.VideoWriter_fourcc(*codec), fps, size)
                if not writer.isOpened():
                    writer.release()
                    raise _NoVideoWriter(codec)
                try:
                    writer.write(first[..., ::-1].copy())
                    for picture in pictures:
                        writer.write(picture[..., ::-1].copy())
                finally:
                    writer.release()
        except _NoVideoWriter:
            continue
        return out / name
    raise OSError("OpenCV could not open a video writer (mp4v or MJPG)")


class _NoVideoWriter(Exception):
    """OpenCV has no encoder for this codec (the temporary file is removed, the next codec tried)."""


def show_run(run: Path, out: Path | None = None, strip_frames: Sequence[int] | None = None,
             video: bool = True) -> list[Path]:
    """Draw a saved run again (video and strip) without tracking; writes into ``out`` (default: ``run``)."""
    settings_path = run / RUN_FILE
    if not settings_path.exists():
        raise FileNotFoundError(f"{run} is not a run folder: no {RUN_FILE} (made by hand-fit track)")
    try:
        settings = read_json(settings_path)
    except ValueError as exc:
        raise ValueError(f"{settings_path}: not a readable run file ({exc})") from None
    if not isinstance(settings, dict):
        raise ValueError(f"{settings_path}: not a readable run file (a JSON object was expected)")
    result = TrackResult.load(run / "estimates.npz")
    sequence = settings.get("sequence")
    if isinstance(sequence, str) and Path(sequence).is_absolute() and not Path(sequence).exists():
        raise FileNotFoundError(f"{run}: the run's recording {sequence} is not there any more (moved or deleted?); "
                                f"put it back there, or edit \"sequence\" in {settings_path} to where it is now")
    env = EnvSettings.from_json(settings).make_env()
    try:
        env.reset(seed=settings.get("seed"))  # noisy sequences draw their frames from the seed
        target = out or run
        target.mkdir(parents=True, exist_ok=True)
        return write_pictures(target, env, result.estimates, strip_frames, video, relocated=_relocated_of(result))
    finally:
        env.close()
