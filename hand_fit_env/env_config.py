"""An environment's settings, checked and resolved: what :class:`~hand_fit_env.env.HandFitEnv` is made of.

:meth:`EnvConfig.build` validates an :class:`~hand_fit_env.settings.EnvSettings` with messages that say
what was expected, and resolves the defaults that depend on others (the sequence by name, the camera a
recording brings, the segmentation band of ``"auto"``). :meth:`EnvConfig.make_evaluator` builds the scorer.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hand_fit_env.camera import Camera
from hand_fit_env.checks import integer, positive_number
from hand_fit_env.evaluation import Evaluator, FrameEvaluator
from hand_fit_env.model import OUT_OF_BOUNDS_POLICIES, HandModel
from hand_fit_env.objective import ObjectiveWeights
from hand_fit_env.observation import resolve_segment_band
from hand_fit_env.parallel import ParallelEvaluator
from hand_fit_env.render import check_renderer_options, make_renderer
from hand_fit_env.sequences import FrameSequence
from hand_fit_env.settings import EnvSettings

RENDER_MODES = ("rgb_array",)


@dataclass(frozen=True)
class EnvConfig:
    """The checked settings and what they resolve to.

    Attributes:
        settings: the :class:`~hand_fit_env.settings.EnvSettings` as given.
        model: the hand.
        sequence: the loaded sequence (masked where ``settings.mask`` says).
        camera: the sequence's own camera (a recording), else ``settings.camera``, else the Kinect v1.
        weights: the objective constants.
        segment_band_mm: the band in force (``"auto"`` resolved; ``None``: no segmentation).
    """

    settings: EnvSettings
    model: HandModel
    sequence: FrameSequence
    camera: Camera
    weights: ObjectiveWeights
    segment_band_mm: float | None

    @classmethod
    def build(cls, settings: EnvSettings) -> EnvConfig:
        """Check ``settings`` and resolve the dependent defaults; ``ValueError``/``TypeError`` say what
        was expected."""
        check_settings(settings)
        weights = settings.weights
        model = HandModel(settings.model_path)
        frames = settings.load_sequence(model)
        if not isinstance(frames, FrameSequence) or len(frames) == 0:
            raise ValueError(f"sequence must be a suite name or a non-empty FrameSequence object, "
                             f"got {settings.sequence!r}")
        truth = frames.ground_truth
        if truth is not None and np.shape(truth)[1] != model.dim:
            raise ValueError(f"sequence ground truth has {np.shape(truth)[1]} DOF, the model has {model.dim}")
        own_camera, camera = frames.camera, settings.camera
        if own_camera is not None and camera is not None and camera != own_camera:
            raise ValueError(f"camera={camera} differs from the sequence's own camera {own_camera}")
        band = resolve_segment_band(settings.segment_band_mm, recorded=own_camera is not None)
        return cls(settings=settings, model=model, sequence=frames, camera=own_camera or camera or Camera(),
                   weights=weights, segment_band_mm=band)

    def make_evaluator(self, observed_mm: np.ndarray | None = None,
                       previous_estimate: np.ndarray | None = None) -> Evaluator:
        """A new evaluator: a :class:`~hand_fit_env.evaluation.FrameEvaluator` on one renderer, or with
        ``eval_workers > 1`` a :class:`~hand_fit_env.parallel.ParallelEvaluator`; set to ``observed_mm``
        ``(H, W)`` and ``previous_estimate`` ``(D,)`` where given (an unpickled episode)."""
        s = self.settings
        if s.eval_workers > 1:
            evaluator: Evaluator = ParallelEvaluator(self.model, self.camera, s)
        else:
            renderer = make_renderer(self.model, self.camera, s.backend, s.tessellation, s.threads)
            evaluator = FrameEvaluator(renderer, self.weights, s.roi_margin_px)
        try:
            if observed_mm is not None:
                evaluator.set_frame(observed_mm, previous_estimate)
        except Exception:
            evaluator.close()
            raise
        return evaluator


def check_settings(s: EnvSettings) -> None:
    """Every check of ``s`` that needs nothing loaded (:meth:`EnvConfig.build` makes them first);
    ``ValueError``/``TypeError`` say what was expected."""
    if s.render_mode is not None and s.render_mode not in RENDER_MODES:
        raise ValueError(f"render_mode must be None or 'rgb_array', got {s.render_mode!r}")
    if s.out_of_bounds not in OUT_OF_BOUNDS_POLICIES:
        raise ValueError(f"out_of_bounds must be one of {OUT_OF_BOUNDS_POLICIES}, got {s.out_of_bounds!r}")
    if s.camera is not None and not isinstance(s.camera, Camera):
        raise TypeError(f"camera must be a hand_fit_env.Camera (e.g. Camera() for the Kinect v1 at 640x480, "
                        f"Camera().scaled(0.5) for 320x240) or None, got {s.camera!r}")
    positive_number("max_depth_mm", s.max_depth_mm)
    integer("eval_workers", s.eval_workers)
    integer("roi_margin_px", s.roi_margin_px, allow_none=True)
    check_renderer_options(s.backend, s.tessellation, s.threads)
