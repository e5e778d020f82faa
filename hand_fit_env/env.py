"""HandFitEnv: one episode is one depth sequence, one step commits the pose of one frame.

The episode lives here; the arguments (:mod:`hand_fit_env.settings`), their checks and the scorer
(:mod:`hand_fit_env.env_config`), what is observed (:mod:`hand_fit_env.observation`) and
the bounds policy (:meth:`hand_fit_env.model.HandModel.check_poses`) live in their own modules.
"""

from __future__ import annotations

import copy
import logging
import threading
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import EzPickle

from hand_fit_env.drawing import draw_frame
from hand_fit_env.env_config import EnvConfig, make_drawer
from hand_fit_env.evaluation import Evaluator
from hand_fit_env.forearm import cut_at_hand_length, cut_forearm, one_sided_strip
from hand_fit_env.keypoints import keypoint_indices
from hand_fit_env.objective import ErrorTerms, likelihood
from hand_fit_env.observation import Observations
from hand_fit_env.sequences import FrameSequence
from hand_fit_env.settings import RENDER_MODES, EnvSettings

logger = logging.getLogger(__name__)

#: the episode state a pickled environment carries (constructor arguments travel by EzPickle)
_EPISODE_STATE = ("_t", "_observed", "_one_sided", "_previous", "_frame_evaluations", "_total_evaluations",
                  "_needs_reset", "_noise_seed", "_closed")


class HandFitEnv(gym.Env, EzPickle):
    """Model-based hand tracking as a Gymnasium environment (the full reference: ``docs/environment.md``).

    Observation (``Dict``): ``"depth"`` ``(H, W)`` float32, the segmented observed frame in mm (0 = no
    hand), without the forearm beyond the previous estimate's wrist where the forearm cut is on;
    ``"previous_estimate"`` ``(D,)`` float64, the pose committed for the previous frame (after ``reset``: the
    initial pose). Action: one pose ``(D,)`` float64 in mm and degrees.

    ``step(pose)`` scores ``pose`` against the current frame, reward ``= -E`` (eq. 1, ``Em`` against the
    previous estimate), commits it and shows the next frame; ``terminated`` after the last frame.
    :meth:`evaluate` and :meth:`likelihood` score hypotheses without advancing, each counted in
    ``info["evaluations"]`` (``"frame"``, ``"total"``); the scoring inside ``step`` is not counted.
    Poses outside ``[lower, upper]`` are refused (``out_of_bounds="reject"``) or clipped (``"clip"``),
    in ``step`` and ``evaluate`` alike; NaN, wrongly shaped or non-numeric poses always raise.

    The arguments (``gym.make("HandFit-v0", ...)`` keywords) and their defaults are the fields of
    :class:`~hand_fit_env.settings.EnvSettings` (``self.settings``); their checks:
    :class:`~hand_fit_env.env_config.EnvConfig` (``self.config``).
    """

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": 30}

    def __init__(self, sequence: str | FrameSequence = "paper-synthetic", **settings: Any) -> None:
        EzPickle.__init__(self, sequence, **settings)
        self._evaluator: Evaluator | None = None
        self._scoring = threading.Lock()  # held while a batch is scored: evaluate() is not re-entrant
        self._closed = False
        self.config = c = EnvConfig.build(EnvSettings.from_kwargs(sequence, **settings))
        self.settings = s = c.settings
        self.model, self.sequence, self.camera, self.weights = c.model, c.sequence, c.camera, c.weights
        self.render_mode, self.out_of_bounds, self.eval_workers = s.render_mode, s.out_of_bounds, s.eval_workers
        self.max_depth_mm, self.segment_band_mm = s.max_depth_mm, c.segment_band_mm
        self._drawer: Evaluator | None = None  # draws a shape-mismatch sequence's frames (make_drawer)
        self._keypoint_index = (keypoint_indices(c.keypoint_names) if c.true_keypoints is not None
                                else np.zeros(0, dtype=np.int64))
        self._observations = Observations(self.sequence, self.camera, self.segment_band_mm, self.max_depth_mm)
        lower, upper, dim = self.model.lower, self.model.upper, self.model.dim
        self.action_space = spaces.Box(lower, upper, shape=(dim,), dtype=np.float64)
        self.observation_space = spaces.Dict({
            "depth": spaces.Box(0.0, self.max_depth_mm, shape=self.camera.shape, dtype=np.float32),
            "previous_estimate": spaces.Box(lower, upper, shape=(dim,), dtype=np.float64),
        })
        self._t, self._frame_evaluations, self._total_evaluations = 0, 0, 0
        self._observed: np.ndarray | None = None  # (H, W) mm, set by reset()
        self._one_sided: np.ndarray | None = None  # (H, W) bool, its pixels scored one-sided (None: none)
        self._previous: np.ndarray | None = None  # (D,), the committed estimate
        self._needs_reset, self._noise_seed = True, None

    @property
    def frame_index(self) -> int:
        """Index of the frame currently observed."""
        return self._t

    @property
    def num_frames(self) -> int:
        """Frames in the sequence."""
        return len(self.sequence)

    @property
    def previous_estimate(self) -> np.ndarray:
        self._check_running()
        return self._previous.copy()

    @property
    def renderer_work_counts(self) -> dict[str, int] | None:
        """The ray caster's work counters in this process
        (:meth:`~hand_fit_env.render.raycast.RaycastDepthRenderer.work_counts`), ``None`` for other backends
        or before the first frame."""
        counts = getattr(getattr(self._evaluator, "renderer", None), "work_counts", None)
        return None if counts is None else counts()

    @property
    def full_frame_renders(self) -> int:
        """Hypotheses re-rendered at full frame because they left the region of interest (diagnostics)."""
        return 0 if self._evaluator is None else self._evaluator.full_frame_renders

    @property
    def evaluations(self) -> dict[str, int]:
        """Hypotheses scored so far: ``{"frame": ..., "total": ...}``."""
        return {"frame": self._frame_evaluations, "total": self._total_evaluations}

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Start the sequence again at frame 0.

        ``options["initial_pose"]`` overrides the initial pose; ``options["initial_pose_from"] =
        "keypoints"`` fits it to frame 0's annotated keypoints (:mod:`hand_fit_env.pose_from_keypoints`, as
        the field's trackers start from a dataset's first annotation; ``info["keypoint_fit_residual_mm"]``
        says how well); otherwise it is the ground truth of frame 0 where known, else the rest pose moved to
        the observed hand's 3-D centroid. ``seed`` seeds ``self.np_random``; a sequence with sensor noise draws each
        episode's noise from it (the same seed gives the same noisy frames). Clean sequences
        do not depend on the seed.
        """
        self._check_open()
        if options is not None and not isinstance(options, dict):
            raise TypeError(f"reset options must be a dict such as {{'initial_pose': pose}}, got "
                            f"{type(options).__name__}")
        options = dict(options or {})
        unknown = set(options) - {"initial_pose", "initial_pose_from"}
        if unknown:
            raise ValueError(f"unknown reset options {sorted(unknown)}; supported: ['initial_pose', "
                             "'initial_pose_from']")
        requested = options.get("initial_pose")
        checked = None if requested is None else self._check_pose(requested, "options['initial_pose']")
        fit_residual = None
        if options.get("initial_pose_from") is not None:
            if options["initial_pose_from"] != "keypoints" or requested is not None:
                raise ValueError("options['initial_pose_from'] must be 'keypoints' (and no 'initial_pose' with it), "
                                 f"got {options['initial_pose_from']!r}")
            checked, fit_residual = self._pose_from_keypoints()
        # everything that can fail runs before the episode state changes; a failure restores the generator
        # (a copy of its state: with seed=None reset() draws from the same Generator object)
        before = (copy.deepcopy(self._np_random), self._np_random_seed, self._noise_seed)
        try:
            super().reset(seed=seed)
            self._noise_seed = int(self.np_random.integers(2**63))
            observed = self._load_frame(0)
            known = checked is not None or self.sequence.ground_truth is not None
            if not known:  # the pose is guessed from the blob: cut it one hand from its far end first
                observed = self._cut_at_hand_length(observed)
            initial = self._observations.initial_pose(observed, self.model) if checked is None else checked
            one_sided = None
            if known:  # cut at the known pose's wrist
                observed = self.cut_forearm(observed, initial, 0)
                one_sided = self.one_sided_pixels(observed, initial)
            self._ready_evaluator().set_frame(observed, initial, one_sided)
        except BaseException:
            self._np_random, self._np_random_seed, self._noise_seed = before
            self._restore_frame()
            raise
        source = ("keypoints" if fit_residual is not None else "option") if checked is not None else (
            "ground_truth" if self.sequence.ground_truth is not None else "centroid")
        self._t, self._frame_evaluations, self._total_evaluations = 0, 0, 0
        self._observed, self._one_sided, self._previous, self._needs_reset = observed, one_sided, initial, False
        extra = {} if fit_residual is None else {"keypoint_fit_residual_mm": fit_residual}
        return self._observation(), self._get_info(initial_pose=initial.copy(), initial_pose_source=source, **extra)

    def _pose_from_keypoints(self) -> tuple[np.ndarray, float]:
        """Frame 0's annotated keypoints fitted (:func:`~hand_fit_env.pose_from_keypoints.fit_pose_to_keypoints`)
        and the fit's mean residual in mm."""
        from hand_fit_env.pose_from_keypoints import fit_pose_to_keypoints

        keypoints = getattr(self.sequence, "keypoints", None)
        if keypoints is None:
            raise ValueError(f"sequence {self.sequence.name!r} has no keypoints to start from")
        fit = fit_pose_to_keypoints(self.model, keypoints[0], self.sequence.keypoint_names)
        return fit.pose, fit.mean_residual_mm

    def step(self, action: np.ndarray) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        self._check_running()
        pose = self._check_pose(action, "action")
        terms = self._score(pose[None, :])
        info = self._get_info(matching_error=float(terms.E[0]), Ed=float(terms.Ed[0]), Es=float(terms.Es[0]),
                              Em=float(terms.Em[0]))
        if self.sequence.ground_truth is not None:
            truth = self.sequence.ground_truth[self._t]
            info["joint_angle_error_deg"] = float(self.model.joint_angle_error_deg(pose, truth))
        if self.config.true_keypoints is not None:
            errors = self.keypoint_errors_mm(pose, self._t)
            info["keypoint_error_mm"], info["keypoint_errors_mm"] = float(np.mean(errors)), errors
        self._previous, self._frame_evaluations = pose, 0
        terminated = self._t + 1 >= len(self.sequence)
        if terminated:
            self._needs_reset = True
        else:
            self._t += 1
            self._observed = self.cut_forearm(self._load_frame(self._t), self._previous, self._t)
            self._one_sided = self.one_sided_pixels(self._observed, self._previous)
            self._evaluator.set_frame(self._observed, self._previous, self._one_sided)
            info["next_frame"] = self._t
            info["next_observed_pixels"] = int(np.count_nonzero(self._observed))
        return self._observation(), 0.0 - float(terms.E[0]), terminated, False, info  # 0.0, not -0.0, for E = 0

    def render(self) -> np.ndarray | None:
        """``rgb_array``: :func:`~hand_fit_env.drawing.draw_frame` of the current frame and estimate, uint8
        RGB (titles, overlay legend, colour bar; depth range and crop from this frame alone, a fixed size)."""
        if self.render_mode is None:
            logger.warning("render() called with render_mode=None; pass render_mode='rgb_array'")
            return None
        self._check_running(allow_finished=True)
        return draw_frame(self._observed, self.render_pose(self._previous), label=f"frame {self._t}")

    def close(self) -> None:
        """Free the renderer. Safe to call more than once; any later use raises ``RuntimeError``."""
        for name in ("_evaluator", "_drawer"):
            if getattr(self, name, None) is not None:
                getattr(self, name).close()
            setattr(self, name, None)
        self._closed = True

    # ------------------------------------------------------------- pickling
    def __getstate__(self) -> dict[str, Any]:
        """Constructor arguments (``EzPickle``) and episode state; no GL resources (made on first use)."""
        return EzPickle.__getstate__(self) | {
            "spec": self.spec, "episode": {name: getattr(self, name) for name in _EPISODE_STATE},
            "np_random": (self._np_random, self._np_random_seed)}

    def __setstate__(self, state: dict[str, Any]) -> None:
        EzPickle.__setstate__(self, state)
        self.spec = state["spec"]
        for name, value in state["episode"].items():
            setattr(self, name, value)
        self._np_random, self._np_random_seed = state["np_random"]

    # ------------------------------------------------------ batched evaluation
    def evaluate_terms(self, poses: np.ndarray) -> ErrorTerms:
        """``E, Ed, Es, Em`` (each ``(N,)``) of ``poses`` ``(N, D)`` against the current frame; counts ``N``.

        Raises:
            RuntimeError: another thread is scoring a batch on this environment at the same moment (its
                renderer's buffers are shared; one environment per thread, or a vector env).
        """
        self._check_running()
        batch = self.model.check_poses(poses, name="poses", out_of_bounds=self.out_of_bounds)
        terms = self._score(batch)
        self._frame_evaluations += batch.shape[0]
        self._total_evaluations += batch.shape[0]
        return terms

    def _score(self, batch: np.ndarray) -> ErrorTerms:
        """The evaluator's terms of ``batch`` ``(N, D)``, one batch at a time (``RuntimeError`` for a second
        thread while one scores)."""
        if not self._scoring.acquire(blocking=False):
            raise RuntimeError("evaluate() was called on this environment while another thread was scoring a batch "
                               "on it: an environment scores one batch at a time (its renderer's buffers are "
                               "shared); make one environment per thread, or use a vector env")
        try:
            return self._ready_evaluator().terms(batch)
        finally:
            self._scoring.release()

    def evaluate(self, poses: np.ndarray) -> np.ndarray:
        """Matching errors ``E`` ``(N,)`` float64 of ``poses`` ``(N, D)`` (mm, degrees)."""
        return self.evaluate_terms(poses).E

    def likelihood(self, poses: np.ndarray) -> np.ndarray:
        """Eq. (2) ``exp(-lambda_e E)`` ``(N,)`` of ``poses`` ``(N, D)``; counted like :meth:`evaluate`."""
        return likelihood(self.evaluate(poses), self.weights.lambda_e)

    @property
    def shrunk_frames(self) -> list[int]:
        """Frames whose segmented hand covered less than half of the previous frame's area (a hole or a shadow
        may have cut it; each is also logged as a warning), among the frames observed so far."""
        return list(self._observations.shrunk_frames)

    @property
    def keypoint_names(self) -> tuple[str, ...]:
        """The keypoints the sequence knows (:meth:`keypoint_errors_mm` scores them); ``()`` for none."""
        return self.config.keypoint_names if self.config.true_keypoints is not None else ()

    def keypoint_errors_mm(self, pose: np.ndarray, t: int) -> np.ndarray:
        """``(K,)`` float64: the 3-D distance in mm between each known keypoint (:attr:`keypoint_names`)
        of ``pose`` ``(D,)`` on this environment's hand and the truth of frame ``t``."""
        self._check_open()
        if self.config.true_keypoints is None:
            raise ValueError(f"sequence {self.sequence.name!r} has no keypoints")
        if isinstance(t, bool) or int(t) != t or not 0 <= t < len(self.sequence):
            raise IndexError(f"frame {t!r} is not in 0..{len(self.sequence) - 1}")
        estimate = self.model.keypoints(pose)[0, self._keypoint_index]
        return np.linalg.norm(estimate - self.config.true_keypoints[int(t)], axis=-1)

    def observed_frame(self, t: int) -> np.ndarray:
        """The segmented observed depth ``(H, W)`` float32 mm of frame ``t`` before the forearm cut (which
        depends on the previous estimate: :meth:`cut_forearm`)."""
        self._check_open()
        if int(t) != t or not 0 <= t < len(self.sequence):
            raise IndexError(f"frame {t!r} is not in 0..{len(self.sequence) - 1}")
        return self._load_frame(int(t))

    def render_pose(self, pose: np.ndarray) -> np.ndarray:
        """Full-frame depth ``(H, W)`` float32 mm of one pose ``(D,)`` (validated like an action), for
        pictures; not a search evaluation (not counted)."""
        self._check_open()
        pose = self._check_pose(pose, "pose")
        return self._ready_evaluator().renderer.render(pose[None, :])[0]

    # ----------------------------------------------------------------- helpers
    def _get_info(self, **extra: Any) -> dict[str, Any]:
        """The ``info`` of ``reset`` and ``step``: the frame observed now (in ``step``, before it advances:
        the frame scored), its evaluations and hand pixels, and ``extra``."""
        return {"frame": self._t, **extra, "evaluations": self.evaluations,
                "observed_pixels": int(np.count_nonzero(self._observed))}

    def _observation(self) -> dict[str, np.ndarray]:
        return {"depth": self._observed.copy(), "previous_estimate": self._previous.copy()}

    def _ready_evaluator(self) -> Evaluator:
        """The evaluator, created on first use (so construction, pickling and ``gym.make`` for the spaces
        alone need no GL context)."""
        self._check_open()
        if self._evaluator is None:  # set to the frame of an episode that was unpickled mid-way
            self._evaluator = self.config.make_evaluator(self._observed, self._previous, self._one_sided)
        return self._evaluator

    def _load_frame(self, t: int) -> np.ndarray:
        evaluator = self._ready_evaluator()
        if self.config.draw_model is self.model:
            return self._observations.frame(t, evaluator.draw_observation, self._noise_seed)
        return self._observations.frame(t, self._draw_by_own_hand, self._noise_seed)

    def _draw_by_own_hand(self, pose: np.ndarray) -> np.ndarray:
        """A synthetic frame of ``pose`` drawn by the sequence's own hand (another shape, its scene, no tracked
        forearm): its evaluator is made at the first frame drawn (a recording draws none)."""
        if self._drawer is None:
            self._drawer = make_drawer(self.config)
        return self._drawer.draw_observation(pose)

    def relocate(self) -> np.ndarray | None:
        """The track is lost: the current frame observed again without the cut at the previous estimate's wrist
        (one hand length from the blob's far end instead, where the forearm cut is on) and scored from now on
        without ``Em`` (no previous estimate, as on a first frame: the lost one would pull the search back);
        returns the rest pose at the observed hand's 3-D centroid, a guess for a wide search, or ``None`` where
        no hand pixel is observed (the hand is out of view). ``step`` then commits as usual."""
        self._check_running()
        self._observed, self._one_sided = self._cut_at_hand_length(self._load_frame(self._t)), None
        self._ready_evaluator().set_frame(self._observed, None)
        if not np.any(self._observed > 0):
            return None
        return self.model.pose_at_centroid(self._observed, self.camera)

    def cut_forearm(self, observed: np.ndarray, pose: np.ndarray, t: int) -> np.ndarray:
        """Frame ``t``'s ``observed`` ``(H, W)`` mm without the pixels beyond ``pose``'s (``(D,)``, mm and
        degrees) wrist plane (:func:`~hand_fit_env.forearm.cut_forearm`), where the forearm cut is on
        (``forearm_cut_mm``); as it is otherwise. ``step`` cuts each frame at the previous estimate's wrist."""
        if self.config.forearm_cut_mm is None:
            return observed
        try:
            keypoints = self.model.keypoints(pose)[0]
        except ValueError:  # a hand without the bundled hand's keypoints has no wrist to cut at
            return observed
        cut, _ = cut_forearm(observed, self.camera, keypoints, self.model.keypoint_names,
                             self.config.forearm_cut_mm, t)
        return cut

    def one_sided_pixels(self, observed: np.ndarray, pose: np.ndarray) -> np.ndarray | None:
        """``(H, W)`` bool: the pixels of the cut frame ``observed`` ``(H, W)`` mm beyond ``pose``'s wrist plane
        moved ``forearm_one_sided_mm`` towards the forearm (:func:`~hand_fit_env.forearm.one_sided_strip`),
        which count only where a hypothesis draws on them; ``None`` where there are none or it is off.
        ``step`` marks them at the previous estimate's wrist."""
        if self.config.forearm_one_sided_mm is None:
            return None
        try:
            keypoints = self.model.keypoints(pose)[0]
        except ValueError:  # a hand without the bundled hand's keypoints has no wrist
            return None
        return one_sided_strip(observed, self.camera, keypoints, self.model.keypoint_names,
                               self.config.forearm_one_sided_mm)

    def _cut_at_hand_length(self, observed: np.ndarray) -> np.ndarray:
        """``observed`` ``(H, W)`` mm cut one hand length (the model's, fingertip to wrist) from the blob's far end
        (:func:`~hand_fit_env.forearm.cut_at_hand_length`), where the forearm cut is on."""
        if self.config.forearm_cut_mm is None:
            return observed
        try:
            keypoints = self.model.keypoints(self.model.rest_pose)[0]
        except ValueError:  # a hand without the bundled hand's keypoints
            return observed
        names = self.model.keypoint_names
        length = float(np.linalg.norm(keypoints[names.index("middle_tip")] - keypoints[names.index("wrist")]))
        cut, _ = cut_at_hand_length(observed, self.camera, length, self.config.forearm_cut_mm)
        return cut

    def _restore_frame(self) -> None:
        """After a failed reset: the scorer back on the frame the episode was at (a failure here is logged, not
        raised over the reset's own error)."""
        if self._evaluator is None or self._observed is None:
            return
        try:
            self._evaluator.set_frame(self._observed, self._previous, self._one_sided)
        except Exception:  # noqa: BLE001  (the reset's error is the one to show)
            logger.exception("could not put the scorer back on frame %d after a failed reset()", self._t)

    def _check_pose(self, pose: object, name: str) -> np.ndarray:
        return self.model.check_pose(pose, name=name, out_of_bounds=self.out_of_bounds)

    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError("this HandFitEnv is closed; create a new one with gym.make('HandFit-v0')")

    def _check_running(self, allow_finished: bool = False) -> None:
        self._check_open()
        if self._previous is None:
            raise RuntimeError("call reset() before step(), evaluate() or render()")
        if self._needs_reset and not allow_finished:
            raise RuntimeError(f"the episode is over (all {len(self.sequence)} frames were stepped); reset() first")
