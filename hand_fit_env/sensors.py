"""Depth sensors beyond the Kinect v1: a time-of-flight and an active-stereo noise model, and the named presets.

Each model is applied to a clean depth frame (mm, 0 = no data) as :class:`~hand_fit_env.noise.SensorNoise` is,
with the frame's camera and a generator (the environment derives one per frame from the episode's seed). Pixel
sizes are given at the Kinect's 640 x 480 (``fx = 575.8 px``) and scale with the camera's ``fx``. These are
simplified models written for this benchmark from the cited measurements, not a sensor simulator.

**Time of flight** (:class:`TimeOfFlightNoise`, Kinect v2-like; ``-tof`` in suite names):

1. **Amplitude-dependent axial noise.** The returned amplitude falls as ``cos(theta) / z^2`` (``theta`` the
   angle between the surface normal and the view ray) and a phase measurement's noise grows as one over its
   square root (shot noise), so ``sigma = sigma_1m * (z / 1 m) / sqrt(max(cos(theta), cos_min))``:
   0.9 mm at 600 mm facing the camera with ``sigma_1m = 1.5 mm`` (Kinect v2 at 1 m: about 1.5 mm, nearly flat
   over its range, rising at steep incidence: Fankhauser et al. 2015; Sarbolandi et al. 2015). Normals come from
   the depth's own gradients.
2. **Low-amplitude pixels dropped**: where ``cos(theta) < cos_min`` (grazing surfaces), with probability
   ``grazing_dropout`` (the sensor's confidence threshold, Reynolds et al. 2011).
3. **Multipath near concave corners**: light bounced off one surface onto another lengthens the path
   (Fuchs 2010), so a pixel deeper than its neighbourhood's mean (a concave corner: between curled fingers and
   the palm, where the hand meets a table) is pushed back by ``multipath_gain`` times the difference, at most
   ``multipath_max_mm``; the neighbourhood is ``multipath_window_px`` wide, and one whose depths span more than
   ``multipath_span_mm`` holds a depth edge (a background beside a silhouette), not a corner, and is left out.
4. **Flying pixels**: a pixel on a depth edge (a 4-neighbour nearer or farther by more than ``edge_jump_mm``)
   mixes both sides' returns with probability ``flying_probability``: its depth becomes ``a z + (1 - a) z'``
   with ``a ~ U(0, 1)`` and ``z'`` the other side's depth; where the other side returns nothing (empty space
   behind the hand), ``z' = z + flying_tail_mm``, the trail of points behind a silhouette that time-of-flight
   clouds show (Sarbolandi et al. 2015, section 6).

**Active stereo** (:class:`ActiveStereoNoise`, RealSense D4xx-like; ``-stereo`` in suite names):

1. **Disparity noise**: disparity ``d = f B / z`` is matched to ``subpixel_px`` (about 0.08 px RMS), so
   ``sigma_z = z^2 subpixel_px / (f B)`` (the RMS error formula of Grunnet-Jepsen et al., Intel 2018; Keselman
   et al. 2017): 1.0 mm at 600 mm with ``B = 50 mm`` and the Kinect's ``f``.
2. **Occlusion bands**: the left camera is the reference; a pixel the right camera cannot see (a nearer surface
   covers its match ``u - d`` in the right image: the strip left of each foreground edge, ``f B (1/z_near -
   1/z_far)`` pixels wide) has no depth.
3. **Edge fattening**: block matching over a window of ``window_px`` gives a foreground edge's disparity to the
   background pixels within half a window of it, so the nearer depth spreads over them (and a hand with nothing
   behind it grows by about half a window).
4. **Lower effective resolution at the silhouette**: within ``window_px // 2`` of a depth edge the depth is the
   median of a 5 x 5 neighbourhood (corners rounded, thin gaps between fingers closed or opened).
5. **Random holes**, as the Kinect model's (textureless patches the projector misses).

:data:`NOISE_PRESETS` maps the names to the models: ``kinect-v1`` (``SensorNoise()``, the suite's ``-noisy``),
``tof`` and ``stereo``.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from hand_fit_env.camera import Camera
from hand_fit_env.noise import KINECT_FX, DepthNoise, SensorNoise, add_holes, check_non_negative

#: a 4-neighbour differing by more than this (mm), or holding no data, makes a pixel an edge pixel
EDGE_JUMP_MM = 20.0


def _scaled_px(pixels: float, camera: Camera) -> float:
    """``pixels`` at the Kinect's 640 x 480 for ``camera`` (by its ``fx``)."""
    return pixels * camera.fx / KINECT_FX


def _neighbours(depth: np.ndarray) -> list[np.ndarray]:
    """The four 4-neighbours' depths of every pixel, ``(H, W)`` each (beyond the frame: the pixel's own)."""
    padded = np.pad(depth, 1, mode="edge")
    return [padded[:-2, 1:-1], padded[2:, 1:-1], padded[1:-1, :-2], padded[1:-1, 2:]]


def _slope(z: np.ndarray, axis: int, jump_mm: float) -> np.ndarray:
    """``dz`` per pixel along ``axis`` of ``z`` (NaN: no data) within one surface: the central difference, or the
    one-sided one that does not cross an edge (a step above ``jump_mm``) or a pixel without data; NaN where
    both do."""
    padded = np.pad(z, [(1, 1) if a == axis else (0, 0) for a in range(2)], constant_values=np.nan)
    ahead = np.take(padded, range(2, z.shape[axis] + 2), axis=axis) - z
    behind = z - np.take(padded, range(0, z.shape[axis]), axis=axis)
    ahead[np.abs(ahead) > jump_mm] = np.nan
    behind[np.abs(behind) > jump_mm] = np.nan
    both = 0.5 * (ahead + behind)
    return np.where(np.isnan(both), np.where(np.isnan(ahead), behind, ahead), both)


def _cos_incidence(depth: np.ndarray, camera: Camera, jump_mm: float) -> np.ndarray:
    """``cos(theta)`` ``(H, W)`` of each pixel's surface to the camera's axis, from the depth's slopes within
    its surface (:func:`_slope`); 1 where a pixel has no neighbour on its surface, 0 where it has no data."""
    z = np.where(depth > 0, depth, np.nan)
    across = np.nan_to_num(_slope(z, 1, jump_mm) * camera.fx / z)  # mm of depth per mm across
    down = np.nan_to_num(_slope(z, 0, jump_mm) * camera.fy / z)
    return np.where(depth > 0, 1.0 / np.sqrt(1.0 + across ** 2 + down ** 2), 0.0)


@dataclass(frozen=True)
class TimeOfFlightNoise(DepthNoise):
    """A Kinect v2-like time-of-flight sensor (module docstring). Set a size to 0 to switch a term off."""

    sigma_1m_mm: float = 1.5
    cos_min: float = 0.15
    grazing_dropout: float = 0.5
    multipath_gain: float = 0.5
    multipath_max_mm: float = 15.0
    multipath_window_px: int = 9
    multipath_span_mm: float = 40.0
    flying_probability: float = 0.5
    flying_tail_mm: float = 300.0
    edge_jump_mm: float = EDGE_JUMP_MM

    def __post_init__(self) -> None:
        check_non_negative(self, ("sigma_1m_mm", "multipath_gain", "multipath_max_mm", "multipath_span_mm",
                                  "flying_tail_mm", "edge_jump_mm"))
        for name in ("cos_min", "grazing_dropout", "flying_probability"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"TimeOfFlightNoise.{name} must be in [0, 1], got {getattr(self, name)!r}")
        if int(self.multipath_window_px) != self.multipath_window_px or self.multipath_window_px < 1:
            raise ValueError(f"TimeOfFlightNoise.multipath_window_px must be an integer >= 1, got "
                             f"{self.multipath_window_px!r}")

    def apply(self, depth_mm: np.ndarray, camera: Camera, rng: np.random.Generator) -> np.ndarray:
        depth = self.checked(depth_mm)
        valid = depth > 0
        cos = _cos_incidence(depth, camera, self.edge_jump_mm)
        draws = rng.random((2,) + depth.shape)  # one stream per term, drawn whichever terms are on
        out = depth.copy()
        # 3. multipath: pushed back where deeper than the neighbourhood's mean (of valid pixels)
        window = max(1, round(_scaled_px(self.multipath_window_px, camera))) | 1
        weight = cv2.blur(valid.astype(np.float64), (window, window))
        mean = cv2.blur(depth, (window, window)) / np.maximum(weight, 1e-9)
        kernel = np.ones((window, window), np.uint8)
        highest = cv2.dilate(np.where(valid, depth, 0.0).astype(np.float32), kernel)  # over the valid pixels
        lowest = cv2.erode(np.where(valid, depth, 1e9).astype(np.float32), kernel)
        smooth = (highest - lowest) <= self.multipath_span_mm  # no depth edge in the neighbourhood
        corner = valid & smooth & (depth > mean)
        out[corner] += np.minimum(self.multipath_gain * (depth - mean), self.multipath_max_mm)[corner]
        # 4. flying pixels along edges: both sides' returns mixed
        other = np.zeros_like(depth)
        for near in _neighbours(depth):
            across = valid & (np.abs(near - depth) > self.edge_jump_mm) & (other == 0)
            other[across] = np.where(near[across] > 0, near[across], depth[across] + self.flying_tail_mm)
        flying = (other > 0) & (draws[0] < self.flying_probability)
        mix = rng.random(depth.shape)
        out[flying] = mix[flying] * out[flying] + (1.0 - mix[flying]) * other[flying]
        # 1. axial noise from the amplitude
        sigma = self.sigma_1m_mm * (depth / 1000.0) / np.sqrt(np.maximum(cos, self.cos_min))
        out[valid] += (rng.standard_normal(depth.shape) * sigma)[valid]
        out[valid] = np.maximum(out[valid], 1.0)
        # 2. low-amplitude (grazing) pixels dropped
        out[valid & (cos < self.cos_min) & (draws[1] < self.grazing_dropout)] = 0.0
        return out.astype(np.float32)


@dataclass(frozen=True)
class ActiveStereoNoise(DepthNoise):
    """A RealSense D4xx-like active stereo sensor (module docstring). Set a size to 0 to switch a term off
    (``window_px`` 1: no fattening and no smoothing)."""

    baseline_mm: float = 50.0
    subpixel_px: float = 0.08
    window_px: int = 7
    occlusion: bool = True
    holes_per_frame: float = 2.0
    hole_radius_px: tuple[int, int] = (1, 3)
    edge_jump_mm: float = EDGE_JUMP_MM

    def __post_init__(self) -> None:
        check_non_negative(self, ("baseline_mm", "subpixel_px", "holes_per_frame", "edge_jump_mm"))
        if int(self.window_px) != self.window_px or self.window_px < 1:
            raise ValueError(f"ActiveStereoNoise.window_px must be an integer >= 1, got {self.window_px!r}")
        low, high = self.hole_radius_px
        if int(low) != low or int(high) != high or not 0 <= low <= high:
            raise ValueError(f"ActiveStereoNoise.hole_radius_px must be integers 0 <= low <= high, got "
                             f"{self.hole_radius_px}")

    def apply(self, depth_mm: np.ndarray, camera: Camera, rng: np.random.Generator) -> np.ndarray:
        depth = self.checked(depth_mm)
        out = depth.copy()
        fb = camera.fx * self.baseline_mm
        if self.occlusion and fb > 0:
            out[self._occluded(depth, fb)] = 0.0
        half = round(_scaled_px(self.window_px // 2, camera))
        if half >= 1:
            out = self._fattened(out, half)
            out = self._smoothed_edges(out, half)
        valid = out > 0
        sigma = out ** 2 * self.subpixel_px / max(fb, 1e-9)
        out[valid] += (rng.standard_normal(depth.shape) * sigma)[valid]
        out[valid] = np.maximum(out[valid], 1.0)
        return add_holes(out, valid, self.holes_per_frame, self.hole_radius_px, rng).astype(np.float32)

    @staticmethod
    def _occluded(depth: np.ndarray, fb: float) -> np.ndarray:
        """Pixels whose match in the right image (column ``u - f B / z``) a nearer surface covers."""
        rows, cols = np.nonzero(depth > 0)
        disparity = fb / depth[rows, cols]
        right = np.round(cols - disparity).astype(np.int64)
        inside = right >= 0
        width = depth.shape[1]
        nearest = np.zeros(depth.shape[0] * width)
        keys = rows[inside] * width + right[inside]
        np.maximum.at(nearest, keys, disparity[inside])
        occluded = np.zeros(depth.shape, bool)
        hidden = np.zeros(rows.shape, bool)
        hidden[inside] = disparity[inside] < nearest[keys] - 0.5  # a nearer surface lands on the same column
        occluded[rows[hidden], cols[hidden]] = True
        return occluded

    def _fattened(self, depth: np.ndarray, half: int) -> np.ndarray:
        """The nearer depth within ``half`` pixels spread over farther (or empty) pixels."""
        far = np.where(depth > 0, depth, np.inf).astype(np.float32)
        nearest = cv2.erode(far, np.ones((2 * half + 1, 2 * half + 1), np.uint8), borderValue=np.inf)
        spread = np.isfinite(nearest) & (nearest < far - self.edge_jump_mm)
        out = depth.copy()
        out[spread] = nearest[spread]
        return out

    def _smoothed_edges(self, depth: np.ndarray, half: int) -> np.ndarray:
        """Within ``half`` pixels of a depth edge, the 5 x 5 median (no data counted as 0)."""
        valid = depth > 0
        edge = np.zeros(depth.shape, bool)
        for near in _neighbours(depth):
            edge |= valid != (near > 0)
            edge |= valid & (near > 0) & (np.abs(near - depth) > self.edge_jump_mm)
        band = cv2.dilate(edge.astype(np.uint8), np.ones((2 * half + 1, 2 * half + 1), np.uint8)).astype(bool)
        median = cv2.medianBlur(depth.astype(np.float32), 5)
        out = depth.copy()
        out[band] = median[band]
        return out


#: the named noise presets: a suite name's suffix (``-noisy`` is ``kinect-v1``) and their models
NOISE_PRESETS: dict[str, DepthNoise] = {
    "kinect-v1": SensorNoise(),
    "tof": TimeOfFlightNoise(),
    "stereo": ActiveStereoNoise(),
}
