"""Hand segmentation of a depth frame by a depth band (paper section 3)."""

from __future__ import annotations

import numpy as np


def segment_depth_band(depth_mm: np.ndarray, band_mm: float = 150.0, max_depth_mm: float = 2000.0) -> np.ndarray:
    """Keep the pixels within ``band_mm`` behind the nearest valid pixel.

    The hand is taken to be the object nearest the camera. Pixels with no data
    (0), beyond ``max_depth_mm``, or farther than ``nearest + band_mm`` become 0.
    Returns a new ``(H, W)`` float32 array in mm.
    """
    depth = np.asarray(depth_mm, dtype=np.float32)
    valid = (depth > 0) & (depth <= max_depth_mm)
    out = np.zeros_like(depth)
    if not valid.any():
        return out
    nearest = depth[valid].min()
    keep = valid & (depth <= nearest + band_mm)
    out[keep] = depth[keep]
    return out
