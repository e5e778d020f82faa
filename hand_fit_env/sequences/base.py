"""What a depth sequence is: frames to observe, optionally with ground-truth poses."""

from __future__ import annotations

from collections.abc import Callable, Iterator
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


@runtime_checkable
class FrameSource(Protocol):
    """Frames read on demand, one at a time (a recording too large to hold, such as a dataset's test split).

    ``len(source)`` frames of ``shape`` ``(H, W)``; ``read(t)`` returns frame ``t`` as ``(H, W)`` float32 mm
    (0 = no data) and raises a ``ValueError`` naming the file for a frame that cannot be read; ``files``
    lists the frame files (or ``None``).
    """

    shape: tuple[int, int]
    files: list[str] | None

    def __len__(self) -> int: ...

    def read(self, t: int) -> np.ndarray: ...


class DepthSequence:
    """Recorded frames with their camera: in memory, or read on demand from a :class:`FrameSource`.

    Args:
        frames: ``(T, H, W)`` depth in mm, 0 = no data; any real dtype (uint16 as
            dumped by depth cameras, or float); or a :class:`FrameSource`, whose frames
            are read when observed (each checked then) and never held together.
        camera: intrinsics matching ``(H, W)``.
        ground_truth: optional ``(T, D)`` poses in mm and degrees.
        name: shown in results.
        masks: optional ``(T, H, W)`` bool, a user's segmentation: pixels outside the
            mask are no data (0) in :meth:`observed_depth`.
        keypoints: optional ``(T, K, 3)`` ground-truth keypoints in mm in the camera frame (x right,
            y down, z forward), named by ``keypoint_names`` (any subset of
            :data:`~hand_fit_env.keypoints.KEYPOINT_NAMES`, in any order).

    ``files`` lists the frame files for sequences read from disk (else ``None``), so
    errors and results can name them. :attr:`frames` is the whole ``(T, H, W)`` stack;
    for a sequence read on demand it reads every frame (memory of the whole stack), so the
    environment, the tracker and the bench use :meth:`observed_depth` only.
    """

    def __init__(
        self,
        frames: np.ndarray | FrameSource,
        camera: Camera,
        ground_truth: np.ndarray | None = None,
        name: str = "depth-sequence",
        masks: np.ndarray | None = None,
        keypoints: np.ndarray | None = None,
        keypoint_names: tuple[str, ...] | list[str] | None = None,
    ) -> None:
        if isinstance(frames, FrameSource):
            self._source: FrameSource | None = frames
            shape = (len(frames), *tuple(frames.shape))
            if shape[0] == 0:
                raise ValueError("a frame source must hold at least one frame")
            stack = None
        else:
            self._source = None
            stack = real_array("frames", frames)
            if stack.ndim != 3 or stack.shape[0] == 0:
                raise ValueError(f"frames must be a non-empty (T, H, W) depth stack in mm, got shape {stack.shape}")
            shape = stack.shape
        if shape[1:] != camera.shape:
            raise ValueError(f"frames are {shape[1:]} (H, W) but the camera is {camera.shape}")
        if stack is not None:
            with np.errstate(over="ignore"):  # values beyond float32 become inf and are refused just below
                stack = stack.astype(np.float32)
            _check_depth_values(stack, "frames")
        if ground_truth is not None:
            ground_truth = float_array("ground_truth", ground_truth, "(T, D)")
            if ground_truth.shape[0] != shape[0]:
                raise ValueError(f"ground_truth must be (T, D) with T = {shape[0]} frames, got {ground_truth.shape}")
        if masks is not None:
            masks = np.asarray(masks)
            if masks.shape != shape or not (masks.dtype == bool or np.issubdtype(masks.dtype, np.integer)):
                raise ValueError(f"masks must be (T, H, W) = {shape} bool, got {masks.dtype} {masks.shape}")
            masks = masks.astype(bool, copy=False)  # a broadcast (H, W) mask stays one (H, W) in memory
            if stack is not None:
                stack = np.where(masks, stack, np.float32(0))
        self.keypoints, self.keypoint_names = _checked_keypoints(keypoints, keypoint_names, shape[0])
        self._stack = stack
        self._shape: tuple[int, int, int] = (int(shape[0]), int(shape[1]), int(shape[2]))
        self._last: tuple[int, np.ndarray] | None = None  # a source's most recently read frame
        self.masks = masks
        self.camera = camera
        self.ground_truth = ground_truth
        self.name = name
        self.files: list[str] | None = None if self._source is None else self._source.files

    @property
    def lazy(self) -> bool:
        """Whether frames are read on demand (from a :class:`FrameSource`) rather than held."""
        return self._source is not None

    @property
    def stack_shape(self) -> tuple[int, int, int]:
        """``(T, H, W)``: frames, rows, columns (``shape`` is a synthetic sequence's hand shape)."""
        return self._shape

    @property
    def frames(self) -> np.ndarray:
        """All frames, ``(T, H, W)`` float32 mm (after the mask); a lazy sequence reads them all."""
        if self._stack is not None:
            return self._stack
        return np.stack([self.observed_depth(t) for t in range(len(self))])

    def __len__(self) -> int:
        return self._shape[0]

    def observed_depth(self, t: int, draw: DrawPose | None = None) -> np.ndarray:
        if self._stack is not None:
            return self._stack[t]
        t = int(t)
        if not 0 <= t < len(self):
            raise IndexError(f"frame {t} of a {len(self)}-frame sequence")
        if self._last is not None and self._last[0] == t:
            return self._last[1]
        frame = np.asarray(self._source.read(t))
        if frame.shape != self._shape[1:] or frame.dtype != np.float32:
            raise ValueError(f"frame {t}{_file_of(self.files, t)}: read as {frame.dtype} {frame.shape}, "
                             f"expected float32 {self._shape[1:]}")
        _check_depth_values(frame, f"frame {t}{_file_of(self.files, t)}")
        if self.masks is not None:
            frame = np.where(self.masks[t], frame, np.float32(0))
        frame.flags.writeable = False  # the one cached copy is handed out
        self._last = (t, frame)
        return frame

    def with_masks(self, masks: np.ndarray) -> DepthSequence:
        """This sequence with ``masks`` ``(T, H, W)`` bool (it replaces the sequence's own; a broadcast ``(H, W)``
        view is kept as one), sharing its frames or their source."""
        sequence = DepthSequence(self._source if self._source is not None else self._stack, self.camera,
                                 self.ground_truth, self.name, masks=masks, keypoints=self.keypoints,
                                 keypoint_names=self.keypoint_names)
        sequence.files = self.files
        return sequence

    def iter_frames(self) -> Iterator[np.ndarray]:
        """Frame after frame, ``(H, W)`` float32 mm, never more than one read at a time."""
        for t in range(len(self)):
            yield self.observed_depth(t)


def _file_of(files: list[str] | None, t: int) -> str:
    return f" ({files[t]})" if files is not None and t < len(files) else ""


def _check_depth_values(depth: np.ndarray, what: str) -> None:
    if not np.all(np.isfinite(depth)) or np.any(depth < 0):
        raise ValueError(f"{what} must be finite depth values >= 0 mm (0 = no data, at most 3.4e38)")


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

