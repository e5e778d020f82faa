"""The forearm cut: the observed pixels beyond the previous estimate's wrist plane are not the hand.

A depth segmentation keeps the forearm: it is joined to the hand and within the hand's depth band. The tracker's
model is the hand alone, so the silhouette term of eq. (1) (Li & Zhou 2014, section 3) counts the forearm's
pixels as "observed only" and pulls the palm down the arm to explain them, and a shape calibration stretches the
hand over it. Trackers of the field mark where the hand ends (a wristband, Tagliasacchi et al. 2015) or crop
around the hand. Here the cut follows the track: the plane through the previous estimate's ``wrist`` keypoint,
normal to the palm's long axis (from midway between the middle and ring fingers' MCP joints, the palm's centre
line, to the wrist), moved ``margin_mm`` towards the
forearm; every observed pixel whose 3-D point (back-projected through the camera) lies beyond it is set to 0
(no hand) before the frame is scored. The hand itself lies on the fingers' side of the plane (the palm's heel
reaches about 6 mm past the wrist keypoint; the margin covers that, a calibrated hand's other proportions and
the previous frame's motion).

Between the plane moved :data:`DEFAULT_ONE_SIDED_MM` and the cut, the observed pixels are kept but scored
one-sided (:mod:`hand_fit_env.objective`): they count where a hypothesis draws on them and are never missed.
The strip of forearm the margin leaves then does not pull the palm down the arm, and the palm's heel, which
reaches past the wrist keypoint, is still scored where it lies on observed depth.

A cut that would take away more than :data:`MAX_CUT_FRACTION` of the observed hand is not made (the previous
estimate is then likely lost, or the hand is seen end-on along the arm); the frame is scored whole and a warning
names it.

Where no estimate is known yet (a recording's first frame, whose pose the tracker guesses from the observed
blob), :func:`cut_at_hand_length` cuts from the blob alone: a forearm leaves the image, so the blob's far end from
where it touches the image border is the hand's fingertips, and the hand ends one hand length (the model's,
fingertip to wrist) plus the margin from there along the line to the border.
"""

from __future__ import annotations

import logging

import numpy as np

from hand_fit_env.camera import Camera
from optimizers.checks import number

logger = logging.getLogger(__name__)

#: the cut's plane lies this far (mm) beyond the previous estimate's wrist keypoint, towards the forearm
DEFAULT_FOREARM_CUT_MM = 15.0
#: the observed pixels beyond the wrist plane moved this far (mm) towards the forearm, up to the cut, are scored
#: one-sided
DEFAULT_ONE_SIDED_MM = 5.0
#: a cut that would remove more than this fraction of the observed pixels is not made
MAX_CUT_FRACTION = 0.75


def resolve_forearm_cut(forearm_cut_mm: float | str | None, has_surroundings: bool) -> float | None:
    """``"auto"`` -> :data:`DEFAULT_FOREARM_CUT_MM` where the frames may show a forearm (a recording, a synthetic
    sequence drawn with a scene), ``None`` (no cut) for a synthetic hand alone; a finite number (mm, any sign:
    negative cuts into the palm) or ``None`` as given; anything else a ``ValueError``."""
    if forearm_cut_mm == "auto":
        return DEFAULT_FOREARM_CUT_MM if has_surroundings else None
    if forearm_cut_mm is None:
        return None
    if isinstance(forearm_cut_mm, str):
        raise ValueError(f"forearm_cut_mm must be 'auto', None or a number (mm), got {forearm_cut_mm!r}")
    return number("forearm_cut_mm", forearm_cut_mm)


def resolve_one_sided(one_sided_mm: float | str | None, cut_mm: float | None) -> float | None:
    """``"auto"`` -> :data:`DEFAULT_ONE_SIDED_MM` where the forearm cut ``cut_mm`` is on, ``None`` (no one-sided
    pixels) where it is off; a finite number (mm) or ``None`` as given; anything else a ``ValueError``."""
    if one_sided_mm == "auto":
        return None if cut_mm is None else DEFAULT_ONE_SIDED_MM
    if one_sided_mm is None:
        return None
    if isinstance(one_sided_mm, str):
        raise ValueError(f"forearm_one_sided_mm must be 'auto', None or a number (mm), got {one_sided_mm!r}")
    return number("forearm_one_sided_mm", one_sided_mm)


def wrist_plane(keypoints_mm: np.ndarray, names: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
    """``(point, normal)``: the ``wrist`` keypoint ``(3,)`` mm and the unit normal ``(3,)`` pointing from midway
    between the ``middle_mcp`` and ``ring_mcp`` keypoints to it (towards the forearm), from one hand's ``(K, 3)``
    keypoints named ``names``."""
    points = np.asarray(keypoints_mm, dtype=np.float64)
    wrist = points[names.index("wrist")]
    axis = wrist - (points[names.index("middle_mcp")] + points[names.index("ring_mcp")]) / 2.0
    return wrist, axis / np.linalg.norm(axis)


def beyond_plane(depth_mm: np.ndarray, camera: Camera, point: np.ndarray, normal: np.ndarray,
                 margin_mm: float) -> np.ndarray:
    """``(H, W)`` bool: the pixels with depth whose back-projected point ``P`` (mm, camera frame) has
    ``normal . (P - point) > margin_mm``."""
    depth = np.asarray(depth_mm, dtype=np.float64)
    rows, cols = np.nonzero(depth > 0)  # the frame's few hand pixels only
    ray_x, ray_y = (cols - camera.cx) / camera.fx, (rows - camera.cy) / camera.fy  # P = z (ray_x, ray_y, 1)
    distance = depth[rows, cols] * (normal[0] * ray_x + normal[1] * ray_y + normal[2]) - float(normal @ point)
    beyond = np.zeros(depth.shape, dtype=bool)
    far = distance > margin_mm
    beyond[rows[far], cols[far]] = True
    return beyond


def cut_forearm(depth_mm: np.ndarray, camera: Camera, keypoints_mm: np.ndarray, names: tuple[str, ...],
                margin_mm: float, frame: int) -> tuple[np.ndarray, int]:
    """``depth_mm`` ``(H, W)`` with the pixels beyond the wrist plane of ``keypoints_mm`` (the previous estimate's
    ``(K, 3)``, named ``names``) set to 0, and how many were; the frame unchanged (and a warning naming
    ``frame``) where that would remove more than :data:`MAX_CUT_FRACTION` of its pixels."""
    point, normal = wrist_plane(keypoints_mm, names)
    cut = beyond_plane(depth_mm, camera, point, normal, margin_mm)
    removed, seen = int(np.count_nonzero(cut)), int(np.count_nonzero(depth_mm))
    if removed == 0:
        return depth_mm, 0
    if removed > MAX_CUT_FRACTION * seen:
        logger.warning("frame %d: the forearm cut at the previous estimate's wrist would remove %d of the %d hand "
                       "pixels (more than %.0f %%); the frame is scored whole (the track may be lost)", frame,
                       removed, seen, 100 * MAX_CUT_FRACTION)
        return depth_mm, 0
    out = np.array(depth_mm, copy=True)
    out[cut] = 0
    return out, removed


def one_sided_strip(depth_mm: np.ndarray, camera: Camera, keypoints_mm: np.ndarray, names: tuple[str, ...],
                    margin_mm: float) -> np.ndarray | None:
    """``(H, W)`` bool: the observed pixels of ``depth_mm`` ``(H, W)`` (a frame the cut has already been applied
    to) beyond the wrist plane of ``keypoints_mm`` (the previous estimate's ``(K, 3)``, named ``names``) moved
    ``margin_mm`` towards the forearm, to be scored one-sided; ``None`` where there are none, or where they would
    be more than :data:`MAX_CUT_FRACTION` of the observed pixels (as the cut, the estimate is then likely lost)."""
    point, normal = wrist_plane(keypoints_mm, names)
    strip = beyond_plane(depth_mm, camera, point, normal, margin_mm)
    marked = int(np.count_nonzero(strip))
    if marked == 0 or marked > MAX_CUT_FRACTION * np.count_nonzero(depth_mm):
        return None
    return strip


def _ring(shape: tuple[int, int], width: int = 2) -> np.ndarray:
    """``(H, W)`` bool: the image's outer ``width`` pixels."""
    ring = np.ones(shape, dtype=bool)
    ring[width:-width, width:-width] = False
    return ring


def cut_at_hand_length(depth_mm: np.ndarray, camera: Camera, hand_length_mm: float,
                       margin_mm: float) -> tuple[np.ndarray, int]:
    """``depth_mm`` ``(H, W)`` without what lies beyond one hand from the blob's far end (module docstring), and
    how many pixels were removed; unchanged where the blob does not touch the image border (no forearm leaves
    the image) or the cut would remove more than :data:`MAX_CUT_FRACTION` of it."""
    depth = np.asarray(depth_mm, dtype=np.float64)
    seen = depth > 0
    border = seen & _ring(depth.shape)
    if not border.any():
        return depth_mm, 0
    rows, cols = np.nonzero(seen)
    z = depth[rows, cols]
    points = np.stack([(cols - camera.cx) / camera.fx * z, (rows - camera.cy) / camera.fy * z, z], axis=1)
    on_border = border[rows, cols]
    exit_point = points[on_border].mean(axis=0)
    reach = np.linalg.norm(points - exit_point, axis=1)
    far = points[reach >= np.percentile(reach, 99.0)].mean(axis=0)  # the fingertips' end, robust to a stray pixel
    axis = exit_point - far
    length = float(np.linalg.norm(axis))
    if length <= hand_length_mm + margin_mm:  # the whole blob is within one hand of its far end
        return depth_mm, 0
    beyond = (points - far) @ (axis / length) > hand_length_mm + margin_mm
    removed = int(np.count_nonzero(beyond))
    if removed > MAX_CUT_FRACTION * z.size:
        return depth_mm, 0
    out = np.array(depth_mm, copy=True)
    out[rows[beyond], cols[beyond]] = 0
    return out, removed
