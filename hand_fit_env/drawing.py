"""Pictures of depth frames and estimates (used by ``env.render()`` and the CLI)."""

from __future__ import annotations

import cv2
import numpy as np


def colorize_depth(depth_mm: np.ndarray, near_mm: float | None = None, far_mm: float | None = None) -> np.ndarray:
    """``(H, W)`` depth in mm -> ``(H, W, 3)`` uint8 RGB; no data is black.

    Near is bright, far is dark (``cv2.COLORMAP_TURBO``), over ``[near_mm, far_mm]``
    (default: the valid pixels' range).
    """
    depth = np.asarray(depth_mm, dtype=np.float32)
    valid = depth > 0
    rgb = np.zeros(depth.shape + (3,), dtype=np.uint8)
    if not valid.any():
        return rgb
    near = float(depth[valid].min()) if near_mm is None else near_mm
    far = float(depth[valid].max()) if far_mm is None else far_mm
    span = max(far - near, 1e-6)
    scaled = np.clip((far - depth) / span, 0.0, 1.0)
    gray = (40 + 215 * scaled).astype(np.uint8)
    bgr = cv2.applyColorMap(gray, cv2.COLORMAP_TURBO)
    rgb[valid] = bgr[valid][:, ::-1]
    return rgb


def silhouette_overlay(observed_mm: np.ndarray, rendered_mm: np.ndarray) -> np.ndarray:
    """Observed silhouette in red, rendered in green, overlap yellow: ``(H, W, 3)`` uint8."""
    rgb = np.zeros(np.shape(observed_mm) + (3,), dtype=np.uint8)
    rgb[..., 0] = np.where(np.asarray(observed_mm) > 0, 230, 0)
    rgb[..., 1] = np.where(np.asarray(rendered_mm) > 0, 230, 0)
    return rgb


def side_by_side(observed_mm: np.ndarray, rendered_mm: np.ndarray, label: str | None = None) -> np.ndarray:
    """Observed depth | rendered estimate | silhouette overlay, ``(H, 3W, 3)`` uint8 RGB.

    The observed panel carries the estimate's silhouette contour in white; ``label``
    (e.g. ``"frame 12"``) is written on every panel.
    """
    observed_mm = np.asarray(observed_mm, dtype=np.float32)
    rendered_mm = np.asarray(rendered_mm, dtype=np.float32)
    both = np.concatenate([observed_mm[observed_mm > 0], rendered_mm[rendered_mm > 0]])
    near = float(both.min()) if both.size else None
    far = float(both.max()) if both.size else None
    observed_panel = np.ascontiguousarray(colorize_depth(observed_mm, near, far))
    contours, _ = cv2.findContours((rendered_mm > 0).astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    cv2.drawContours(observed_panel, contours, -1, (255, 255, 255), 1)
    panels = [observed_panel, colorize_depth(rendered_mm, near, far), silhouette_overlay(observed_mm, rendered_mm)]
    width = observed_mm.shape[1]
    image = np.ascontiguousarray(np.concatenate(panels, axis=1))
    if label:
        scale = max(0.3, observed_mm.shape[0] / 480.0)
        for k in range(3):
            cv2.putText(image, label, (k * width + 4, int(18 * scale) + 2), cv2.FONT_HERSHEY_SIMPLEX, 0.6 * scale,
                        (255, 255, 255), 1, cv2.LINE_AA)
    return image
