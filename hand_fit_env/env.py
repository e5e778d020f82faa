"""HandFitEnv: one episode is one depth sequence, one step commits the pose of one frame."""

from __future__ import annotations

import os
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from hand_fit_env.camera import Camera
from hand_fit_env.drawing import draw_frame
from hand_fit_env.evaluation import DEFAULT_ROI_MARGIN_PX, FrameEvaluator, check_roi_margin
from hand_fit_env.model import HandModel
from hand_fit_env.objective import ErrorTerms, ObjectiveWeights, likelihood
from hand_fit_env.parallel import ParallelEvaluator
from hand_fit_env.render import check_renderer_options, make_renderer
from hand_fit_env.segmentation import segment_depth_band
from hand_fit_env.sequences import Sequence, make_sequence

OUT_OF_BOUNDS_POLICIES = ("reject", "clip")
DEFAULT_SEGMENT_BAND_MM = 150.0
_EPISODE_STATE = ("_t", "_observed", "_previous", "_frame_evaluations", "_total_evaluations", "_needs_reset",
                  "_noise_seed", "_closed")


class HandFitEnv(gym.Env):
    """Model-based hand tracking as a Gymnasium environment.

    Observation (``Dict``):
        ``"depth"``: ``(H, W)`` float32, the segmented observed frame in mm (0 = no hand).
        ``"previous_estimate"``: ``(D,)`` float64, the pose committed for the previous
        frame (after ``reset``: the initial pose).

    Action: ``(D,)`` float64 pose in mm and degrees, within ``[lower, upper]``.

    ``step(pose)`` scores ``pose`` against the current frame, reward ``= -E`` (eq. 1
    with ``Em`` against the previous estimate), commits it as the new previous
    estimate and shows the next frame; ``terminated`` after the last frame.

    Search budget: :meth:`evaluate` and :meth:`likelihood` score hypotheses
    without advancing; every hypothesis they score is counted in
    ``info["evaluations"]`` (``"frame"``: this frame so far, ``"total"``: this
    episode). The one scoring of the committed pose inside ``step`` is not a
    search evaluation and is not counted.

    Out-of-bound poses (any DOF outside ``[lower, upper]``) are rejected with a
    ``ValueError`` by default; ``out_of_bounds="clip"`` clips them instead, in
    ``step`` and ``evaluate`` alike. NaN, infinite, wrongly shaped or non-numeric
    poses are always rejected.

    Args:
        sequence: ``"paper-synthetic"`` or a :class:`~hand_fit_env.sequences.Sequence`.
        model_path: an MJCF hand (default: the bundled ``assets/hand.xml``).
        camera: intrinsics for synthetic sequences (default Kinect v1, 640 x 480);
            a recorded sequence brings its own, and a different one here is an error.
        render_mode: ``None`` or ``"rgb_array"``. ``gym.make(..., render_mode="human")`` is
            Gymnasium's own ``HumanRendering`` wrapper around ``"rgb_array"``: it needs pygame
            (``pip install "gymnasium[classic-control]"``) and a display.
        max_depth_mm: observation upper bound; observed pixels farther than this
            are treated as no data (set to 0).
        lambda_d, lambda_s, lambda_m, depth_clamp_mm, lambda_e: objective constants
            (paper defaults, see :class:`~hand_fit_env.objective.ObjectiveWeights`).
        roi_margin_px: region-of-interest margin for rendering hypotheses (``None``:
            always full frame). Errors are the full-frame errors either way.
        segment_band_mm: the hand's depth band for
            :func:`~hand_fit_env.segmentation.segment_depth_band` (nearest connected
            blob that is hand-like: not larger than a hand at its depth, not along most of the
            image border; a frame without one is a frame with no hand); ``"auto"`` (default)
            segments recorded sequences (those with their own camera) with 150 mm and takes
            synthetic frames as they are (already segmented); ``None`` never segments.
        out_of_bounds: ``"reject"`` or ``"clip"``.
        backend: the depth renderer: ``"egl"`` (MuJoCo's OpenGL renderer, default and the
            reference), ``"warp"`` (MuJoCo Warp ray tracing on a GPU, else the CPU; the ``[warp]``
            extra) or ``"raycast"`` (analytic ray casting of the primitives on the CPU with the
            objective fused in, much the fastest on a CPU; the ``[raycast]`` extra, numba).
        tessellation: ``(numslices, numstacks)`` of the renderer's primitive meshes;
            ``None`` keeps the model's (see :class:`~hand_fit_env.render.EGLDepthRenderer`).
            Observed synthetic frames and hypotheses use the same meshes.
        workers: processes that score each batch (this one included), each with its
            own renderer (:class:`~hand_fit_env.parallel.ParallelEvaluator`); the
            observed frame is sent to them once per frame. Errors match ``workers=1``
            up to the renderer's tile rounding (depth within 0.01 mm).
        threads: ``"raycast"`` only: threads over the hypotheses of a batch (default ``None``:
            all cores); results do not depend on it. With ``workers > 1`` each process uses
            this many threads.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(
        self,
        sequence: str | Sequence = "paper-synthetic",
        *,
        model_path: str | os.PathLike[str] | None = None,
        camera: Camera | None = None,
        render_mode: str | None = None,
        max_depth_mm: float = 2000.0,
        lambda_d: float = ObjectiveWeights.lambda_d,
        lambda_s: float = ObjectiveWeights.lambda_s,
        lambda_m: float = ObjectiveWeights.lambda_m,
        depth_clamp_mm: float = ObjectiveWeights.depth_clamp_mm,
        lambda_e: float = ObjectiveWeights.lambda_e,
        roi_margin_px: int | None = DEFAULT_ROI_MARGIN_PX,
        segment_band_mm: float | str | None = "auto",
        out_of_bounds: str = "reject",
        backend: str = "egl",
        tessellation: tuple[int, int] | None = None,
        workers: int = 1,
        threads: int | None = None,
    ) -> None:
        self._init_kwargs = dict(
            sequence=sequence, model_path=model_path, camera=camera, render_mode=render_mode,
            max_depth_mm=max_depth_mm, lambda_d=lambda_d, lambda_s=lambda_s, lambda_m=lambda_m,
            depth_clamp_mm=depth_clamp_mm, lambda_e=lambda_e, roi_margin_px=roi_margin_px,
            segment_band_mm=segment_band_mm, out_of_bounds=out_of_bounds, backend=backend, tessellation=tessellation,
            workers=workers, threads=threads,
        )
        self._renderer = None
        self._evaluator: FrameEvaluator | None = None
        self._closed = False
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        if out_of_bounds not in OUT_OF_BOUNDS_POLICIES:
            raise ValueError(f"out_of_bounds must be one of {OUT_OF_BOUNDS_POLICIES}, got {out_of_bounds!r}")
        if camera is not None and not isinstance(camera, Camera):
            raise TypeError(f"camera must be a hand_fit_env.Camera (e.g. Camera() for the Kinect v1 at 640x480, "
                            f"Camera().scaled(0.5) for 320x240) or None, got {camera!r}")
        if not np.isfinite(max_depth_mm) or max_depth_mm <= 0:
            raise ValueError(f"max_depth_mm must be a finite number > 0, got {max_depth_mm!r}")
        self.render_mode = render_mode
        self.out_of_bounds = out_of_bounds
        self.max_depth_mm = float(max_depth_mm)
        if segment_band_mm is not None and segment_band_mm != "auto" and (
                isinstance(segment_band_mm, str) or not np.isfinite(segment_band_mm) or segment_band_mm <= 0):
            raise ValueError(f"segment_band_mm must be 'auto', None or a number > 0 (mm), got {segment_band_mm!r}")
        self.weights = ObjectiveWeights(lambda_d, lambda_s, lambda_m, depth_clamp_mm, lambda_e)
        self.model = HandModel(model_path)
        self.sequence = make_sequence(sequence, self.model) if isinstance(sequence, str) else sequence
        if not isinstance(self.sequence, Sequence) or len(self.sequence) == 0:
            raise ValueError(
                f"sequence must be 'paper-synthetic' or a non-empty Sequence object, got {sequence!r}"
            )
        gt = self.sequence.ground_truth
        if gt is not None and np.shape(gt)[1] != self.model.dim:
            raise ValueError(f"sequence ground truth has {np.shape(gt)[1]} DOF, the model has {self.model.dim}")
        seq_camera = self.sequence.camera
        if seq_camera is not None and camera is not None and camera != seq_camera:
            raise ValueError(f"camera={camera} differs from the sequence's own camera {seq_camera}")
        self.camera = seq_camera or camera or Camera()
        if segment_band_mm == "auto":
            segment_band_mm = DEFAULT_SEGMENT_BAND_MM if seq_camera is not None else None
        self.segment_band_mm = segment_band_mm
        check_renderer_options(backend, tessellation, threads)
        check_roi_margin(roi_margin_px)
        if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 1:
            raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
        self._backend, self._tessellation, self._roi_margin_px = backend, tessellation, roi_margin_px
        self._threads = threads
        self.workers = int(workers)

        lower, upper = self.model.lower, self.model.upper
        self.action_space = spaces.Box(lower, upper, shape=(self.model.dim,), dtype=np.float64)
        self.observation_space = spaces.Dict(
            {
                "depth": spaces.Box(0.0, self.max_depth_mm, shape=self.camera.shape, dtype=np.float32),
                "previous_estimate": spaces.Box(lower, upper, shape=(self.model.dim,), dtype=np.float64),
            }
        )
        self._t = 0
        self._observed: np.ndarray | None = None
        self._previous: np.ndarray | None = None
        self._frame_evaluations = 0
        self._total_evaluations = 0
        self._needs_reset = True
        self._noise_seed: int | None = None

    # ---------------------------------------------------------------- properties
    @property
    def frame_index(self) -> int:
        """Index of the frame currently observed."""
        return self._t

    @property
    def num_frames(self) -> int:
        return len(self.sequence)

    @property
    def previous_estimate(self) -> np.ndarray:
        self._check_running()
        return self._previous.copy()

    @property
    def full_frame_renders(self) -> int:
        """Hypotheses re-rendered at full frame because they left the region of interest (diagnostics)."""
        return 0 if self._evaluator is None else self._evaluator.fallbacks

    @property
    def evaluations(self) -> dict[str, int]:
        """Hypotheses scored so far: ``{"frame": ..., "total": ...}``."""
        return {"frame": self._frame_evaluations, "total": self._total_evaluations}

    # ------------------------------------------------------------------ gym API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Start the sequence again at frame 0.

        ``options["initial_pose"]`` overrides the initial pose; otherwise it is the
        ground truth of frame 0 where known, else the rest pose moved to the observed
        hand's 3-D centroid.

        ``seed`` seeds ``self.np_random``; a sequence with sensor noise
        (``"paper-synthetic-noisy"``) draws each episode's noise from it, so the same
        seed gives the same noisy frames and different seeds different ones. Clean
        sequences do not depend on the seed.
        """
        self._check_open()
        super().reset(seed=seed)
        self._noise_seed = int(self.np_random.integers(2**63))
        options = dict(options or {})
        unknown = set(options) - {"initial_pose"}
        if unknown:
            raise ValueError(f"unknown reset options {sorted(unknown)}; supported: ['initial_pose']")
        self._t = 0
        self._frame_evaluations = 0
        self._total_evaluations = 0
        self._observed = self._load_frame(0)
        if options.get("initial_pose") is not None:
            initial = self._check_pose(options["initial_pose"], "options['initial_pose']")
        elif self.sequence.ground_truth is not None:
            initial = np.asarray(self.sequence.ground_truth[0], dtype=np.float64).copy()
        else:
            initial = self.pose_at_centroid(self._observed)
        self._previous = initial
        self._ready_evaluator().set_frame(self._observed, self._previous)
        self._needs_reset = False
        info = {"frame": 0, "initial_pose": initial.copy(), "evaluations": self.evaluations,
                "observed_pixels": int(np.count_nonzero(self._observed))}
        return self._observation(), info

    def step(self, action: np.ndarray) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        self._check_running()
        pose = self._check_pose(action, "action")
        terms = self._ready_evaluator().terms(pose[None, :])
        info: dict[str, Any] = {
            "frame": self._t,
            "matching_error": float(terms.E[0]),
            "Ed": float(terms.Ed[0]),
            "Es": float(terms.Es[0]),
            "Em": float(terms.Em[0]),
            "evaluations": self.evaluations,
            "observed_pixels": int(np.count_nonzero(self._observed)),
        }
        gt = self.sequence.ground_truth
        if gt is not None:
            info["joint_angle_error_deg"] = float(self.model.finger_angle_error_deg(pose, gt[self._t]))
        reward = -float(terms.E[0])
        self._previous = pose
        self._frame_evaluations = 0
        terminated = self._t + 1 >= len(self.sequence)
        if terminated:
            self._needs_reset = True
        else:
            self._t += 1
            self._observed = self._load_frame(self._t)
            self._evaluator.set_frame(self._observed, self._previous)
        return self._observation(), reward, terminated, False, info

    def render(self) -> np.ndarray | None:
        """``rgb_array``: :func:`~hand_fit_env.drawing.draw_frame` of the current frame, uint8 RGB.

        A header (column titles, depth colour bar in mm, overlay legend: red observed only, green
        estimate only, yellow both; the crop) above observed depth with the estimate's contour |
        current estimate | silhouette overlay. The depth range and the crop come from this frame alone
        (the crop widened to the camera's aspect ratio), so colours may differ between calls but the
        image size does not: ``(HEADER_HEIGHT + h, 3 w + 2 GAP_PX, 3)`` with ``h = max(240, H)`` and
        ``w = round(h W / H)`` for a ``W x H`` camera (for videos of a run, use a fixed
        :class:`~hand_fit_env.drawing.View` with :func:`~hand_fit_env.drawing.draw_rows`).
        """

        if self.render_mode is None:
            gym.logger.warn("render() called with render_mode=None; pass render_mode='rgb_array'")
            return None
        self._check_running(allow_finished=True)
        return draw_frame(self._observed, self.render_pose(self._previous), label=f"frame {self._t}")

    def close(self) -> None:
        """Free the renderer. Safe to call more than once; any later use raises ``RuntimeError``."""
        if getattr(self, "_evaluator", None) is not None:
            self._evaluator.close()
        self._renderer = None
        self._evaluator = None
        self._closed = True

    # ------------------------------------------------------------- pickling
    def __getstate__(self) -> dict[str, Any]:
        """Constructor arguments and episode state; no GL resources (a new renderer is made on first use)."""
        episode = {name: getattr(self, name) for name in _EPISODE_STATE}
        return {"init": self._init_kwargs, "spec": self.spec, "episode": episode,
                "np_random": (self._np_random, self._np_random_seed)}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__init__(**state["init"])
        self.spec = state["spec"]
        for name, value in state["episode"].items():
            setattr(self, name, value)
        self._np_random, self._np_random_seed = state["np_random"]

    # ------------------------------------------------------ batched evaluation
    def evaluate_terms(self, poses: np.ndarray) -> ErrorTerms:
        """``E, Ed, Es, Em`` (each ``(N,)``) of ``poses`` ``(N, D)`` against the current frame.

        Does not advance; counts ``N`` evaluations.
        """
        self._check_running()
        batch = self._check_poses(poses, "poses")
        terms = self._ready_evaluator().terms(batch)
        self._frame_evaluations += batch.shape[0]
        self._total_evaluations += batch.shape[0]
        return terms

    def evaluate(self, poses: np.ndarray) -> np.ndarray:
        """Matching errors ``E`` ``(N,)`` float64 of ``poses`` ``(N, D)`` (mm, degrees)."""
        return self.evaluate_terms(poses).E

    def likelihood(self, poses: np.ndarray) -> np.ndarray:
        """Eq. (2) ``exp(-lambda_e E)`` ``(N,)`` of ``poses`` ``(N, D)``; counted like :meth:`evaluate`."""
        return likelihood(self.evaluate(poses), self.weights.lambda_e)

    def observed_frame(self, t: int) -> np.ndarray:
        """The segmented observed depth ``(H, W)`` float32 mm of frame ``t``, as ``step`` shows it."""
        self._check_open()
        if int(t) != t or not 0 <= t < len(self.sequence):
            raise IndexError(f"frame {t!r} is not in 0..{len(self.sequence) - 1}")
        return self._load_frame(int(t))

    def render_pose(self, pose: np.ndarray) -> np.ndarray:
        """Full-frame depth ``(H, W)`` float32 mm of one pose ``(D,)``, for pictures.

        Not a search evaluation (not counted); the pose is validated like an action.
        """
        self._check_open()
        pose = self._check_pose(pose, "pose")
        self._ready_evaluator()
        return self._renderer.render(pose[None, :])[0]

    def pose_at_centroid(self, observed_mm: np.ndarray) -> np.ndarray:
        """The rest pose with its translation at the 3-D centroid of the observed hand (mm).

        The centroid is the mean of the back-projected hand pixels; the result is
        clipped into the bounds. With no hand pixels, the rest pose itself.
        """
        pose = self.model.rest_pose.copy()
        v, u = np.nonzero(observed_mm > 0)
        if u.size:
            centroid = self.camera.backproject(u, v, observed_mm[v, u]).mean(axis=0)
            pose[self.model.translation_dofs[:3]] = centroid[: len(self.model.translation_dofs[:3])]
        return np.clip(pose, self.model.lower, self.model.upper)

    # ----------------------------------------------------------------- helpers
    def _observation(self) -> dict[str, np.ndarray]:
        return {"depth": self._observed.copy(), "previous_estimate": self._previous.copy()}

    def _ready_evaluator(self) -> FrameEvaluator:
        """The evaluator, creating the renderer on first use (so construction, pickling and
        ``gym.make`` for the spaces alone need no GL context)."""
        self._check_open()
        if self._evaluator is None:
            if self.workers > 1:
                evaluator = ParallelEvaluator(self.model, self.camera, self._backend, self._tessellation,
                                              self.weights, self._roi_margin_px, self.workers, self._threads)
            else:
                renderer = make_renderer(self.model, self.camera, self._backend, self._tessellation, self._threads)
                evaluator = FrameEvaluator(renderer, self.weights, self._roi_margin_px)
            try:
                if self._observed is not None:  # unpickled mid-episode
                    evaluator.set_frame(self._observed, self._previous)
            except Exception:
                evaluator.close()
                raise
            self._renderer, self._evaluator = evaluator.renderer, evaluator
        return self._evaluator

    def _load_frame(self, t: int) -> np.ndarray:
        depth = self.sequence.observed_depth(t, self._ready_evaluator().draw_observation)
        depth = np.asarray(depth, dtype=np.float32)
        if depth.shape != self.camera.shape:
            raise ValueError(
                f"frame {t} of sequence {self.sequence.name!r} has shape {depth.shape}, expected {self.camera.shape}"
            )
        noise = getattr(self.sequence, "noise", None)
        if noise is not None:
            if self._noise_seed is None:
                raise RuntimeError(f"sequence {self.sequence.name!r} is noisy and its noise is seeded by reset(); "
                                   "call reset(seed=...) first")
            depth = noise.apply(depth, self.camera, np.random.default_rng([self._noise_seed, t]))
        if self.segment_band_mm is not None:
            depth = segment_depth_band(depth, self.segment_band_mm, self.max_depth_mm,
                                       focal_px=(self.camera.fx, self.camera.fy))
        else:
            depth = np.where((depth > 0) & (depth <= self.max_depth_mm), depth, 0.0).astype(np.float32)
        return depth

    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError("this HandFitEnv is closed; create a new one with gym.make('HandFit-v0')")

    def _check_running(self, allow_finished: bool = False) -> None:
        self._check_open()
        if self._previous is None:
            raise RuntimeError("call reset() before step(), evaluate() or render()")
        if self._needs_reset and not allow_finished:
            raise RuntimeError(
                f"the episode is over (all {len(self.sequence)} frames were stepped); call reset() first"
            )

    def _check_poses(self, poses: object, name: str) -> np.ndarray:
        batch = self.model.validate_poses(poses, name=name)
        outside = self.model.out_of_bounds(batch)
        if outside.any():
            if self.out_of_bounds == "clip":
                return np.clip(batch, self.model.lower, self.model.upper)
            row = batch[int(np.argmax(outside))]
            bad = np.flatnonzero((row < self.model.lower) | (row > self.model.upper))
            detail = ", ".join(
                f"{self.model.dof_names[i]}={row[i]:g} not in [{self.model.lower[i]:g}, {self.model.upper[i]:g}]"
                for i in bad[:4]
            )
            raise ValueError(
                f"{name}: {int(outside.sum())} pose(s) outside the joint limits ({detail}); "
                "keep poses within action_space or create the env with out_of_bounds='clip'"
            )
        return batch

    def _check_pose(self, pose: object, name: str) -> np.ndarray:
        if np.ndim(pose) != 1 or np.shape(pose)[0] != self.model.dim:
            raise ValueError(f"{name} must be one pose of shape ({self.model.dim},) in mm and degrees, got shape "
                             f"{np.shape(pose)}")
        return self._check_poses(pose, name)[0].copy()
