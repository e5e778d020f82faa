"""What the environment observes at frame ``t``: the sequence's depth, its sensor noise, the segmentation.

Paper section 3: the hand is segmented from the depth frame by a depth threshold
(:func:`~hand_fit_env.segmentation.segment_depth_band`, made robust). A synthetic
sequence's frames are drawn by the environment's own renderer and are already the hand
alone; a recorded one brings its camera and is segmented.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from hand_fit_env.camera import Camera
from hand_fit_env.segmentation import segment_depth_band
from hand_fit_env.sequences import FrameSequence

#: the hand's depth band behind its nearest pixel for recordings (``segment_band_mm="auto"``)
DEFAULT_SEGMENT_BAND_MM = 150.0


def resolve_segment_band(segment_band_mm: float | str | None, recorded: bool) -> float | None:
    """``"auto"`` -> :data:`DEFAULT_SEGMENT_BAND_MM` for a recording, ``None`` (no segmentation) for a
    synthetic sequence; a number > 0 or ``None`` as given; anything else a ``ValueError``."""
    if segment_band_mm == "auto":
        return DEFAULT_SEGMENT_BAND_MM if recorded else None
    if segment_band_mm is not None and (isinstance(segment_band_mm, str) or not np.isfinite(segment_band_mm)
                                        or segment_band_mm <= 0):
        raise ValueError(f"segment_band_mm must be 'auto', None or a number > 0 (mm), got {segment_band_mm!r}")
    return None if segment_band_mm is None else float(segment_band_mm)


class Observations:
    """The observed frames of one sequence as one camera sees them.

    Args:
        sequence: a depth sequence (synthetic or recorded).
        camera: the camera the frames are in.
        segment_band_mm: the segmentation band (mm), or ``None`` to take frames as they are.
        max_depth_mm: farther pixels are no data (0).
    """

    def __init__(self, sequence: FrameSequence, camera: Camera, segment_band_mm: float | None,
                 max_depth_mm: float) -> None:
        self.sequence, self.camera = sequence, camera
        self.segment_band_mm, self.max_depth_mm = segment_band_mm, float(max_depth_mm)

    def initial_pose(self, observed_mm: np.ndarray, model) -> np.ndarray:
        """The pose an episode starts from: frame 0's ground truth where known, else
        :meth:`HandModel.pose_at_centroid <hand_fit_env.model.HandModel.pose_at_centroid>` of the
        observed frame ``(H, W)`` mm; ``(D,)`` float64, a new array."""
        truth = self.sequence.ground_truth
        if truth is not None:
            return np.asarray(truth[0], dtype=np.float64).copy()
        return model.pose_at_centroid(observed_mm, self.camera)

    @property
    def noisy(self) -> bool:
        """True if the sequence carries sensor noise (seeded per episode)."""
        return getattr(self.sequence, "noise", None) is not None

    def frame(self, t: int, draw: Callable[[np.ndarray], np.ndarray], noise_seed: int | None) -> np.ndarray:
        """Frame ``t`` as the environment observes it: ``(H, W)`` float32 mm, 0 = no hand.

        Args:
            draw: renders one ground-truth pose ``(D,)`` to depth (synthetic sequences).
            noise_seed: the episode's noise seed; frame ``t``'s noise is drawn from
                ``default_rng([noise_seed, t])``. Required for a noisy sequence.
        """
        depth = np.asarray(self.sequence.observed_depth(t, draw), dtype=np.float32)
        if depth.shape != self.camera.shape:
            raise ValueError(
                f"frame {t} of sequence {self.sequence.name!r} has shape {depth.shape}, expected {self.camera.shape}"
            )
        if self.noisy:
            if noise_seed is None:
                raise RuntimeError(f"sequence {self.sequence.name!r} is noisy and its noise is seeded by reset(); "
                                   "call reset(seed=...) first")
            depth = self.sequence.noise.apply(depth, self.camera, np.random.default_rng([noise_seed, t]))
        if self.segment_band_mm is not None:
            return segment_depth_band(depth, self.segment_band_mm, self.max_depth_mm,
                                      focal_px=(self.camera.fx, self.camera.fy))
        return np.where((depth > 0) & (depth <= self.max_depth_mm), depth, 0.0).astype(np.float32)
