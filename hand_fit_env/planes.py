"""Large planes in a depth frame: a table the hand rests on, a wall or a body behind it, found and removed.

A depth band (:mod:`hand_fit_env.segmentation`) keeps what is near the hand in depth; a table the hand touches is
near it at the contact and nearer than it in front of it, so the band alone keeps the table's near edge or joins
the table to the hand. :func:`remove_planes` finds the frame's planes by RANSAC (Fischler & Bolles 1981) on the
back-projected points, as trackers of the field remove a table by a plane fit, and removes every point on or
behind a plane whose inliers cover more than :data:`MIN_PLANE_AREA_M2` (four times the largest area the
bundled hand covers at any pose, so a palm seen flat is never taken for a plane):

1. the valid pixels are back-projected through the camera (mm, camera frame); at most :data:`SAMPLE_POINTS` of
   them, evenly spaced, are the candidates;
2. :data:`ITERATIONS` planes through three candidates drawn with a fixed seed (so a frame always gives the same
   result) are scored by their inliers, the candidates within the tolerance of the plane; the tolerance is
   :data:`TOLERANCE_MM` plus :data:`TOLERANCE_PER_M2` times the squared depth in m^2 (a depth sensor's axial
   noise grows with the square of the distance);
3. the best plane is refitted to its inliers by least squares (the smallest principal axis) and kept where its
   inliers, over the whole frame, cover more than :data:`MIN_PLANE_AREA_M2`; its pixels on or behind it (the
   camera's side is in front) are removed, and the search repeats for at most :data:`MAX_PLANES` planes.

The hand's pixels within the tolerance of a plane it touches go with it (the contact strip); the rest stay.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hand_fit_env.camera import Camera

#: a plane's inliers must cover more than this (m^2): 4x the bundled hand's largest area (0.0155 m^2)
MIN_PLANE_AREA_M2 = 0.06
#: candidates for the RANSAC search, evenly spaced over the valid pixels
SAMPLE_POINTS = 4000
#: planes tried per search
ITERATIONS = 150
#: inlier tolerance (mm) at the camera, and its growth with the squared depth (mm per m^2)
TOLERANCE_MM = 6.0
TOLERANCE_PER_M2 = 4.0
#: planes removed at most per frame (a table and a wall)
MAX_PLANES = 2
#: the RANSAC draws' seed (the same frame gives the same planes)
SEED = 20261225


@dataclass(frozen=True)
class Plane:
    """``normal . P = offset`` with ``|normal| = 1`` and the camera (the origin) on the positive side
    (``offset < 0``); ``area_m2``: what its inliers cover."""

    normal: np.ndarray
    offset: float
    area_m2: float


def back_project(depth_mm: np.ndarray, camera: Camera) -> np.ndarray:
    """``(H, W, 3)`` float64 camera-frame points (mm) of ``depth_mm`` ``(H, W)`` (0 where no data)."""
    depth = np.asarray(depth_mm, dtype=np.float64)
    rows, cols = np.indices(depth.shape, dtype=np.float64)
    return np.stack([(cols - camera.cx) / camera.fx * depth, (rows - camera.cy) / camera.fy * depth, depth], axis=-1)


def _tolerance(depth_mm: np.ndarray) -> np.ndarray:
    return TOLERANCE_MM + TOLERANCE_PER_M2 * (np.asarray(depth_mm, dtype=np.float64) / 1000.0) ** 2


def _plane_through(points: np.ndarray) -> tuple[np.ndarray, float] | None:
    """The plane through three points ``(3, 3)`` (camera on the positive side), ``None`` where they are in line."""
    normal = np.cross(points[1] - points[0], points[2] - points[0])
    length = np.linalg.norm(normal)
    if length < 1e-9:
        return None
    normal = normal / length
    offset = float(normal @ points[0])
    return (-normal, -offset) if offset > 0 else (normal, offset)


def _refit(points: np.ndarray) -> tuple[np.ndarray, float]:
    """The least-squares plane of ``points`` ``(N, 3)``: through their mean, normal to the smallest principal
    axis (camera on the positive side)."""
    centre = points.mean(axis=0)
    normal = np.linalg.svd(points - centre, full_matrices=False)[2][-1]
    offset = float(normal @ centre)
    return (-normal, -offset) if offset > 0 else (normal, offset)


def find_plane(depth_mm: np.ndarray, camera: Camera) -> Plane | None:
    """The largest plane of ``depth_mm`` ``(H, W)`` whose inliers cover more than :data:`MIN_PLANE_AREA_M2`
    (module docstring), or ``None``."""
    depth = np.asarray(depth_mm, dtype=np.float64)
    valid = np.flatnonzero(depth > 0)
    if valid.size < 3:
        return None
    points = back_project(depth, camera).reshape(-1, 3)
    candidates = valid[np.linspace(0, valid.size - 1, min(SAMPLE_POINTS, valid.size)).astype(np.int64)]
    sample, tolerance = points[candidates], _tolerance(depth.reshape(-1)[candidates])
    rng = np.random.default_rng(SEED)
    best, best_count = None, 0
    for _ in range(ITERATIONS):
        plane = _plane_through(sample[rng.choice(sample.shape[0], 3, replace=False)])
        if plane is None:
            continue
        count = int(np.count_nonzero(np.abs(sample @ plane[0] - plane[1]) <= tolerance))
        if count > best_count:
            best, best_count = plane, count
    if best is None:
        return None
    inliers = np.abs(sample @ best[0] - best[1]) <= tolerance
    normal, offset = _refit(sample[inliers]) if np.count_nonzero(inliers) >= 3 else best
    on_plane = np.abs(points[valid] @ normal - offset) <= _tolerance(depth.reshape(-1)[valid])
    z = depth.reshape(-1)[valid][on_plane] / 1000.0
    area = float(np.sum(z * z) / (camera.fx * camera.fy))
    return Plane(normal, offset, area) if area > MIN_PLANE_AREA_M2 else None


def remove_planes(depth_mm: np.ndarray, camera: Camera) -> tuple[np.ndarray, list[Plane]]:
    """``depth_mm`` ``(H, W)`` without the points on or behind its large planes (module docstring), as a new
    float32 array, and the planes removed (at most :data:`MAX_PLANES`)."""
    depth = np.array(depth_mm, dtype=np.float32, copy=True)
    planes = []
    for _ in range(MAX_PLANES):
        plane = find_plane(depth, camera)
        if plane is None:
            break
        points = back_project(depth, camera)
        behind = (depth > 0) & (points @ plane.normal - plane.offset <= _tolerance(depth))
        depth[behind] = 0.0
        planes.append(plane)
    return depth, planes
