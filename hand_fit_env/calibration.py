"""Calibration: the hand's shape, with the poses, from a few frames of a sequence, on the tracking objective.

Trackers of the field fit the shape to each user before tracking and then hold it fixed (Taylor et al.,
SIGGRAPH 2016; Tkach et al., SIGGRAPH Asia 2017: online; Qian et al., CVPR 2014: per user). Here, with
``E`` of eq. (1) (Li & Zhou 2014, section 3) summed over the frames as the one objective:

1. **Frames**: ``frames`` frames spread evenly over the first ``span`` frames, where tracking from the
   sequence's start holds best (a user's calibration gesture; the first and the last included).
2. **Initial poses**: those frames are tracked from the sequence's start at the starting shape
   (``psopf-refine``, ``evaluations_per_frame`` per frame), as a user's tracker would; the estimates at the
   chosen frames are the starting poses. Ground truth is never read beyond what the environment gives
   every tracker (its initial pose).
3. **Shape search** (``sweeps`` sweeps): a pattern search over the 26 shape parameters
   (:meth:`HandShape.to_vector <hand_fit_env.shape.HandShape.to_vector>`) within :meth:`HandShape.bounds
   <hand_fit_env.shape.HandShape.bounds>`, moving the hand's overall length, each finger's length, then
   (after two sweeps) each segment's, each finger's width, the palm and the thumb base a step down or up;
   the steps halve after a sweep that improves nothing. A candidate shape is scored by its *profile*: the
   summed ``E`` after a local search of every frame's pose at that shape (coordinate steps of 1 mm and
   2 degrees, all DOF in one batch, three sweeps), so that the poses follow the shape. ``E`` is eq. (1)
   without the smoothness term (the frames are not consecutive).

The result is the shape (for ``gym.make(..., shape=...)`` / ``--shape FILE``), the frames' poses and
the summed ``E`` before and after. ``docs/calibration.md`` has the measured times (about 20 s for the
defaults at 320 x 240 on the ray caster, 2 cores) and what it recovers.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np

import optimizers
from hand_fit_env.evaluation import FrameEvaluator, frame_evaluator
from hand_fit_env.model import HandModel
from hand_fit_env.settings import EnvSettings
from hand_fit_env.shape import FINGERS, HandShape
from hand_fit_env.tracking import track
from optimizers.checks import integer

logger = logging.getLogger(__name__)

DEFAULT_FRAMES = 8
#: the frames are spread over the first this many frames of the sequence (where tracking from the start holds)
DEFAULT_SPAN = 40
DEFAULT_SWEEPS = 6
#: the shape search's first steps: scales (lengths, widths, palm) and the thumb base (mm); they halve after a
#: sweep that improves nothing
INITIAL_SCALE_STEP = 0.06
INITIAL_THUMB_STEP_MM = 4.0
#: sweeps before single segments are searched too (whole fingers and the whole hand first)
WHOLE_FINGER_SWEEPS = 2
#: the poses' local search at each candidate shape: sweeps, and the first steps (mm, degrees)
POSE_SWEEPS = 3
POSE_STEP_MM, POSE_STEP_DEG = 1.0, 2.0
#: the method that tracks the poses at the start
POSE_METHOD = "psopf-refine"


@dataclass
class CalibrationResult:
    """What :func:`calibrate` found.

    Attributes:
        shape: the estimated :class:`~hand_fit_env.shape.HandShape`.
        frames: ``(K,)`` the frame indices used.
        poses: ``(K, D)`` the poses at those frames (mm, degrees), at ``shape``.
        error_before, error_after: ``E`` summed over the frames at the starting shape (with the tracked poses
            refined as every candidate's are) and at the result (the smoothness term left out).
        shape_evaluations: candidate shapes scored.
        seconds: wall time, the initial tracking included.
        history: the summed ``E`` after each sweep.
    """

    shape: HandShape
    frames: np.ndarray
    poses: np.ndarray
    error_before: float
    error_after: float
    shape_evaluations: int
    seconds: float
    history: list[float] = field(default_factory=list)


class _FrameSet:
    """The chosen frames (segmented observed depth, and the pixels of each scored one-sided or ``None``) and the
    settings to score poses on them at any shape."""

    def __init__(self, settings: EnvSettings, camera, observed: list[np.ndarray],
                 one_sided: list[np.ndarray | None], model: HandModel) -> None:
        self.settings, self.camera, self.observed, self.one_sided = settings, camera, observed, one_sided
        self.lower, self.upper = model.lower, model.upper
        self.pose_step = np.where(np.isin(np.arange(model.dim), model.translation_dofs), POSE_STEP_MM, POSE_STEP_DEG)
        self.evaluations = 0

    def evaluator(self, shape: HandShape) -> FrameEvaluator:
        return frame_evaluator(self.settings.replace(shape=shape).tracked_model(), self.camera, self.settings)

    def profile(self, shape: HandShape, poses: np.ndarray) -> tuple[float, np.ndarray]:
        """The summed E of the frames at ``shape`` after a local search of each pose from ``poses`` ``(K, D)``,
        and the poses found."""
        evaluator = self.evaluator(shape)
        self.evaluations += 1
        try:
            out, total = poses.copy(), 0.0
            for k, frame in enumerate(self.observed):
                evaluator.set_frame(frame, None, self.one_sided[k])
                out[k], error = self._local_search(evaluator, poses[k])
                total += error
            return total, out
        finally:
            evaluator.close()

    def _local_search(self, evaluator: FrameEvaluator, pose: np.ndarray) -> tuple[np.ndarray, float]:
        """Coordinate steps up and down for every DOF at once (one batch), then the best single step or all
        improving steps together; the steps halve when nothing improves."""
        dim = pose.shape[0]
        error, step = float(evaluator.terms(pose[None]).E[0]), self.pose_step.copy()
        for _ in range(POSE_SWEEPS):
            moves = np.repeat(np.eye(dim) * step, 2, axis=0) * np.tile([-1.0, 1.0], dim)[:, None]
            candidates = np.clip(pose + moves, self.lower, self.upper)
            errors = evaluator.terms(candidates).E.reshape(dim, 2)
            best = errors.min(axis=1)
            signs = np.where(errors.argmin(axis=1) == 0, -1.0, 1.0)
            together = np.clip(pose + np.where(best < error, signs * step, 0.0), self.lower, self.upper)
            together_error = float(evaluator.terms(together[None]).E[0])
            j = int(np.argmin(best))
            if together_error < min(error, best[j]):
                pose, error = together, together_error
            elif best[j] < error:
                pose, error = candidates[2 * j + int(errors[j].argmin())], float(best[j])
            else:
                step = step / 2.0
        return pose, error


def calibrate(settings: EnvSettings, frames: int = DEFAULT_FRAMES, *, span: int = DEFAULT_SPAN,
              sweeps: int = DEFAULT_SWEEPS, evaluations_per_frame: int = 1800, seed: int = 0) -> CalibrationResult:
    """Estimate the hand's shape, with the poses, from ``frames`` frames of ``settings``' sequence (the module
    docstring says how). The search starts from ``settings.shape`` (default: the bundled hand as drawn).

    Args:
        settings: the environment (sequence, camera, backend, ...); ``"raycast"`` is much the fastest.
        frames: frames used (>= 1), spread over the first ``span`` frames (fewer where the sequence is shorter).
        sweeps: sweeps of the shape search (>= 1).
        evaluations_per_frame: the budget of the initial tracking per frame.
        seed: seeds the initial tracking and the sequence's sensor noise.

    Raises:
        ValueError: bad arguments.
    """
    for name, value in (("frames", frames), ("span", span), ("sweeps", sweeps),
                        ("evaluations_per_frame", evaluations_per_frame)):
        integer(name, value)
    if frames > span:
        raise ValueError(f"frames {frames} > span {span}: the frames are chosen among the first span frames; give "
                         f"--frames at most {span}, or a longer --span")
    started = time.perf_counter()
    chosen, tracked, frame_set = _initial_poses(settings, frames, span, evaluations_per_frame, seed)
    shape = settings.shape or HandShape()
    before, poses = frame_set.profile(shape, tracked)
    x, total, step, history = shape.to_vector(), before, _initial_steps(), []
    for sweep in range(sweeps):
        x, total, poses, improved = _sweep(frame_set, x, total, poses, step, per_segment=sweep >= WHOLE_FINGER_SWEEPS)
        if not improved:
            step = step / 2.0
        history.append(total)
        logger.info(f"calibration sweep {sweep + 1}/{sweeps}: summed E {total:.3f} (from {before:.3f}), "
                    f"{frame_set.evaluations} shapes scored")
    return CalibrationResult(HandShape.from_vector(x), chosen, poses, before, total, frame_set.evaluations,
                             time.perf_counter() - started, history)


def _initial_poses(settings: EnvSettings, frames: int, span: int, budget: int, seed: int):
    """The chosen frames, the poses tracked there and the frames' observed depth."""
    sequence = settings.load_sequence(HandModel(settings.model_path, settings.shape))
    env = settings.for_sequence(sequence).make_env(sequence)  # a recording keeps its own camera
    try:
        base = env.unwrapped
        last = min(span, base.num_frames) - 1
        chosen = np.unique(np.linspace(0, last, frames).round().astype(np.int64))
        result = track(env, optimizers.make(POSE_METHOD), budget, seed=seed, max_frames=last + 1)
        # each frame as the tracker scored it: without the forearm beyond the previous estimate's wrist (the
        # frame's own for the first) and the strip before the cut one-sided, so the shape is not stretched over
        # the arm
        before = [result.estimates[max(int(t) - 1, 0)] for t in chosen]
        observed = [base.cut_forearm(base.observed_frame(int(t)), pose, int(t))
                    for t, pose in zip(chosen, before, strict=True)]
        one_sided = [base.one_sided_pixels(frame, pose) for frame, pose in zip(observed, before, strict=True)]
        return chosen, result.estimates[chosen].copy(), _FrameSet(base.settings, base.camera, observed, one_sided,
                                                                  base.model)
    finally:
        env.close()


def _initial_steps() -> np.ndarray:
    step = np.full(26, INITIAL_SCALE_STEP)
    step[23:] = INITIAL_THUMB_STEP_MM
    return step


def _directions(per_segment: bool) -> list[np.ndarray]:
    """The shape search's moves: every segment length together, each finger's lengths together, then
    (``per_segment``) each segment alone, then the widths, the palm and the thumb base one by one."""
    eye = np.eye(26)
    together = eye[:15].sum(axis=0)
    fingers = [eye[3 * i: 3 * i + 3].sum(axis=0) for i in range(len(FINGERS))]
    segments = [eye[i] for i in range(15)] if per_segment else []
    return [together, *fingers, *segments, *(eye[i] for i in range(15, 26))]


def _sweep(frame_set: _FrameSet, x: np.ndarray, total: float, poses: np.ndarray, step: np.ndarray,
           per_segment: bool):
    """One sweep over the moves: a step down and up along each, kept where the profiled E goes down."""
    lower, upper = HandShape.bounds()
    improved = False
    for direction in _directions(per_segment):
        size = float(np.max(step * direction))
        for sign in (-1.0, 1.0):
            candidate = np.clip(x + sign * size * direction, lower, upper)
            if np.array_equal(candidate, x):
                continue
            error, refined = frame_set.profile(HandShape.from_vector(candidate), poses)
            if error < total - 1e-9:
                x, total, poses, improved = candidate, error, refined, True
                break
    return x, total, poses, improved
