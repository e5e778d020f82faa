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
   ``min_blob_px``, and returns the blob nearest the camera (by its 5th depth
   percentile); a second object in the band that does not touch the hand in the
   image is dropped.
"""

from __future__ import annotations

import cv2
import numpy as np


def segment_depth_band(
    depth_mm: np.ndarray,
    band_mm: float = 150.0,
    max_depth_mm: float = 2000.0,
    *,
    min_blob_px: int = 20,
    mask: np.ndarray | None = None,
) -> np.ndarray:
    """The segmented hand of one ``(H, W)`` frame in mm as a new float32 array (0 = not hand / no data).

    Args:
        depth_mm: ``(H, W)`` depth in mm, 0 = no data.
        band_mm: the hand's depth extent behind its nearest pixel (> 0).
        max_depth_mm: farther pixels are no data.
        min_blob_px: blobs with fewer pixels are noise, never the hand (>= 1). When every blob is
            smaller, the largest is kept.
        mask: optional ``(H, W)`` bool, True where the hand may be (a user's segmentation).

    A frame with no valid pixel gives an all-zero frame (no hand seen); the environment
    reports it as ``info["observed_pixels"] == 0`` rather than failing.
    """
    depth = np.asarray(depth_mm, dtype=np.float32)
    if depth.ndim != 2:
        raise ValueError(f"depth_mm must be one (H, W) frame, got shape {depth.shape}")
    if not np.isfinite(band_mm) or band_mm <= 0:
        raise ValueError(f"band_mm must be a finite number > 0, got {band_mm!r}")
    if int(min_blob_px) != min_blob_px or min_blob_px < 1:
        raise ValueError(f"min_blob_px must be an integer >= 1, got {min_blob_px!r}")
    valid = np.isfinite(depth) & (depth > 0) & (depth <= max_depth_mm)
    if mask is not None:
        mask = np.asarray(mask)
        if mask.shape != depth.shape:
            raise ValueError(f"mask has shape {mask.shape}, expected the frame's {depth.shape}")
        valid &= mask.astype(bool)
    out = np.zeros_like(depth)
    if not valid.any():
        return out
    keep = _nearest_blob(depth, valid, band_mm, int(min_blob_px))
    out[keep] = depth[keep]
    return out


def _components(mask: np.ndarray, min_blob_px: int) -> list[np.ndarray]:
    """8-connected blobs of ``mask`` with at least ``min_blob_px`` pixels (all blobs if none is that large)."""
    count, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    sizes = stats[1:, cv2.CC_STAT_AREA]
    keep = [k + 1 for k in np.flatnonzero(sizes >= min_blob_px)] or list(range(1, count))
    return [labels == k for k in keep]


def _near_depth(depth: np.ndarray, blob: np.ndarray) -> float:
    """A blob's near depth: the 5th percentile, so a few stray pixels do not decide it."""
    return float(np.percentile(depth[blob], 5))


def _nearest_blob(depth: np.ndarray, valid: np.ndarray, band_mm: float, min_blob_px: int) -> np.ndarray:
    """The blob nearest the camera among the blobs of the pixels within the band behind the near depth."""
    values = depth[valid]
    k = min(min_blob_px, values.size) - 1
    near = float(np.partition(values, k)[k])  # the min_blob_px-th nearest pixel: stray pixels cannot set it
    in_band = valid & (depth <= near + band_mm)
    return min(_components(in_band, min_blob_px), key=lambda blob: _near_depth(depth, blob))
