"""A tracking run on disk: ``hand-fit track`` writes one, ``hand-fit show`` draws it again.

A run folder holds:

- ``run.json``: how to recreate the environment (sequence, camera scale, renderer backend,
  tessellation, raycast threads, segmentation band) and the run (method, seed, evaluations per frame, frames);
- ``estimates.npz``: the :class:`~optimizers.results.TrackResult` (poses, per-frame errors,
  evaluations, wall times);
- ``estimates.csv``: one row per frame, ``frame`` then the pose in the model's DOF names (mm, degrees);
- ``errors.csv``: per frame ``matching_error``, ``joint_angle_error_deg`` (empty without ground
  truth), ``evaluations``, ``wall_time_s``, ``observed_pixels`` (0: no hand seen in that frame);
- ``tracking.mp4`` (OpenCV ``mp4v``; ``tracking.avi`` with Motion-JPEG where no MP4 encoder
  exists) and ``strip.png``: observed depth with the estimate's contour | rendered estimate |
  silhouette overlay, frame number on each panel (the paper's Fig. 8).
"""

from __future__ import annotations

import csv
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from hand_fit_env.drawing import side_by_side

RUN_FILE = "run.json"


def make_env(settings: dict[str, Any], sequence: Any = None):
    """The environment a run was made with (``settings`` as in ``run.json``); ``sequence``, if given,
    is ``settings["sequence"]`` already loaded (recordings are then not read again)."""
    import gymnasium as gym

    import hand_fit_env  # noqa: F401  (registers HandFit-v0)
    from hand_fit_env.camera import Camera
    from hand_fit_env.model import HandModel
    from hand_fit_env.sequences import make_sequence

    if sequence is None:
        sequence = make_sequence(settings["sequence"], HandModel())
    camera = None if sequence.camera is not None else Camera().scaled(settings["scale"])
    tessellation = tuple(settings["tessellation"]) if settings.get("tessellation") else None
    return gym.make("HandFit-v0", sequence=sequence, camera=camera, tessellation=tessellation,
                    segment_band_mm=settings.get("segment_band_mm", "auto"), backend=settings.get("backend", "egl"),
                    workers=settings.get("eval_workers", 1), threads=settings.get("threads"))


def write_run(out: Path, env: Any, result: Any, settings: dict[str, Any], strip_frames: Sequence[int] | None = None,
              video: bool = True, observed_pixels: Sequence[int] | None = None) -> list[Path]:
    """Write a run folder for ``result`` (tracked on ``env``); returns the files written."""
    out.mkdir(parents=True, exist_ok=True)
    hand = env.unwrapped
    written = [out / RUN_FILE, result.save(out / "estimates.npz"), out / "estimates.csv", out / "errors.csv"]
    (out / RUN_FILE).write_text(json.dumps(settings, indent=1) + "\n")
    with open(out / "estimates.csv", "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["frame", *hand.model.dof_names])
        for t, pose in enumerate(result.estimates):
            writer.writerow([t, *(f"{v:.6f}" for v in pose)])
    with open(out / "errors.csv", "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["frame", "matching_error", "joint_angle_error_deg", "evaluations", "wall_time_s",
                         "observed_pixels"])
        for t in range(result.num_frames):
            joint = "" if result.joint_angle_errors is None else f"{result.joint_angle_errors[t]:.6f}"
            wall = "" if result.wall_time_s is None else f"{result.wall_time_s[t]:.4f}"
            pixels = "" if observed_pixels is None else int(observed_pixels[t])
            writer.writerow([t, f"{result.matching_errors[t]:.6f}", joint, int(result.evaluations[t]), wall, pixels])
    written += write_pictures(out, env, result.estimates, strip_frames, video)
    return written


def default_strip_frames(frames: int, count: int = 4) -> list[int]:
    return sorted(set(np.linspace(0, frames - 1, min(count, frames)).round().astype(int).tolist()))


def write_pictures(out: Path, env: Any, estimates: np.ndarray, strip_frames: Sequence[int] | None = None,
                   video: bool = True, fps: float = 30.0) -> list[Path]:
    """``strip.png`` of ``strip_frames`` (default: 4 spread over the run) and, with ``video``, the video."""
    hand = env.unwrapped
    frames = len(estimates)
    strip_frames = default_strip_frames(frames) if strip_frames is None else list(strip_frames)
    bad = [t for t in strip_frames if not 0 <= t < frames]
    if bad:
        raise ValueError(f"strip frames {bad} are not in 0..{frames - 1}")

    def picture(t: int) -> np.ndarray:
        return side_by_side(hand.observed_frame(t), hand.render_pose(estimates[t]), label=f"frame {t}")

    written = []
    if video:
        written.append(_write_video(out, (picture(t) for t in range(frames)), fps))
    strip = np.concatenate([picture(t) for t in strip_frames], axis=0)
    if not cv2.imwrite(str(out / "strip.png"), strip[..., ::-1]):
        raise OSError(f"could not write {out / 'strip.png'}")
    written.append(out / "strip.png")
    return written


def _write_video(out: Path, pictures, fps: float) -> Path:
    pictures = iter(pictures)
    first = next(pictures)
    size = (first.shape[1], first.shape[0])
    for name, codec in (("tracking.mp4", "mp4v"), ("tracking.avi", "MJPG")):
        writer = cv2.VideoWriter(str(out / name), cv2.VideoWriter_fourcc(*codec), fps, size)
        if writer.isOpened():
            break
        writer.release()
    else:
        raise OSError("OpenCV could not open a video writer (mp4v or MJPG)")
    try:
        writer.write(first[..., ::-1].copy())
        for picture in pictures:
            writer.write(picture[..., ::-1].copy())
    finally:
        writer.release()
    return out / name


def show_run(run: Path, out: Path | None = None, strip_frames: Sequence[int] | None = None,
             video: bool = True) -> list[Path]:
    """Draw a saved run again (video and strip) without tracking; writes into ``out`` (default: ``run``)."""
    from optimizers.results import TrackResult

    settings_path = run / RUN_FILE
    if not settings_path.exists():
        raise FileNotFoundError(f"{run} is not a run folder: no {RUN_FILE} (made by hand-fit track)")
    settings = json.loads(settings_path.read_text())
    result = TrackResult.load(run / "estimates.npz")
    env = make_env(settings)
    try:
        env.reset(seed=settings.get("seed"))  # noisy sequences draw their frames from the seed
        target = out or run
        target.mkdir(parents=True, exist_ok=True)
        return write_pictures(target, env, result.estimates, strip_frames, video)
    finally:
        env.close()
