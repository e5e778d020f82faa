"""Scoring many pose hypotheses against one observed frame.

:class:`FrameEvaluator` joins a renderer and the objective. It renders only a
region of interest (the observed hand's bounding box plus a margin) and falls
back to the full image for any hypothesis whose rendering reaches the region's
border (or draws nothing there), so the returned errors equal full-frame errors:
the bundled hand is one connected body, so a projection that leaves the region
must cross its border. The only difference from full-frame rendering is the EGL
renderer's tile rounding (depth within about 0.005 mm, now and then a silhouette
one edge pixel apart; :mod:`hand_fit_env.render.egl`).

Synthetic frames are drawn with :meth:`FrameEvaluator.draw_observation`, through
the same region path and the first tile of the buffer, so the ground truth scored
alone (or first in a batch) reproduces its frame bit for bit (``Ed = Es = 0``
exactly); elsewhere in a batch it scores ``Es`` and ``Ed`` within the renderer's tile
rounding (see :mod:`hand_fit_env.render.egl`).

A renderer with a fused path (:class:`~hand_fit_env.render.FusedDepthRenderer`, the
ray caster) computes exact full-frame pixel sums itself, casting rays only where the
model can be; there, no region of interest, no full-frame re-renders and no chunks are needed:
the whole batch goes to it in one call, and synthetic frames are its full-frame
renderings (the ground truth scores ``Ed = Es = 0`` exactly anywhere in a batch).
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from hand_fit_env.camera import Camera, RegionOfInterest
from hand_fit_env.objective import (
    ErrorTerms,
    ObjectiveWeights,
    PixelSums,
    checked_one_sided,
    combine,
    pixel_sums,
    unknown_pixels,
)
from hand_fit_env.render import make_renderer
from hand_fit_env.render.base import DepthRenderer, FusedDepthRenderer
from optimizers.checks import integer

DEFAULT_ROI_MARGIN_PX = 16  # pixels around the observed hand's bounding box


@runtime_checkable
class Evaluator(Protocol):
    """What the environment scores hypotheses with: :class:`FrameEvaluator` in this process, or
    :class:`~hand_fit_env.parallel.ParallelEvaluator` across processes
    (:meth:`~hand_fit_env.env_config.EnvConfig.make_evaluator` picks one)."""

    renderer: DepthRenderer
    #: hypotheses re-rendered at full frame because they left the region of interest (diagnostics)
    full_frame_renders: int

    def draw_observation(self, pose: np.ndarray) -> np.ndarray:
        """A synthetic observed frame ``(H, W)`` mm of one pose ``(D,)``."""

    def set_frame(self, observed_mm: np.ndarray, previous_estimate: np.ndarray | None,
                  one_sided: np.ndarray | None = None) -> None:
        """The frame ``(H, W)`` mm, previous estimate ``(D,)`` and one-sided pixels ``(H, W)`` bool (``None``:
        none) hypotheses are scored against."""

    def terms(self, poses: np.ndarray) -> ErrorTerms:
        """All error terms of validated ``poses`` ``(N, D)``."""

    def close(self) -> None:
        """Free the renderer(s) and processes (idempotent)."""


def _leaves_region(rendered: np.ndarray, region: RegionOfInterest, shape: tuple[int, int]) -> np.ndarray:
    """``(N,)`` bool: silhouette empty, or touching a region edge that is inside the image."""
    sil = rendered > 0
    leaves = ~sil.any(axis=(1, 2))
    height, width = shape
    if region.y0 > 0:
        leaves |= sil[:, 0, :].any(axis=1)
    if region.y1 < height:
        leaves |= sil[:, -1, :].any(axis=1)
    if region.x0 > 0:
        leaves |= sil[:, :, 0].any(axis=1)
    if region.x1 < width:
        leaves |= sil[:, :, -1].any(axis=1)
    return leaves


def frame_evaluator(model, camera: Camera, settings) -> FrameEvaluator:
    """A :class:`FrameEvaluator` for ``model`` seen by ``camera``, scoring as ``settings`` (an
    :class:`~hand_fit_env.settings.EnvSettings`) say: backend, tessellation, threads, weights, margin."""
    renderer = make_renderer(model, camera, settings.backend, settings.tessellation, settings.threads,
                             settings.device)
    return FrameEvaluator(renderer, settings.weights, settings.roi_margin_px)


class FrameEvaluator:
    """Matching errors of hypothesis batches against the current frame.

    Args:
        renderer: any :class:`~hand_fit_env.render.DepthRenderer`.
        weights: objective constants (the paper's by default).
        roi_margin_px: margin around the observed hand's bounding box; ``None``
            renders the full image always. Not used with a fused renderer.
        chunk_size: hypotheses rendered and reduced at a time, which bounds the
            memory a large batch needs (``chunk_size * H * W`` floats). Not used with
            a fused renderer (it builds no images).
    """

    def __init__(
        self,
        renderer: DepthRenderer,
        weights: ObjectiveWeights | None = None,
        roi_margin_px: int | None = DEFAULT_ROI_MARGIN_PX,
        chunk_size: int = 256,
    ) -> None:
        self.chunk_size = integer("chunk_size", chunk_size, whole_floats=True)
        integer("roi_margin_px", roi_margin_px, allow_none=True)
        self.renderer = renderer
        self.weights = weights or ObjectiveWeights()
        self.roi_margin_px = roi_margin_px
        self.fused = isinstance(renderer, FusedDepthRenderer)
        self._observed: np.ndarray | None = None
        self._unknown: np.ndarray | None = None  # pixels left out of the sums (ObjectiveWeights.dropout_rim_px)
        self._one_sided: np.ndarray | None = None  # observed pixels that count only where drawn
        self._prepared = None  # the fused renderer's prepared frame
        self._previous: np.ndarray | None = None
        self.region: RegionOfInterest | None = None
        self.full_frame_renders = 0  # hypotheses re-rendered at full frame, for diagnostics

    def region_for(self, observed_mm: np.ndarray) -> RegionOfInterest | None:
        """The region hypotheses are rendered in for ``observed_mm``; ``None`` = full image."""
        if self.roi_margin_px is None or self.fused:
            return None
        camera = self.renderer.camera
        region = camera.region_around(np.asarray(observed_mm) > 0, int(self.roi_margin_px))
        return region if region != camera.full_region else None

    def draw_observation(self, pose: np.ndarray) -> np.ndarray:
        """Render ``pose`` ``(D,)`` as an observed frame ``(H, W)`` mm, the way hypotheses are drawn.

        The full frame gives the region; the pose is drawn again inside that region
        and pasted into an empty frame (outside it the frame is empty anyway),
        repeated until the region is stable (at most 3 times).
        """
        pose = np.asarray(pose, dtype=np.float64)[None, :]
        depth = self.renderer.render(pose)[0]
        region = self.region_for(depth)
        for _ in range(3):
            if region is None:
                return depth
            depth = np.zeros_like(depth)
            depth[region.slices] = self.renderer.render(pose, region)[0]
            again = self.region_for(depth)
            if again == region:
                break
            region = again
        return depth

    def set_frame(self, observed_mm: np.ndarray, previous_estimate: np.ndarray | None,
                  one_sided: np.ndarray | None = None) -> None:
        """Set the segmented observed depth ``(H, W)`` mm, the previous estimate ``(D,)`` and the observed pixels
        ``one_sided`` ``(H, W)`` bool that count only where a hypothesis draws on them (``None``: none;
        :func:`~hand_fit_env.objective.pixel_sums`)."""
        camera = self.renderer.camera
        observed_mm = np.asarray(observed_mm, dtype=np.float32)
        if observed_mm.shape != camera.shape:
            raise ValueError(f"observed depth has shape {observed_mm.shape}, expected {camera.shape}")
        self._observed = observed_mm
        self._unknown = unknown_pixels(observed_mm, self.weights.dropout_rim_px)
        self._one_sided = None if one_sided is None else checked_one_sided(one_sided, observed_mm > 0)
        self._previous = None if previous_estimate is None else np.asarray(previous_estimate, np.float64)
        self.region = self.region_for(observed_mm)
        if self.fused:
            self._prepared = self.renderer.observe(observed_mm, self.weights.depth_clamp_mm, self._unknown,
                                                   self._one_sided)

    @property
    def previous_estimate(self) -> np.ndarray | None:
        return self._previous

    @property
    def one_sided(self) -> np.ndarray | None:
        """The observed pixels ``(H, W)`` bool that count only where drawn (``None``: none)."""
        return self._one_sided

    @property
    def observed(self) -> np.ndarray | None:
        """The observed frame ``(H, W)`` float32 mm hypotheses are scored against (``None`` before
        :meth:`set_frame`)."""
        return self._observed

    def sums(self, poses: np.ndarray) -> PixelSums:
        """Pixel sums of ``poses`` ``(N, D)`` (already validated) against the frame, in chunks."""
        if self._observed is None:
            raise RuntimeError("set_frame() must be called before scoring hypotheses")
        if self.fused:
            return self.renderer.pixel_sums(poses, self._prepared)
        chunks = [self._pixel_sums(poses[i:i + self.chunk_size]) for i in range(0, len(poses), self.chunk_size)]
        return PixelSums.concatenate(chunks) if chunks else self._pixel_sums(poses)

    def terms(self, poses: np.ndarray) -> ErrorTerms:
        """All terms for ``poses`` ``(N, D)`` (already validated, mm and degrees)."""
        return combine(self.sums(poses), poses, self._previous, self.weights)

    def close(self) -> None:
        """Close the renderer (idempotent)."""
        self.renderer.close()

    def _pixel_sums(self, poses: np.ndarray) -> PixelSums:
        clamp, unknown, one_sided = self.weights.depth_clamp_mm, self._unknown, self._one_sided
        if self.region is None:
            return pixel_sums(self._observed, self.renderer.render(poses), clamp, unknown, one_sided)
        region = self.region
        rendered = self.renderer.render(poses, region)
        sums = pixel_sums(self._observed[region.slices], rendered, clamp,
                          None if unknown is None else unknown[region.slices],
                          None if one_sided is None else one_sided[region.slices])
        redo = np.flatnonzero(_leaves_region(rendered, region, self._observed.shape))
        if redo.size:
            self.full_frame_renders += int(redo.size)
            full = pixel_sums(self._observed, self.renderer.render(poses[redo]), clamp, unknown, one_sided)
            sums = sums.replaced(redo, full)
        return sums
