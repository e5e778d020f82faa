"""The checked, resolved constructor arguments of :class:`~hand_fit_env.env.HandFitEnv`.

:meth:`EnvConfig.build` validates every ``gym.make("HandFit-v0", ...)`` argument with a message
that says what was expected, and resolves the defaults that depend on others (the sequence by
name, the camera a recording brings, the segmentation band of ``"auto"``).
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from hand_fit_env.camera import Camera
from hand_fit_env.checks import integer, positive_number
from hand_fit_env.evaluation import Evaluator, check_roi_margin, make_evaluator
from hand_fit_env.model import OUT_OF_BOUNDS_POLICIES, HandModel
from hand_fit_env.objective import ObjectiveWeights
from hand_fit_env.observation import resolve_segment_band
from hand_fit_env.render import check_renderer_options
from hand_fit_env.sequences import FrameSequence, make_sequence

RENDER_MODES = ("rgb_array",)


@dataclass(frozen=True)
class EnvConfig:
    """What an environment is made of: :class:`~hand_fit_env.env.HandFitEnv`'s arguments, checked and resolved.

    Arguments of ``HandFitEnv(...)`` / ``gym.make("HandFit-v0", ...)``:
        sequence: a suite name (:func:`~hand_fit_env.sequences.make_sequence`) or a
            :class:`~hand_fit_env.sequences.FrameSequence`.
        model_path: an MJCF hand (default: the bundled ``assets/hand.xml``).
        camera: a :class:`~hand_fit_env.camera.Camera` for synthetic sequences (default Kinect v1,
            640 x 480); a recording brings its own, and a different one here is an error.
        render_mode: ``None`` or ``"rgb_array"`` (``"human"`` is Gymnasium's ``HumanRendering``
            wrapper, which needs pygame and a display).
        max_depth_mm: farther observed pixels are no data.
        lambda_d, lambda_s, lambda_m, depth_clamp_mm, lambda_e: objective constants
            (:class:`~hand_fit_env.objective.ObjectiveWeights`, the paper's by default).
        roi_margin_px: region-of-interest margin for rendering hypotheses with EGL (``None``: full
            frame); errors are full-frame errors either way.
        segment_band_mm: depth band of :func:`~hand_fit_env.segmentation.segment_depth_band` (the
            nearest hand-like blob; a frame without one has no hand); ``"auto"``: 150 mm for
            recordings, none for synthetic frames; ``None``: never segment.
        out_of_bounds: ``"reject"`` or ``"clip"``.
        backend: ``"egl"`` (MuJoCo's OpenGL renderer, the reference), ``"warp"`` (MuJoCo Warp) or
            ``"raycast"`` (analytic ray casting with the objective fused in, numba).
        tessellation: EGL's primitive meshes ``(numslices, numstacks)``; ``None`` keeps the model's.
        workers: processes that score each batch (:class:`~hand_fit_env.parallel.ParallelEvaluator`).
        threads: ``"raycast"`` only: threads per process (default: all cores); results do not
            depend on it.
    """

    model: HandModel
    sequence: FrameSequence
    camera: Camera
    weights: ObjectiveWeights
    render_mode: str | None
    out_of_bounds: str
    max_depth_mm: float
    segment_band_mm: float | None
    roi_margin_px: int | None
    backend: str
    tessellation: tuple[int, int] | None
    workers: int
    threads: int | None

    @classmethod
    def build(cls, sequence: str | FrameSequence, *, model_path: str | os.PathLike[str] | None,
              camera: Camera | None, render_mode: str | None, max_depth_mm: float, lambda_d: float,
              lambda_s: float, lambda_m: float, depth_clamp_mm: float, lambda_e: float, roi_margin_px: int | None,
              segment_band_mm: float | str | None, out_of_bounds: str, backend: str,
              tessellation: tuple[int, int] | None, workers: int, threads: int | None) -> EnvConfig:
        """Check the arguments and resolve the dependent defaults; ``ValueError``/``TypeError`` say what
        was expected."""
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        if out_of_bounds not in OUT_OF_BOUNDS_POLICIES:
            raise ValueError(f"out_of_bounds must be one of {OUT_OF_BOUNDS_POLICIES}, got {out_of_bounds!r}")
        if camera is not None and not isinstance(camera, Camera):
            raise TypeError(f"camera must be a hand_fit_env.Camera (e.g. Camera() for the Kinect v1 at 640x480, "
                            f"Camera().scaled(0.5) for 320x240) or None, got {camera!r}")
        positive_number("max_depth_mm", max_depth_mm)
        integer("workers", workers)
        check_renderer_options(backend, tessellation, threads)
        check_roi_margin(roi_margin_px)
        weights = ObjectiveWeights(lambda_d, lambda_s, lambda_m, depth_clamp_mm, lambda_e)
        model = HandModel(model_path)
        frames = make_sequence(sequence, model) if isinstance(sequence, str) else sequence
        if not isinstance(frames, FrameSequence) or len(frames) == 0:
            raise ValueError(f"sequence must be a suite name or a non-empty FrameSequence object, got {sequence!r}")
        truth = frames.ground_truth
        if truth is not None and np.shape(truth)[1] != model.dim:
            raise ValueError(f"sequence ground truth has {np.shape(truth)[1]} DOF, the model has {model.dim}")
        own_camera = frames.camera
        if own_camera is not None and camera is not None and camera != own_camera:
            raise ValueError(f"camera={camera} differs from the sequence's own camera {own_camera}")
        return cls(model=model, sequence=frames, camera=own_camera or camera or Camera(), weights=weights,
                   render_mode=render_mode, out_of_bounds=out_of_bounds, max_depth_mm=float(max_depth_mm),
                   segment_band_mm=resolve_segment_band(segment_band_mm, recorded=own_camera is not None),
                   roi_margin_px=roi_margin_px, backend=backend, tessellation=tessellation, workers=int(workers),
                   threads=threads)

    def make_evaluator(self, observed_mm: np.ndarray | None = None,
                       previous_estimate: np.ndarray | None = None) -> Evaluator:
        """A new evaluator for this configuration (:func:`~hand_fit_env.evaluation.make_evaluator`), set to
        ``observed_mm`` ``(H, W)`` and ``previous_estimate`` ``(D,)`` where given (an unpickled episode)."""
        evaluator = make_evaluator(self.model, self.camera, self.backend, self.tessellation, self.weights,
                                   self.roi_margin_px, self.workers, self.threads)
        try:
            if observed_mm is not None:
                evaluator.set_frame(observed_mm, previous_estimate)
        except Exception:
            evaluator.close()
            raise
        return evaluator
