"""A Kinect-like depth sensor noise model for synthetic frames (other sensors: :mod:`hand_fit_env.sensors`).

Applied to a clean depth frame (mm, 0 = no data), in this order:

1. **Axial Gaussian noise** growing with distance, the Kinect v1 model of Nguyen,
   Izadi & Lovell (2012): ``sigma(z) = a + b (z - 0.4 m)^2`` with ``a = 1.2 mm``,
   ``b = 1.9 mm/m^2`` (1.3 mm at 600 mm, 2.0 mm at 1 m).
2. **Disparity quantisation**: a structured-light sensor measures disparity
   ``d = f b / z`` in steps of 1/8 px (Khoshelham & Elberink 2012), so depth comes in
   steps of about ``z^2 / (8 f b)``: 1.0 mm at 600 mm, 2.9 mm at 1 m for the Kinect's
   ``f = 575.8 px``, ``b = 75 mm``. ``f`` is the frame's own camera ``fx``.
3. **Missing silhouette edges**: each hand pixel with a no-data 4-neighbour is lost
   (set to 0) with probability ``edge_dropout``, as depth sensors lose the
   flying pixels along occluding contours.
4. **Random holes**: a Poisson number of discs (mean ``holes_per_frame``) of radius
   ``hole_radius_px`` centred on random hand pixels are set to 0.

Everything random comes from the ``rng`` passed in, so a frame's noise is fixed by
its generator, and switching one term off leaves the others' draws as they were (the edge
dropout's numbers are drawn even at ``edge_dropout = 0``); :class:`~hand_fit_env.env.HandFitEnv`
derives one per frame from the episode's seed.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from hand_fit_env.camera import Camera

#: the Kinect v1's focal length at 640 x 480 (px): the sensor models' pixel sizes are given at it
KINECT_FX = 575.8


class DepthNoise:
    """A depth sensor's noise model: :meth:`apply` gives the noisy version of a clean frame. The models are
    :class:`SensorNoise` (Kinect v1) and those of :mod:`hand_fit_env.sensors` (time of flight, active stereo)."""

    def apply(self, depth_mm: np.ndarray, camera: Camera, rng: np.random.Generator) -> np.ndarray:
        """The noisy version of ``depth_mm`` ``(H, W)`` (mm, 0 = no data) as float32; the input is not changed.
        Everything random comes from ``rng``."""
        raise NotImplementedError

    @staticmethod
    def checked(depth_mm: np.ndarray) -> np.ndarray:
        """``depth_mm`` as a float64 copy; ``ValueError`` unless one ``(H, W)`` frame."""
        depth = np.array(depth_mm, dtype=np.float64)
        if depth.ndim != 2:
            raise ValueError(f"depth_mm must be one (H, W) frame, got shape {depth.shape}")
        return depth


def check_non_negative(model: object, names: tuple[str, ...]) -> None:
    """``ValueError`` naming the first of ``model``'s fields ``names`` that is not a finite number >= 0."""
    for name in names:
        value = getattr(model, name)
        if not np.isfinite(value) or value < 0:
            raise ValueError(f"{type(model).__name__}.{name} must be a finite number >= 0, got {value!r}")


def add_holes(out: np.ndarray, valid: np.ndarray, holes_per_frame: float, radius_px: tuple[int, int],
              rng: np.random.Generator) -> np.ndarray:
    """``out`` ``(H, W)`` with a Poisson number (mean ``holes_per_frame``) of discs of a radius drawn from
    ``radius_px`` centred on random ``valid`` pixels set to 0 (in place; returned)."""
    if holes_per_frame > 0 and valid.any():
        rows, cols = np.nonzero(valid)
        holes = np.zeros(out.shape, np.uint8)
        for _ in range(int(rng.poisson(holes_per_frame))):
            k = int(rng.integers(rows.size))
            radius = int(rng.integers(radius_px[0], radius_px[1] + 1))
            cv2.circle(holes, (int(cols[k]), int(rows[k])), radius, 1, thickness=-1)
        out[holes.astype(bool)] = 0.0
    return out


@dataclass(frozen=True)
class SensorNoise(DepthNoise):
    """Parameters of the noise model (defaults: Kinect v1). Set a term's size to 0 to switch it off."""

    axial_sigma_mm: float = 1.2
    axial_sigma_growth_mm_per_m2: float = 1.9
    baseline_mm: float = 75.0
    disparity_step_px: float = 1.0 / 8.0
    edge_dropout: float = 0.5
    holes_per_frame: float = 2.0
    hole_radius_px: tuple[int, int] = (1, 3)

    def __post_init__(self) -> None:
        check_non_negative(self, ("axial_sigma_mm", "axial_sigma_growth_mm_per_m2", "baseline_mm",
                                  "disparity_step_px", "holes_per_frame"))
        if not 0.0 <= self.edge_dropout <= 1.0:
            raise ValueError(f"SensorNoise.edge_dropout must be in [0, 1], got {self.edge_dropout!r}")
        low, high = self.hole_radius_px
        if int(low) != low or int(high) != high or not 0 <= low <= high:
            raise ValueError(f"SensorNoise.hole_radius_px must be integers 0 <= low <= high, got {self.hole_radius_px}")

    def apply(self, depth_mm: np.ndarray, camera: Camera, rng: np.random.Generator) -> np.ndarray:
        """The noisy version of ``depth_mm`` ``(H, W)`` (mm, 0 = no data) as float32; the input is not changed."""
        depth = self.checked(depth_mm)
        hand = depth > 0
        out = depth.copy()
        z_m = depth[hand] / 1000.0
        sigma = self.axial_sigma_mm + self.axial_sigma_growth_mm_per_m2 * (z_m - 0.4) ** 2
        noisy = depth[hand] + rng.standard_normal(z_m.shape) * sigma
        if self.disparity_step_px > 0 and self.baseline_mm > 0:
            fb = camera.fx * self.baseline_mm
            disparity = np.round(fb / np.maximum(noisy, 1.0) / self.disparity_step_px) * self.disparity_step_px
            noisy = fb / np.maximum(disparity, self.disparity_step_px)
        out[hand] = np.maximum(noisy, 1.0)

        draws = rng.random(depth.shape)  # drawn even with edge_dropout = 0, so the holes stay the same draws
        if self.edge_dropout > 0:
            inner = cv2.erode(hand.astype(np.uint8), np.ones((3, 3), np.uint8), borderValue=0).astype(bool)
            edge = hand & ~inner
            lost = edge & (draws < self.edge_dropout)
            out[lost] = 0.0
        return add_holes(out, hand, self.holes_per_frame, self.hole_radius_px, rng).astype(np.float32)
