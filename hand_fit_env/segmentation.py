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
   pieces (8-connectivity, OpenCV connected components), and takes as the **seed** the
   hand-like (below) piece of at least ``min_blob_px`` pixels nearest the camera (by its
   5th depth percentile); a piece nearer than the seed that is not hand-like is passed over.
   When no piece is hand-like the frame has **no hand**: the result is all zero, as for an
   empty frame;
5. keeps the hand whole: a hole (no data) or a shadow across a finger cuts it into pieces,
   so the pieces of the band that lie near the kept pixels join them, of any size (a finger
   tip cut off by a shadow may be a few pixels), repeatedly until none is left, so a hand
   cut into three pieces comes back whole and it does not matter which piece is the seed.
   A piece joins when

   - **near in the image**: it comes within ``JOIN_GAP_MM`` (15 mm) of the kept pixels,
     measured at the seed's near depth ``z``: an elliptical dilation of half-axes
     ``15 mm * fx / z`` and ``15 mm * fy / z`` pixels, but at least ``JOIN_GAP_MIN_PX`` (4 px,
     so a hole 3 pixels wide is bridged at any depth; 8 px for a hand at 600 mm in a 320 x 240
     Kinect image);
   - **near in depth**: where they come closest (the pixels of either side within 1 px of the
     closest approach) their median depths differ by at most ``JOIN_STEP_MM`` (60 mm). The
     bundled hand cut by holes and turned up to 60 degrees about both image axes has steps of
     at most 56 mm; a wall or an object 100 mm behind the hand does not join;
   - **still hand-like**: the kept pixels with the piece pass the hand-like tests below, so a
     wall, a desk or a torso next to the hand within the band never joins it (the seed alone
     is hand-like, so the result always is).

   Without ``focal_px`` the Kinect v1 field of view (``fx = fy = 0.9 W`` for an image ``W``
   pixels wide, :data:`DEFAULT_FOCAL_PER_WIDTH`) stands in for the camera in this step: for
   the gap and for the size test of what joins (not for the seed). A second object in the
   band farther than the gap from the hand in the image is dropped.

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

Without ``focal_px`` only the border test applies to the seed (a large object in mid-image,
e.g. a torso, is then still taken for the hand). Give ``focal_px`` (the camera's ``fx, fy``)
for both tests. A hand that touches a background within ``band_mm`` in the image is
merged with it; when that merged blob is not hand-like the frame is reported as no hand,
so a smaller ``band_mm`` is the remedy.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from optimizers.checks import integer, positive_number

#: default upper bound on a hand blob's metric area (m^2): a hand with a forearm stub is well under it
MAX_HAND_AREA_M2 = 0.06
#: default upper bound on the fraction of the image's border pixels a hand blob may cover
MAX_HAND_BORDER_FRACTION = 0.5
#: pieces of the band this close to the kept hand in the image (mm at the seed's near depth) join it
JOIN_GAP_MM = 15.0
#: ... and at least this close in pixels, so a hole 3 pixels wide is bridged at any depth
JOIN_GAP_MIN_PX = 4
#: ... when their median depths where they come closest differ by at most this (mm)
JOIN_STEP_MM = 60.0
#: the focal length in pixels per image column that stands in without ``focal_px`` (Kinect v1: 575.8 / 640)
DEFAULT_FOCAL_PER_WIDTH = 575.8 / 640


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
    """The segmented hand of one ``(H, W)`` frame in mm as a new float32 array (0 = not hand / no data): the
    nearest hand-like piece of the band with the pieces a hole or a shadow cut off it (module docstring).

    Args:
        depth_mm: ``(H, W)`` depth in mm, 0 = no data.
        band_mm: the hand's depth extent behind its nearest pixel (> 0).
        max_depth_mm: farther pixels are no data.
        min_blob_px: pieces with fewer pixels are noise, never the seed (>= 1); they are kept only
            where they join the hand (a fingertip cut off by a shadow). When every piece is smaller,
            all of them may be the seed.
        mask: optional ``(H, W)`` bool, True where the hand may be (a user's segmentation).
        focal_px: the camera's focal length in pixels, ``fx`` or ``(fx, fy)``; enables the metric
            size test and scales the joining gap. ``None`` (default): only the border test for the
            seed, and the Kinect v1 field of view stands in for joining pieces (module docstring).
        max_area_m2: blobs whose metric area ``sum(z**2) / (fx * fy)`` exceeds this are not the
            hand (> 0, in m^2; ``inf`` turns the test off). Without ``focal_px`` it applies to the
            joined hand only.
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
    keep = _hand_pixels(depth, valid, band_mm, int(min_blob_px), focal, max_area_m2, max_border_fraction)
    if keep is not None:
        out[keep] = depth[keep]
    return out


#: the median depth (mm) below which a frame's depth is taken to be in other units (a Kinect sees from 400 mm)
IMPLAUSIBLY_NEAR_MM = 150.0


def no_hand_reason(depth_mm: np.ndarray, band_mm: float | None, max_depth_mm: float,
                   focal_px: tuple[float, float], mask: np.ndarray | None = None, min_blob_px: int = 20) -> str:
    """Why :func:`segment_depth_band` (or, with ``band_mm=None``, the depth limit alone) found no hand in
    ``depth_mm`` ``(H, W)`` mm: no data at all, every pixel beyond ``max_depth_mm``, depth too near to be in
    millimetres, or the nearest object in the band too large or too much on the image border to be a hand
    (a wall, a desk, a body within the band). One sentence with the option that changes it."""
    depth = np.asarray(depth_mm, dtype=np.float32)
    data = np.isfinite(depth) & (depth > 0)
    if mask is not None:
        data &= np.asarray(mask, dtype=bool)
    if not data.any():
        return "the frame holds no depth data" + (" inside the mask" if mask is not None else "")
    valid = data & (depth <= max_depth_mm)
    if not valid.any():
        return (f"all {int(data.sum())} depth pixels lie beyond max_depth_mm = {max_depth_mm:g} (the nearest at "
                f"{float(depth[data].min()):.0f} mm): depth in other units (--depth-scale), or a far hand "
                "(--max-depth-mm)?")
    median = float(np.median(depth[valid]))
    if median < IMPLAUSIBLY_NEAR_MM:
        return (f"the depth is {median:.0f} mm in the median, nearer than a depth camera sees: depth in "
                "centimetres (--depth-scale 10) or other units?")
    if band_mm is None:
        return "no depth pixel is left"
    near = _near_depth(depth[valid], min_blob_px)  # as segment_depth_band finds it
    pieces = _Pieces.of(depth, valid & (depth <= near + band_mm))
    k = int(np.argmax(pieces.pixels[1:])) + 1
    area = pieces.z2[k] / (focal_px[0] * focal_px[1]) / 1e6
    border = pieces.border[k] / _ring_pixels(depth.shape)
    return (f"the largest object within segment_band_mm = {band_mm:g} behind the nearest depth ({near:.0f} mm) "
            f"covers {area:.3f} m^2 (a hand: at most {MAX_HAND_AREA_M2:g}) and {100 * border:.0f} % of the image "
            f"border (a hand: at most {100 * MAX_HAND_BORDER_FRACTION:.0f} %): a wall, desk or body within the "
            "band? (a smaller --segment-band-mm, or --mask)")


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


@dataclass
class _Pieces:
    """The connected pieces of the band: ``labels`` ``(H, W)`` int32 (0 = not in the band, ``k`` = piece ``k``)
    and per piece ``(count,)`` arrays: ``pixels``, ``z2`` (``sum(z**2)``, mm^2), ``border`` (pixels on the
    image's outermost ring); ``boxes`` caches bounding boxes ``(x0, y0, x1, y1)`` px (end exclusive)."""

    labels: np.ndarray
    pixels: np.ndarray
    z2: np.ndarray
    border: np.ndarray
    boxes: dict[int, tuple[int, int, int, int]]

    @classmethod
    def of(cls, depth: np.ndarray, in_band: np.ndarray) -> _Pieces:
        # connectedComponents and bincount: about 6 times faster than connectedComponentsWithStats here
        count, labels = cv2.connectedComponents(in_band.astype(np.uint8), connectivity=8)
        inside = labels[in_band]
        pixels = np.bincount(inside, minlength=count)
        z2 = np.bincount(inside, weights=np.square(depth[in_band], dtype=np.float64), minlength=count)
        if min(labels.shape) <= 2:  # every pixel is on the border
            ring = labels.ravel()
        else:
            ring = np.concatenate([labels[0], labels[-1], labels[1:-1, 0], labels[1:-1, -1]])
        return cls(labels, pixels, z2, np.bincount(ring, minlength=count), {})

    def box(self, k: int) -> tuple[int, int, int, int]:
        """Piece ``k``'s bounding box ``(x0, y0, x1, y1)`` px, end exclusive."""
        if k not in self.boxes:
            piece = self.labels == k
            cols, rows = np.flatnonzero(piece.any(axis=0)), np.flatnonzero(piece.any(axis=1))
            self.boxes[k] = (int(cols[0]), int(rows[0]), int(cols[-1]) + 1, int(rows[-1]) + 1)
        return self.boxes[k]

    def mask(self, k: int, pad: tuple[int, int] = (0, 0)) -> tuple[tuple[slice, slice], np.ndarray]:
        """Piece ``k``'s bounding box grown by ``pad`` (x, y px), clipped to the image, and its mask there."""
        x0, y0, x1, y1 = self.box(k)
        box = (slice(max(y0 - pad[1], 0), y1 + pad[1]), slice(max(x0 - pad[0], 0), x1 + pad[0]))
        return box, self.labels[box] == k

    def near_depth(self, depth: np.ndarray, k: int) -> float:
        """Piece ``k``'s near depth (mm): its 5th percentile, so a few stray pixels do not decide it."""
        box, mask = self.mask(k)
        return float(np.percentile(depth[box][mask], 5))


@dataclass(frozen=True)
class _HandLike:
    """The hand-like tests (module docstring) on a set of pieces, from their summed statistics."""

    ring_pixels: int
    focal: tuple[float, float] | None
    max_area_m2: float
    max_border_fraction: float

    def __call__(self, pieces: _Pieces, ks: list[int]) -> bool:
        if pieces.border[ks].sum() / self.ring_pixels > self.max_border_fraction:
            return False
        return self.focal is None or pieces.z2[ks].sum() / (self.focal[0] * self.focal[1]) / 1e6 <= self.max_area_m2


def _near_depth(values: np.ndarray, min_blob_px: int) -> float:
    """The near depth (mm) of valid depths ``values``: the ``min_blob_px``-th nearest, so that fewer stray near
    pixels than that cannot set it."""
    k = min(min_blob_px, values.size) - 1
    return float(np.partition(values, k)[k])


def _ring_pixels(shape: tuple[int, int]) -> int:
    """Pixels on the outermost ring of an ``(H, W)`` image (all of them where it is at most 2 thick)."""
    height, width = shape
    return height * width if height <= 2 or width <= 2 else 2 * (height + width) - 4


def _hand_pixels(depth: np.ndarray, valid: np.ndarray, band_mm: float, min_blob_px: int,
                 focal: tuple[float, float] | None, max_area_m2: float,
                 max_border_fraction: float) -> np.ndarray | None:
    """The hand's pixels ``(H, W)`` bool: the nearest hand-like piece of the band behind the near depth with
    the pieces near it (module docstring, steps 3-5); ``None`` where no piece is hand-like."""
    near = _near_depth(depth[valid], min_blob_px)
    in_band = valid & (depth <= near + band_mm)
    pieces = _Pieces.of(depth, in_band)
    width = depth.shape[1]
    ring_pixels = _ring_pixels(depth.shape)
    hand_like = _HandLike(ring_pixels, focal, max_area_m2, max_border_fraction)
    sizes = pieces.pixels[1:]
    candidates = [int(k) + 1 for k in np.flatnonzero(sizes >= min_blob_px)] or list(range(1, sizes.size + 1))
    seeds = [(pieces.near_depth(depth, k), k) for k in candidates if hand_like(pieces, [k])]
    if not seeds:
        return None
    seed_depth, seed = min(seeds)
    fx, fy = focal or (DEFAULT_FOCAL_PER_WIDTH * width,) * 2  # without a camera: the Kinect's field of view
    gap = (max(JOIN_GAP_MIN_PX, int(np.ceil(JOIN_GAP_MM * fx / seed_depth))),
           max(JOIN_GAP_MIN_PX, int(np.ceil(JOIN_GAP_MM * fy / seed_depth))))
    return _join_near_pieces(depth, pieces, seed, gap, _HandLike(ring_pixels, (fx, fy), max_area_m2,
                                                                 max_border_fraction))


def _join_near_pieces(depth: np.ndarray, pieces: _Pieces, seed: int, gap: tuple[int, int],
                      hand_like: _HandLike) -> np.ndarray:
    """The hand ``(H, W)`` bool grown from piece ``seed``: pieces within ``gap`` (x, y px) of the kept ones in the
    image and within :data:`JOIN_STEP_MM` in depth there join while the whole stays hand-like (module docstring,
    step 5), until none does."""
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * gap[0] + 1, 2 * gap[1] + 1))
    kept, refused = [seed], set()
    hand = np.zeros(pieces.labels.shape, bool)
    box, mask = pieces.mask(seed)
    hand[box] = mask
    grew = True
    while grew:
        grew = False
        boxes = np.array([pieces.box(k) for k in kept])
        (x0, y0), (x1, y1) = boxes[:, :2].min(axis=0), boxes[:, 2:].max(axis=0)
        around = (slice(max(y0 - gap[1], 0), y1 + gap[1]), slice(max(x0 - gap[0], 0), x1 + gap[0]))
        zone = cv2.dilate(hand[around].astype(np.uint8), kernel).astype(bool) & ~hand[around]
        near = np.unique(pieces.labels[around][zone])
        for k in sorted((int(k) for k in near if k and k not in kept and k not in refused),
                        key=lambda k: pieces.pixels[k]):
            if not hand_like(pieces, [*kept, k]):
                refused.add(k)  # the hand only grows: it never fits later
            elif _depth_step(depth, pieces, k, hand, gap) <= JOIN_STEP_MM:
                kept.append(k)
                box, mask = pieces.mask(k)
                hand[box] |= mask
                grew = True
    return hand


def _depth_step(depth: np.ndarray, pieces: _Pieces, k: int, hand: np.ndarray, gap: tuple[int, int]) -> float:
    """The depth step (mm) between piece ``k`` and the kept ``hand`` ``(H, W)`` bool where they come closest: the
    median depth of ``k``'s pixels within 1 px of their closest approach to the hand against that of the hand's
    pixels within 1 px of theirs to ``k``."""
    box, mask = pieces.mask(k, pad=(gap[0] + 2, gap[1] + 2))
    near_hand = hand[box]
    to_hand = cv2.distanceTransform((~near_hand).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    to_piece = cv2.distanceTransform((~mask).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    closest = float(to_hand[mask].min())
    piece_rim = mask & (to_hand <= closest + 1)
    hand_rim = near_hand & (to_piece <= closest + 1)
    z = depth[box]
    return abs(float(np.median(z[piece_rim])) - float(np.median(z[hand_rim])))
