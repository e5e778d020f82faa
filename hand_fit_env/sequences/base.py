"""What a depth sequence is: frames to observe, optionally with ground-truth poses."""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol, runtime_checkable

import numpy as np

from hand_fit_env.camera import Camera
from hand_fit_env.keypoints import keypoint_indices
from optimizers.checks import float_array, real_array

DrawPose = Callable[[np.ndarray], np.ndarray]
"""Renders one pose ``(D,)`` (mm, degrees) to a depth frame ``(H, W)`` float32 mm."""


@runtime_checkable
class FrameSequence(Protocol):
    """A sequence of depth frames.

    ``observed_depth(t, draw)`` returns frame ``t`` as ``(H, W)`` float32 mm
    (0 = no data). Synthetic sequences render their ground truth with ``draw``
    (the environment passes its own renderer's); recorded ones ignore it.
    ``camera`` is the recording's intrinsics, or ``None`` for a sequence drawn
    with whatever camera the environment has. A sequence may also have a ``noise``
    attribute (a :class:`~hand_fit_env.noise.SensorNoise`): the environment then
    applies it to every frame with a generator seeded from ``reset(seed=...)`` and
    the frame index.
    """

    name: str
    camera: Camera | None
    ground_truth: np.ndarray | None  # (T, D) mm and degrees

    def __len__(self) -> int: ...

    def observed_depth(self, t: int, draw: DrawPose) -> np.ndarray: ...


class DepthSequence:
    """Frames held in memory: ``(T, H, W)`` depth in mm, with their camera.

    Args:
        frames: ``(T, H, W)`` depth in mm, 0 = no data; any real dtype (uint16 as
            dumped by depth cameras, or float).
        camera: intrinsics matching ``(H, W)``.
        ground_truth: optional ``(T, D)`` poses in mm and degrees.
        name: shown in results.
        masks: optional ``(T, H, W)`` bool, a user's segmentation: pixels outside the
            mask are no data (0) in :meth:`observed_depth`.
        keypoints: optional ``(T, K, 3)`` ground-truth keypoints in mm in the camera frame (x right,
            y down, z forward), named by ``keypoint_names`` (any subset of
            :data:`~hand_fit_env.keypoints.KEYPOINT_NAMES`, in any order).

    ``files`` lists the frame files for sequences read from disk (else ``None``), so
    errors and results can name them.
    """

    def __init__(
        self,
        frames: np.ndarray,
        camera: Camera,
        ground_truth: np.ndarray | None = None,
        name: str = "depth-sequence",
        masks: np.ndarray | None = None,
        keypoints: np.ndarray | None = None,
        keypoint_names: tuple[str, ...] | list[str] | None = None,
    ) -> None:
        frames = real_array("frames", frames)
        if frames.ndim != 3 or frames.shape[0] == 0:
            raise ValueError(f"frames must be a non-empty (T, H, W) depth stack in mm, got shape {frames.shape}")
        if frames.shape[1:] != camera.shape:
            raise ValueError(f"frames are {frames.shape[1:]} (H, W) but the camera is {camera.shape}")
        with np.errstate(over="ignore"):  # values beyond float32 become inf and are refused just below
            frames = frames.astype(np.float32)
        if not np.all(np.isfinite(frames)) or np.any(frames < 0):
            raise ValueError("frames must be finite depth values >= 0 mm (0 = no data, at most 3.4e38)")
        if ground_truth is not None:
            ground_truth = float_array("ground_truth", ground_truth, "(T, D)")
            if ground_truth.shape[0] != frames.shape[0]:
                raise ValueError(
                    f"ground_truth must be (T, D) with T = {frames.shape[0]} frames, got {ground_truth.shape}"
                )
        if masks is not None:
            masks = np.asarray(masks)
            if masks.shape != frames.shape or not (masks.dtype == bool or np.issubdtype(masks.dtype, np.integer)):
                raise ValueError(f"masks must be (T, H, W) = {frames.shape} bool, got {masks.dtype} {masks.shape}")
            masks = masks.astype(bool)
            frames = np.where(masks, frames, np.float32(0))
        self.keypoints, self.keypoint_names = _checked_keypoints(keypoints, keypoint_names, frames.shape[0])
        self.frames = frames
        self.masks = masks
        self.camera = camera
        self.ground_truth = ground_truth
        self.name = name
        self.files: list[str] | None = None

    def __len__(self) -> int:
        return self.frames.shape[0]

    def observed_depth(self, t: int, draw: DrawPose | None = None) -> np.ndarray:
        return self.frames[t]


def _checked_keypoints(keypoints: object, names: object, frames: int) -> tuple[np.ndarray | None, tuple[str, ...]]:
    """``(T, K, 3)`` float64 keypoints and their ``K`` names, checked; ``(None, ())`` without keypoints."""
    if keypoints is None:
        if names:
            raise ValueError("keypoint_names were given without keypoints")
        return None, ()
    points = float_array("keypoints", keypoints, "(T, K, 3)")
    names = tuple(str(n) for n in (names or ()))
    if points.shape[0] != frames or points.shape[2] != 3 or points.shape[1] != len(names):
        raise ValueError(f"keypoints must be (T, K, 3) mm with T = {frames} frames and K = {len(names)} names, "
                         f"got shape {points.shape}")
    keypoint_indices(names)  # known names, none twice
    return points, names

