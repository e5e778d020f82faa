"""An environment's settings, checked and resolved: what :class:`~hand_fit_env.env.HandFitEnv` is made of.

:meth:`EnvConfig.build` validates an :class:`~hand_fit_env.settings.EnvSettings` with messages that say
what was expected, and resolves the defaults that depend on others (the sequence by name, the camera a
recording brings, the segmentation band of ``"auto"``). :meth:`EnvConfig.make_evaluator` builds the scorer.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from hand_fit_env.camera import Camera
from hand_fit_env.evaluation import Evaluator, frame_evaluator
from hand_fit_env.forearm import resolve_forearm_cut, resolve_one_sided
from hand_fit_env.keypoints import KeypointReader
from hand_fit_env.model import HandModel
from hand_fit_env.objective import ObjectiveWeights
from hand_fit_env.observation import resolve_segment_band
from hand_fit_env.parallel import ParallelEvaluator
from hand_fit_env.sequences import FrameSequence
from hand_fit_env.settings import EnvSettings

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class EnvConfig:
    """The checked settings and what they resolve to.

    Attributes:
        settings: the :class:`~hand_fit_env.settings.EnvSettings` as given.
        model: the hand.
        sequence: the loaded sequence (masked where ``settings.mask`` says).
        camera: the sequence's own camera (a recording), else ``settings.camera``, else the Kinect v1.
        weights: the objective constants.
        forearm_cut_mm: the forearm cut in force (``"auto"`` resolved; ``None``: no cut).
        forearm_one_sided_mm: where the one-sided strip before the cut begins (``"auto"`` resolved; ``None``:
            none).
        segment_band_mm: the band in force (``"auto"`` resolved: on for a recording and a sequence drawn with a
            scene; ``None``: no segmentation).
        draw_model: the hand a synthetic sequence's frames are drawn by: ``model`` itself, or the hand at
            the sequence's own ``shape`` (a shape mismatch) with its ``scene`` and without the tracked model's
            forearm (``model_forearm``).
        keypoint_names: the keypoints the sequence knows (``()``: none).
        true_keypoints: ``(T, K, 3)`` float64 mm in the camera frame, or ``None``: a recording's
            ``keypoints``, or a synthetic sequence's ground truth posed on ``draw_model``.
    """

    settings: EnvSettings
    model: HandModel
    sequence: FrameSequence
    camera: Camera
    weights: ObjectiveWeights
    segment_band_mm: float | None
    forearm_cut_mm: float | None
    forearm_one_sided_mm: float | None
    draw_model: HandModel
    keypoint_names: tuple[str, ...]
    true_keypoints: np.ndarray | None

    @classmethod
    def build(cls, settings: EnvSettings) -> EnvConfig:
        """Check ``settings`` and resolve the dependent defaults; ``ValueError``/``TypeError`` say what
        was expected."""
        weights = settings.weights  # the settings checked themselves (EnvSettings._check)
        model = settings.tracked_model()
        frames = settings.load_sequence(model)
        if not isinstance(frames, FrameSequence) or len(frames) == 0:
            raise ValueError(f"sequence must be a suite name or a non-empty FrameSequence object, "
                             f"got {settings.sequence!r}")
        truth = frames.ground_truth
        if truth is not None and np.shape(truth)[1] != model.dim:
            where = settings.sequence if isinstance(settings.sequence, str) else getattr(frames, "name", "the sequence")
            raise ValueError(f"{where}: its ground truth has {np.shape(truth)[1]} DOF per frame, the model has "
                             f"{model.dim} ({', '.join(model.dof_names[:3])}, ...): poses must be in the model's DOF")
        own_camera, camera = frames.camera, settings.camera
        if own_camera is not None and camera is not None and camera != own_camera:
            raise ValueError(f"camera={camera} differs from the sequence's own camera {own_camera}")
        scene = getattr(frames, "scene", None)  # a synthetic sequence drawn with a forearm, a body, a table
        surroundings = own_camera is not None or scene is not None  # frames that may show more than a hand
        band = resolve_segment_band(settings.segment_band_mm, recorded=surroundings)
        cut = resolve_forearm_cut(settings.forearm_cut_mm, surroundings and not settings.model_forearm)
        one_sided = resolve_one_sided(settings.forearm_one_sided_mm, cut)
        drawn_at = getattr(frames, "shape", None)  # a synthetic sequence's own hand; None: the tracker's
        if drawn_at is None and scene is None and not settings.model_forearm:
            draw_model = model
        else:
            draw_model = model.with_shape(model.shape if drawn_at is None else drawn_at, scene)
        names, keypoints = _true_keypoints(frames, draw_model)
        return cls(settings=settings, model=model, sequence=frames, camera=own_camera or camera or Camera(),
                   weights=weights, segment_band_mm=band, forearm_cut_mm=cut, forearm_one_sided_mm=one_sided,
                   draw_model=draw_model,
                   keypoint_names=names, true_keypoints=keypoints)

    def make_evaluator(self, observed_mm: np.ndarray | None = None,
                       previous_estimate: np.ndarray | None = None,
                       one_sided: np.ndarray | None = None) -> Evaluator:
        """A new evaluator: a :class:`~hand_fit_env.evaluation.FrameEvaluator` on one renderer, or with
        ``eval_workers > 1`` a :class:`~hand_fit_env.parallel.ParallelEvaluator`; set to ``observed_mm``
        ``(H, W)``, ``previous_estimate`` ``(D,)`` and ``one_sided`` ``(H, W)`` bool where given (an unpickled
        episode)."""
        s = self.settings
        if s.eval_workers > 1:
            evaluator: Evaluator = ParallelEvaluator(self.model, self.camera, s)
        else:
            evaluator = frame_evaluator(self.model, self.camera, s)
        try:
            if observed_mm is not None:
                evaluator.set_frame(observed_mm, previous_estimate, one_sided)
        except Exception:
            evaluator.close()
            raise
        return evaluator


def make_drawer(config: EnvConfig) -> Evaluator | None:
    """An evaluator whose :meth:`draw_observation` draws the sequence's frames by ``draw_model`` (its own shape
    and scene, no tracked forearm), or ``None`` where the environment's evaluator draws them (the same hand)."""
    if config.draw_model is config.model:
        return None
    return frame_evaluator(config.draw_model, config.camera, config.settings)


def _true_keypoints(sequence: FrameSequence, draw_model: HandModel) -> tuple[tuple[str, ...], np.ndarray | None]:
    known = getattr(sequence, "keypoints", None)
    if known is not None:
        try:
            KeypointReader(draw_model.mj_model)
        except ValueError as exc:  # the hand cannot say where its keypoints are: the errors cannot be scored
            logger.warning(f"sequence {sequence.name!r} has keypoints but the model has none ({exc}); keypoint "
                           "errors are not reported")
            return (), None
        return tuple(sequence.keypoint_names), np.asarray(known, dtype=np.float64)
    if sequence.ground_truth is not None and sequence.camera is None:  # synthetic: posed on the drawing hand
        try:
            return draw_model.keypoint_names, draw_model.keypoints(sequence.ground_truth)
        except ValueError:  # a model without the bundled hand's names has no keypoints
            return (), None
    return (), None
