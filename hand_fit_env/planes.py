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


def _points_at(depth_mm: np.ndarray, camera: Camera, pixels: np.ndarray) -> np.ndarray:
    """``(N, 3)`` float64 camera-frame points (mm) of the flat pixel indices ``pixels`` ``(N,)`` of ``depth_mm``
    ``(H, W)``: :func:`back_project`'s values at those pixels, the others not computed."""
    depth = np.asarray(depth_mm, dtype=np.float64).reshape(-1)[pixels]
    rows, cols = np.divmod(pixels, depth_mm.shape[1])
    return np.stack([(cols.astype(np.float64) - camera.cx) / camera.fx * depth,
                     (rows.astype(np.float64) - camera.cy) / camera.fy * depth, depth], axis=-1)


def _tolerance(depth_mm: np.ndarray) -> np.ndarray:
    return TOLERANCE_MM + TOLERANCE_PER_M2 * (np.asarray(depth_mm, dtype=np.float64) / 1000.0) ** 2


def _planes_through(triples: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The planes through each of ``triples`` ``(K, 3, 3)`` (three points each, mm), the camera on the positive
    side: unit normals ``(K, 3)``, offsets ``(K,)`` and whether the three points span a plane ``(K,)`` (those in
    line have a zero normal)."""
    normal = np.cross(triples[:, 1] - triples[:, 0], triples[:, 2] - triples[:, 0])
    length = np.sqrt(np.einsum("ij,ij->i", normal, normal))
    spans = length >= 1e-9
    normal = normal / np.where(spans, length, 1.0)[:, None]
    normal[~spans] = 0.0
    offset = np.einsum("ij,ij->i", normal, triples[:, 0])
    flip = offset > 0
    normal[flip], offset[flip] = -normal[flip], -offset[flip]
    return normal, offset, spans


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
    points = _points_at(depth, camera, valid)  # the valid pixels' points, in the order of valid
    chosen = np.linspace(0, valid.size - 1, min(SAMPLE_POINTS, valid.size)).astype(np.int64)
    sample, tolerance = points[chosen], _tolerance(depth.reshape(-1)[valid[chosen]])
    rng = np.random.default_rng(SEED)
    draws = np.stack([rng.choice(sample.shape[0], 3, replace=False) for _ in range(ITERATIONS)])
    normals, offsets, spans = _planes_through(sample[draws])
    # every plane's inliers at once: (candidates, planes)
    counts = np.count_nonzero(np.abs(sample @ normals.T - offsets) <= tolerance[:, None], axis=0)
    counts[~spans] = 0
    k = int(np.argmax(counts))  # the first of the most inliers, as a loop keeping only a larger count would
    if counts[k] == 0:
        return None
    best = (normals[k], float(offsets[k]))
    inliers = np.abs(sample @ best[0] - best[1]) <= tolerance
    normal, offset = _refit(sample[inliers]) if np.count_nonzero(inliers) >= 3 else best
    on_plane = np.abs(points @ normal - offset) <= _tolerance(depth.reshape(-1)[valid])
    z = depth.reshape(-1)[valid][on_plane] / 1000.0
    area = float(np.sum(z * z) / (camera.fx * camera.fy))
    return Plane(normal, offset, area) if area > MIN_PLANE_AREA_M2 else None


def remove_planes(depth_mm: np.ndarray, camera: Camera) -> tuple[np.ndarray, list[Plane]]:
    """``depth_mm`` ``(H, W)`` without the points on or behind its large planes (module docstring), as a new
    float32 array, and the planes removed (at most :data:`MAX_PLANES`)."""
    depth = np.array(depth_mm, dtype=np.float32, copy=True, order="C")  # C order: reshape(-1) is a view
    planes = []
    for _ in range(MAX_PLANES):
        plane = find_plane(depth, camera)
        if plane is None:
            break
        valid = np.flatnonzero(depth > 0)
        values = depth.reshape(-1)[valid]
        behind = _points_at(depth, camera, valid) @ plane.normal - plane.offset <= _tolerance(values)
        depth.reshape(-1)[valid[behind]] = 0.0
        planes.append(plane)
    return depth, planes
