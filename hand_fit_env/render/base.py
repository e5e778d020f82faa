"""The depth-renderer protocol every backend implements."""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from hand_fit_env.camera import Camera, RegionOfInterest


class RendererError(RuntimeError):
    """A renderer could not be created or used (no GL, closed renderer, ...)."""


@runtime_checkable
class DepthRenderer(Protocol):
    """Renders batches of hand poses to depth images.

    ``render(poses)`` takes ``(N, D)`` float64 poses (mm, degrees) and returns
    ``(N, h, w)`` float32 depth in millimetres along the optical axis, 0 where
    no model is seen. ``region`` selects a sub-rectangle of the camera image;
    the pixels are the same ones the full image would have there.

    A renderer owns its GL (or device) resources: ``close()`` frees them, is
    idempotent, and the renderer is a context manager.
    """

    camera: Camera

    def render(
        self, poses: np.ndarray, region: RegionOfInterest | None = None
    ) -> np.ndarray: ...

    def close(self) -> None: ...

    def __enter__(self) -> DepthRenderer: ...

    def __exit__(self, *exc: object) -> None: ...
