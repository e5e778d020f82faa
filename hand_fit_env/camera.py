"""Pinhole depth-camera intrinsics, projection and regions of interest.

Conventions (OpenCV's): pixel ``(u, v)`` has its centre at integer coordinates,
``u`` to the right, ``v`` down; ``cx = (width - 1) / 2`` is an exactly centred
principal point. Camera-frame points are ``(X, Y, Z)`` in millimetres with ``X``
right, ``Y`` down and ``Z`` forward (depth), so ``u = fx X / Z + cx``.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from optimizers.checks import integer, number, positive_number

#: the fields of view (degrees, per image axis) :meth:`Camera.check_plausible` accepts
FIELD_OF_VIEW_DEG = (1.0, 178.0)


@dataclass(frozen=True)
class RegionOfInterest:
    """A pixel rectangle ``[x0, x1) x [y0, y1)`` of an image."""

    x0: int
    y0: int
    x1: int
    y1: int

    def __post_init__(self) -> None:
        if not (self.x1 > self.x0 and self.y1 > self.y0):
            raise ValueError(f"empty region of interest {self}; expected x1 > x0 and y1 > y0")

    @property
    def width(self) -> int:
        return self.x1 - self.x0

    @property
    def height(self) -> int:
        return self.y1 - self.y0

    @property
    def slices(self) -> tuple[slice, slice]:
        """``(rows, cols)`` slices selecting the region from an ``(H, W)`` image."""
        return slice(self.y0, self.y1), slice(self.x0, self.x1)


@dataclass(frozen=True)
class Camera:
    """Pinhole intrinsics: focal lengths and principal point in pixels, image size.

    The default is a Kinect v1 depth camera (640 x 480, fx = fy = 575.8).
    """

    fx: float = 575.8
    fy: float = 575.8
    cx: float = 319.5
    cy: float = 239.5
    width: int = 640
    height: int = 480

    def __post_init__(self) -> None:
        for name in ("fx", "fy", "cx", "cy"):
            object.__setattr__(self, name, number(f"camera {name} (pixels)", getattr(self, name)))
        if self.fx <= 0 or self.fy <= 0:
            raise ValueError(f"camera focal lengths must be > 0 pixels, got fx={self.fx}, fy={self.fy}")
        for name in ("width", "height"):
            object.__setattr__(self, name, integer(f"camera {name} (pixels)", getattr(self, name), whole_floats=True))

    def check_plausible(self) -> None:
        """``ValueError`` unless these are a depth camera's intrinsics: the principal point within the image
        widened by half its size on each side (``-width / 2 <= cx <= 1.5 width``, likewise ``cy``: a sensor's is
        near the centre, a modest crop moves it off-centre) and a field of view of 1 to 178 degrees on each
        axis. Checked where intrinsics come in (``gym.make(camera=)``, a recording's ``intrinsics.json``), not
        on :meth:`crop`'s cameras, whose principal point may lie anywhere."""
        for name, centre, size in (("cx", self.cx, self.width), ("cy", self.cy, self.height)):
            if not -size / 2 <= centre <= 1.5 * size:
                raise ValueError(f"camera {name}={centre:g} px lies far outside the {self.width} x {self.height} "
                                 f"image; expected {-size / 2:g} <= {name} <= {1.5 * size:g} (the principal point, "
                                 "near the image centre)")
        for name, focal, size in (("fx", self.fx, self.width), ("fy", self.fy, self.height)):
            fov = float(np.degrees(2.0 * np.arctan(size / (2.0 * focal))))
            if not FIELD_OF_VIEW_DEG[0] <= fov <= FIELD_OF_VIEW_DEG[1]:
                low, high = (size / (2.0 * np.tan(np.radians(v) / 2.0)) for v in reversed(FIELD_OF_VIEW_DEG))
                raise ValueError(f"camera {name}={focal:g} px gives a field of view of {fov:.3g} degrees over "
                                 f"{size} px; expected {FIELD_OF_VIEW_DEG[0]:g} to {FIELD_OF_VIEW_DEG[1]:g} degrees "
                                 f"({name} from {low:.3g} to {high:.3g} px; the Kinect v1's is 575.8 at 640 x 480)")

    @property
    def shape(self) -> tuple[int, int]:
        """Image shape ``(height, width)``."""
        return int(self.height), int(self.width)

    @property
    def full_region(self) -> RegionOfInterest:
        return RegionOfInterest(0, 0, int(self.width), int(self.height))

    def scaled(self, factor: float) -> Camera:
        """The same field of view at ``factor`` times the resolution (``factor`` > 0).

        Pixel edges scale: ``cx' = (cx + 0.5) * factor - 0.5``. Width and height
        must come out as integers.
        """
        positive_number("scale factor", factor)
        w, h = self.width * factor, self.height * factor
        if abs(w - round(w)) > 1e-9 or abs(h - round(h)) > 1e-9:
            raise ValueError(
                f"scale factor {factor} gives a non-integer image size {w} x {h}; "
                "choose a factor that divides the resolution"
            )
        return Camera(
            fx=self.fx * factor,
            fy=self.fy * factor,
            cx=(self.cx + 0.5) * factor - 0.5,
            cy=(self.cy + 0.5) * factor - 0.5,
            width=round(w),
            height=round(h),
        )

    def crop(self, roi: RegionOfInterest) -> Camera:
        """The camera whose image is exactly ``roi`` of this camera's image."""
        if roi.x0 < 0 or roi.y0 < 0 or roi.x1 > self.width or roi.y1 > self.height:
            raise ValueError(f"region {roi} lies outside the {self.width} x {self.height} image")
        return Camera(self.fx, self.fy, self.cx - roi.x0, self.cy - roi.y0, roi.width, roi.height)

    def project(self, points_mm: np.ndarray) -> np.ndarray:
        """Camera-frame points ``(..., 3)`` in mm -> pixel coordinates ``(..., 2)``."""
        p = np.asarray(points_mm, dtype=np.float64)
        z = p[..., 2]
        return np.stack([self.fx * p[..., 0] / z + self.cx, self.fy * p[..., 1] / z + self.cy], axis=-1)

    def backproject(self, u: np.ndarray, v: np.ndarray, depth_mm: np.ndarray) -> np.ndarray:
        """Pixel coordinates and depth (mm) -> camera-frame points ``(..., 3)`` in mm."""
        z = np.asarray(depth_mm, dtype=np.float64)
        x = (np.asarray(u, dtype=np.float64) - self.cx) / self.fx * z
        y = (np.asarray(v, dtype=np.float64) - self.cy) / self.fy * z
        return np.stack([x, y, z], axis=-1)

    def frustum(self, znear: float) -> tuple[float, float, float, float]:
        """OpenGL frustum ``(left, right, bottom, top)`` at distance ``znear``.

        In OpenGL's camera frame (``y`` up); pixel ``u`` spans ``[u - 0.5, u + 0.5]``.
        """
        left = (-0.5 - self.cx) / self.fx * znear
        right = (self.width - 0.5 - self.cx) / self.fx * znear
        top = (self.cy + 0.5) / self.fy * znear
        bottom = (self.cy + 0.5 - self.height) / self.fy * znear
        return left, right, bottom, top

    def region_around(self, mask: np.ndarray, margin_px: int) -> RegionOfInterest | None:
        """Bounding box of ``mask`` (``(H, W)`` bool) grown by ``margin_px``, clipped to the image.

        Returns ``None`` for an empty mask.
        """
        if mask.shape != self.shape:
            raise ValueError(f"mask has shape {mask.shape}, expected the image shape {self.shape}")
        rows = np.flatnonzero(mask.any(axis=1))
        if rows.size == 0:
            return None
        cols = np.flatnonzero(mask.any(axis=0))
        return RegionOfInterest(
            max(0, int(cols[0]) - margin_px),
            max(0, int(rows[0]) - margin_px),
            min(int(self.width), int(cols[-1]) + 1 + margin_px),
            min(int(self.height), int(rows[-1]) + 1 + margin_px),
        )

    def apply_to_model(self, model: mujoco.MjModel, camera_id: int) -> None:
        """Write these intrinsics into MJCF camera ``camera_id`` of ``model``.

        After this, MuJoCo's own renderers (``mujoco.Renderer`` at
        ``width x height``) draw the same image as this pinhole camera. MuJoCo
        stores intrinsics in length units on a sensor of size ``sensorsize``; we
        use a sensor of ``width x height`` millimetres-as-pixels (1 unit per pixel).
        MuJoCo's principal offsets are measured from the sensor centre, positive
        when the principal point lies *left of* (x) or *above* (y) the image centre:
        ``px = w/2 - (cx + 1/2)``, ``py = h/2 - (cy + 1/2)`` (checked by
        ``tests/test_camera.py`` against the pinhole projection).
        """
        w, h = float(self.width), float(self.height)
        model.cam_resolution[camera_id] = (int(self.width), int(self.height))
        model.cam_sensorsize[camera_id] = (w, h)
        # frustum left = -znear/fx * (w/2 - px) must equal (-0.5 - cx)/fx * znear
        px = w / 2.0 - (self.cx + 0.5)
        # frustum top = znear/fy * (h/2 - py) must equal (cy + 0.5)/fy * znear
        py = h / 2.0 - (self.cy + 0.5)
        model.cam_intrinsic[camera_id] = (self.fx, self.fy, px, py)
        model.cam_fovy[camera_id] = float(np.degrees(2.0 * np.arctan(h / 2.0 / self.fy)))
