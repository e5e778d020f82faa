"""Hand segmentation of a depth frame (paper section 3: a depth threshold), made robust.

The hand is taken to be the object nearest the camera, as in the paper. Plain
thresholding keeps everything within a band behind the nearest pixel, so one
stray near pixel (sensor noise, a flying pixel) or a second object in the band
ruins it. :func:`segment_depth_band` therefore

1. ignores no-data pixels (0) and pixels beyond ``max_depth_mm``; holes inside the
   hand stay 0 ("no data"), they are never treated as far;
2. optionally restricts to a user-supplied ``mask``;
3. takes the ``min_blob_px``-th nearest valid pixel as the near depth, so fewer stray
   near pixels than that cannot move it;
4. keeps the pixels within ``band_mm`` behind that depth, splits them into connected
   blobs (8-connectivity, OpenCV connected components), ignores blobs smaller than
   ``min_blob_px``, drops the blobs that are not hand-like (below), and returns the
   remaining blob nearest the camera (by its 5th depth percentile); a second object in
   the band that does not touch the hand in the image is dropped. When no blob is
   hand-like the frame has **no hand**: the result is all zero, as for an empty frame.

Hand-like (physically motivated; a blob that fails either test is not the hand):

- **Metric size** (only when ``focal_px`` is given): a pixel at depth ``z`` covers
  ``(z / fx) * (z / fy)`` of a plane facing the camera, so a blob's metric area is
  ``sum(z**2) / (fx * fy)``, independent of image size and distance. An adult hand
  seen flat with fingers spread covers about 0.015-0.02 m^2 (the bundled model: at most
  0.0155 m^2 at any pose and any depth in 250-1200 mm); a forearm stub within the band
  adds about 0.02 m^2. Blobs larger than ``max_area_m2`` (default 0.06 m^2) are walls,
  desks, torsos: a wall filling a 640 x 480 Kinect v1 frame at 900 mm is 0.75 m^2.
- **Image border**: a hand (with its forearm) leaves the image through at most a
  couple of short stretches of the border (the bundled hand at 250 mm, the nearest
  allowed depth, touches at most 16 % of the border pixels), whereas a wall or a
  background surface runs along most of it. Blobs on more than ``max_border_fraction``
  (default 0.5) of the image's outermost pixel ring are not the hand. This test needs
  no camera, and it is what catches a wall so close (under about 255 mm for the Kinect
  field of view) that it is smaller than ``max_area_m2``.

Without ``focal_px`` only the border test applies (a large object in mid-image, e.g. a
torso, is then still taken for the hand). Give ``focal_px`` (the camera's ``fx, fy``)
for both tests. A hand that touches a background within ``band_mm`` in the image is
merged with it; when that merged blob is not hand-like the frame is reported as no hand,
so a smaller ``band_mm`` is the remedy.
"""

from __future__ import annotations

from collections.abc import Callable

import cv2
import numpy as np

from hand_fit_env.checks import integer, positive_number

#: default upper bound on a hand blob's metric area (m^2): a hand with a forearm stub is well under it
MAX_HAND_AREA_M2 = 0.06
#: default upper bound on the fraction of the image's border pixels a hand blob may cover
MAX_HAND_BORDER_FRACTION = 0.5


def segment_depth_band(
    depth_mm: np.ndarray,
    band_mm: float = 150.0,
    max_depth_mm: float = 2000.0,
    *,
    min_blob_px: int = 20,
    mask: np.ndarray | None = None,
    focal_px: float | tuple[float, float] | None = None,
    max_area_m2: float = MAX_HAND_AREA_M2,
    max_border_fraction: float = MAX_HAND_BORDER_FRACTION,
) -> np.ndarray:
    """The segmented hand of one ``(H, W)`` frame in mm as a new float32 array (0 = not hand / no data).

    Args:
        depth_mm: ``(H, W)`` depth in mm, 0 = no data.
        band_mm: the hand's depth extent behind its nearest pixel (> 0).
        max_depth_mm: farther pixels are no data.
        min_blob_px: blobs with fewer pixels are noise, never the hand (>= 1). When every blob is
            smaller, all of them stay candidates (the nearest hand-like one is kept).
        mask: optional ``(H, W)`` bool, True where the hand may be (a user's segmentation).
        focal_px: the camera's focal length in pixels, ``fx`` or ``(fx, fy)``; enables the metric
            size test. ``None`` (default): only the border test (see the module docstring).
        max_area_m2: blobs whose metric area ``sum(z**2) / (fx * fy)`` exceeds this are not the
            hand (> 0, in m^2; ``inf`` turns the test off). Used only with ``focal_px``.
        max_border_fraction: blobs covering more than this fraction of the image's outermost
            pixel ring are not the hand (0..1; 1 turns the test off).

    A frame with no valid pixel, or whose blobs in the band are none of them hand-like, gives an
    all-zero frame (no hand seen); the environment reports it as ``info["observed_pixels"] == 0``
    rather than failing.
    """
    depth = np.asarray(depth_mm, dtype=np.float32)
    if depth.ndim != 2:
        raise ValueError(f"depth_mm must be one (H, W) frame, got shape {depth.shape}")
    positive_number("band_mm", band_mm)
    integer("min_blob_px", min_blob_px, whole_floats=True)
    focal = _focal_pair(focal_px)
    if not max_area_m2 > 0:  # also refuses NaN
        raise ValueError(f"max_area_m2 must be > 0 (m^2; inf turns the size test off), got {max_area_m2!r}")
    if not 0 <= max_border_fraction <= 1:
        raise ValueError(f"max_border_fraction must be in [0, 1] (1 turns the border test off), got "
                         f"{max_border_fraction!r}")
    valid = np.isfinite(depth) & (depth > 0) & (depth <= max_depth_mm)
    if mask is not None:
        mask = np.asarray(mask)
        if mask.shape != depth.shape:
            raise ValueError(f"mask has shape {mask.shape}, expected the frame's {depth.shape}")
        valid &= mask.astype(bool)
    out = np.zeros_like(depth)
    if not valid.any():
        return out
    keep = _nearest_blob(depth, valid, band_mm, int(min_blob_px),
                         lambda blob: _hand_like(depth, blob, focal, max_area_m2, max_border_fraction))
    if keep is not None:
        out[keep] = depth[keep]
    return out


def blob_area_m2(depth_mm: np.ndarray, blob: np.ndarray, focal_px: float | tuple[float, float]) -> float:
    """The metric area (m^2) of the pixels ``blob`` of ``depth_mm`` seen as surfaces facing the camera."""
    fx, fy = _focal_pair(focal_px)
    z = np.asarray(depth_mm, dtype=np.float64)[blob]
    return float(np.dot(z, z) / (fx * fy) / 1e6)


def border_fraction(blob: np.ndarray) -> float:
    """The fraction of the image's outermost pixel ring that ``blob`` (``(H, W)`` bool) covers."""
    blob = np.asarray(blob, dtype=bool)
    height, width = blob.shape
    if height <= 2 or width <= 2:  # every pixel is on the border
        return float(blob.mean())
    touching = (np.count_nonzero(blob[0]) + np.count_nonzero(blob[-1]) + np.count_nonzero(blob[1:-1, 0])
                + np.count_nonzero(blob[1:-1, -1]))
    return touching / (2 * (height + width) - 4)


def _focal_pair(focal_px: float | tuple[float, float] | None) -> tuple[float, float] | None:
    if focal_px is None:
        return None
    try:
        values = np.asarray(focal_px, dtype=np.float64).ravel()
    except (TypeError, ValueError):
        values = np.array([])
    if values.size == 1:
        values = np.repeat(values, 2)
    if values.size != 2 or not np.all(np.isfinite(values)) or np.any(values <= 0):
        raise ValueError(f"focal_px must be a focal length > 0 in pixels, fx or (fx, fy), got {focal_px!r}")
    return float(values[0]), float(values[1])


def _hand_like(depth: np.ndarray, blob: np.ndarray, focal: tuple[float, float] | None, max_area_m2: float,
               max_border_fraction: float) -> bool:
    if border_fraction(blob) > max_border_fraction:
        return False
    return focal is None or blob_area_m2(depth, blob, focal) <= max_area_m2


def _components(mask: np.ndarray, min_blob_px: int) -> list[np.ndarray]:
    """8-connected blobs of ``mask`` with at least ``min_blob_px`` pixels (all blobs if none is that large)."""
    count, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    sizes = stats[1:, cv2.CC_STAT_AREA]
    keep = [k + 1 for k in np.flatnonzero(sizes >= min_blob_px)] or list(range(1, count))
    return [labels == k for k in keep]


def _near_depth(depth: np.ndarray, blob: np.ndarray) -> float:
    """A blob's near depth: the 5th percentile, so a few stray pixels do not decide it."""
    return float(np.percentile(depth[blob], 5))


def _nearest_blob(depth: np.ndarray, valid: np.ndarray, band_mm: float, min_blob_px: int,
                  hand_like: Callable[[np.ndarray], bool]) -> np.ndarray | None:
    """The hand-like blob nearest the camera among the blobs of the pixels within the band behind the near
    depth (``None``: none is hand-like)."""
    values = depth[valid]
    k = min(min_blob_px, values.size) - 1
    near = float(np.partition(values, k)[k])  # the min_blob_px-th nearest pixel: stray pixels cannot set it
    in_band = valid & (depth <= near + band_mm)
    blobs = [blob for blob in _components(in_band, min_blob_px) if hand_like(blob)]
    return min(blobs, key=lambda blob: _near_depth(depth, blob)) if blobs else None
