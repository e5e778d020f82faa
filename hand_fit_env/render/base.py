"""The depth-renderer protocol every backend implements."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np

from hand_fit_env.camera import Camera, RegionOfInterest

if TYPE_CHECKING:
    from hand_fit_env.objective import PixelSums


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


@runtime_checkable
class FusedDepthRenderer(DepthRenderer, Protocol):
    """A renderer that also reduces the objective's pixel sums itself, without depth images.

    ``observe(observed_mm, depth_clamp_mm, unknown, one_sided)`` prepares an ``(H, W)`` segmented frame (mm)
    once, with ``unknown`` ``None`` or the ``(H, W)`` bool no-data pixels that add to no sum
    (:func:`~hand_fit_env.objective.unknown_pixels`) and ``one_sided`` ``None`` or the ``(H, W)`` bool observed
    pixels that add only where drawn; ``pixel_sums(poses, prepared)`` returns the
    full-frame :class:`~hand_fit_env.objective.PixelSums` of ``(N, D)`` poses against it, equal to
    :func:`~hand_fit_env.objective.pixel_sums` of their depth images.
    :class:`~hand_fit_env.evaluation.FrameEvaluator` uses this path where a renderer has it.
    """

    def observe(self, observed_mm: np.ndarray, depth_clamp_mm: float, unknown: np.ndarray | None = None,
                one_sided: np.ndarray | None = None) -> Any: ...

    def pixel_sums(self, poses: np.ndarray, prepared: Any) -> PixelSums: ...
