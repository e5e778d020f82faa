"""What the environment observes at frame ``t``: the sequence's depth, its sensor noise, the segmentation.

Paper section 3: the hand is segmented from the depth frame by a depth threshold
(:func:`~hand_fit_env.segmentation.segment_depth_band`, made robust). A synthetic
sequence's frames are drawn by the environment's own renderer and are already the hand
alone; a recorded one brings its camera and is segmented.

A segmented hand whose metric area (``sum(z**2) / (fx * fy)``, m^2, so moving in depth does not
change it) falls below :data:`SHRUNK_AREA_FRACTION` (half) of the previous frame's is logged as a
warning naming the frame, and listed in :attr:`Observations.shrunk_frames`: a hole or a shadow may
have cut the hand, or it left the image. A frame with no hand (area 0) is not listed; the
environment reports it as ``info["observed_pixels"] == 0``.
"""

from __future__ import annotations

import logging
from collections.abc import Callable

import numpy as np

from hand_fit_env.camera import Camera
from hand_fit_env.planes import remove_planes
from hand_fit_env.segmentation import blob_area_m2, no_hand_reason, segment_depth_band
from hand_fit_env.sequences import FrameSequence

logger = logging.getLogger(__name__)

#: the hand's depth band behind its nearest pixel for recordings (``segment_band_mm="auto"``)
DEFAULT_SEGMENT_BAND_MM = 150.0
#: a segmented hand smaller than this fraction of the previous frame's (metric area) is reported
SHRUNK_AREA_FRACTION = 0.5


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
        self._areas: dict[tuple[int | None, int], tuple[float, int]] = {}  # (noise seed, t) -> (m^2, px)
        self._checked: set[tuple[int | None, int]] = set()
        self._shrunk: set[int] = set()
        self._no_hand: set[int] = set()  # frames already reported without a hand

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

    @property
    def shrunk_frames(self) -> tuple[int, ...]:
        """The frames (ascending) observed so far whose segmented hand's metric area fell below
        :data:`SHRUNK_AREA_FRACTION` of the previous frame's (each was logged once as a warning); empty
        without segmentation."""
        return tuple(sorted(self._shrunk))

    def frame(self, t: int, draw: Callable[[np.ndarray], np.ndarray], noise_seed: int | None) -> np.ndarray:
        """Frame ``t`` as the environment observes it: ``(H, W)`` float32 mm, 0 = no hand.

        Args:
            draw: renders one ground-truth pose ``(D,)`` to depth (synthetic sequences).
            noise_seed: the episode's noise seed; frame ``t``'s noise is drawn from
                ``default_rng([noise_seed, t])``. Required for a noisy sequence.

        With segmentation, frame ``t``'s hand is compared with frame ``t - 1``'s (segmented too where it was
        not asked for yet, so frames may be asked in any order); see :attr:`shrunk_frames`.
        """
        depth = self._depth(t, draw, noise_seed)
        if self.segment_band_mm is None:
            hand = np.where((depth > 0) & (depth <= self.max_depth_mm), depth, 0.0).astype(np.float32)
        else:
            hand = self._segmented(depth)
            self._check_shrunk(t, hand, draw, noise_seed)
        if not hand.any() and t not in self._no_hand:  # once per frame, with the likely cause
            self._no_hand.add(t)
            logger.warning("frame %d: no hand seen: %s", t, no_hand_reason(
                depth, self.segment_band_mm, self.max_depth_mm, (self.camera.fx, self.camera.fy)))
        return hand

    def _depth(self, t: int, draw: Callable[[np.ndarray], np.ndarray], noise_seed: int | None) -> np.ndarray:
        """Frame ``t``'s depth ``(H, W)`` float32 mm with its sensor noise, before segmentation."""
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
        return depth

    def _segmented(self, depth: np.ndarray) -> np.ndarray:
        """The hand of ``depth``: its large planes removed (a table, a wall: :func:`~hand_fit_env.planes.
        remove_planes`), then the depth band's hand-like blob (:func:`~hand_fit_env.segmentation.
        segment_depth_band`)."""
        in_range = np.where(depth <= self.max_depth_mm, depth, 0.0)
        without_planes, _ = remove_planes(in_range, self.camera)
        return segment_depth_band(without_planes, self.segment_band_mm, self.max_depth_mm,
                                  focal_px=(self.camera.fx, self.camera.fy))

    def _area(self, key: tuple[int | None, int], hand: np.ndarray) -> tuple[float, int]:
        """The segmented ``hand``'s (``(H, W)`` mm) metric area in m^2 and pixel count, cached under ``key``."""
        if key not in self._areas:
            blob = hand > 0
            self._areas[key] = (blob_area_m2(hand, blob, (self.camera.fx, self.camera.fy)), int(blob.sum()))
        return self._areas[key]

    def _check_shrunk(self, t: int, hand: np.ndarray, draw: Callable[[np.ndarray], np.ndarray],
                      noise_seed: int | None) -> None:
        """Warn (once per frame) when frame ``t``'s ``hand`` covers under :data:`SHRUNK_AREA_FRACTION` of frame
        ``t - 1``'s area."""
        seed = noise_seed if self.noisy else None
        key = (seed, t)
        area, pixels = self._area(key, hand)
        if t == 0 or key in self._checked:
            return
        self._checked.add(key)
        before_key = (seed, t - 1)
        if before_key not in self._areas:
            self._area(before_key, self._segmented(self._depth(t - 1, draw, noise_seed)))
        before, before_pixels = self._areas[before_key]
        if pixels == 0 or not area < SHRUNK_AREA_FRACTION * before or t in self._shrunk:
            return
        self._shrunk.add(t)
        logger.warning("frame %d: the segmented hand covers %.0f %% of frame %d's area (%d of %d px, %.4f of "
                       "%.4f m^2); a hole or shadow may have cut it", t, 100 * area / before, t - 1, pixels,
                       before_pixels, area, before)
