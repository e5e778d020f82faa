"""The tracking loop: :func:`track` runs an :class:`~optimizers.protocol.Optimizer` over a sequence.

Per frame it drives ``begin_frame`` / ``ask`` / ``tell`` within the frame's budget, scores each batch
as ``env.step`` would commit it, checks what the optimizer returns (:class:`OptimizerError` for a
broken protocol), commits the estimate through ``env.step`` and records the frame. Every 10th frame
(and the last) is logged at INFO on the ``optimizers`` logger (``logging.getLogger("optimizers")``)::

    [psopf] frame 11/90: E = 0.4213, joint error 3.12 deg, 0.41 s
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hand_fit_env.checks import REAL_KINDS, integer
from optimizers.actions import ActionChain
from optimizers.protocol import Optimizer, OptimizerError, SearchSpace
from optimizers.results import TrackResult

logger = logging.getLogger(__name__)

#: ``progress(frames_done, frames)``, called after each frame
Progress = Callable[[int, int], None]

#: log a frame's line every this many frames (and the last frame)
LOG_EVERY = 10
#: a first frame without a known pose (a recording: the environment starts at the rest pose at the depth
#: centroid) gets a coarse search of one frame's budget, then this many rounds of the method's own search
FIRST_FRAME_ROUNDS = 2
#: the coarse search, in two stages: the palm's place (offsets from the depth centroid, mm), then its
#: rotation about the camera's axis and the other two, and the fingers' flexion (deg)
COARSE_SHIFT_MM = (-30.0, -20.0, -10.0, 0.0, 10.0, 20.0, 30.0)
COARSE_DEPTH_MM = (0.0, 20.0)
COARSE_ROLL_DEG = tuple(float(v) for v in range(-90, 91, 15))
COARSE_TILT_DEG = (-30.0, 0.0, 30.0)
COARSE_FLEXION_DEG = (0.0, 40.0)


def track(
    env: Any,
    optimizer: Optimizer,
    evaluations_per_frame: int = 1800,
    progress: Progress | None = None,
    seed: int | None = None,
    max_frames: int | None = None,
) -> TrackResult:
    """Track a whole sequence of ``env`` (a ``HandFit-v0`` env, wrapped or not) with ``optimizer``.

    The loop ends after the last frame, after ``max_frames``, or when ``env.step`` reports
    ``terminated`` or ``truncated`` (so a ``TimeLimit``, e.g. ``gym.make("HandFit-v0",
    max_episode_steps=8)``, ends it as it ends any Gymnasium episode).

    Each frame gets exactly ``evaluations_per_frame`` matching-error evaluations at
    most: the loop stops asking when the budget is spent or ``frame_done()`` says so. The one
    exception is a first frame whose pose nothing tells (``info["initial_pose_source"] == "centroid"``:
    a recording without ground truth, where the environment starts at the rest pose at the depth
    centroid): :func:`coarse_initial_pose` first scores a grid of rotations, depths and finger
    flexions (at most one frame's budget) and the method starts from the best, then searches that
    frame :data:`FIRST_FRAME_ROUNDS` times over (``evaluations[0]`` says what it spent; every
    method gets the same). An
    ``ask()`` may return fewer hypotheses than are left; one that returns more raises
    :class:`OptimizerError` and nothing of it is scored (batches are never silently
    truncated). The environment is reset with ``seed`` and the optimizer gets
    ``np.random.default_rng(seed)``; the run is deterministic for a seed.

    Hypotheses are scored as ``env.step`` would commit them: the search space is the hand model's
    pose box (the unwrapped env's ``action_space``, mm and degrees, whatever wraps it); each hypothesis
    is turned into the outermost action by undoing the action wrappers that change the action space
    (``RescaleAction``; ``ClipAction`` and wrappers that keep the space pass it as it is; any other is a
    ``ValueError`` before the first frame), then every ``gymnasium.ActionWrapper`` transforms it before
    the unwrapped environment scores it, as it transforms the committed action. The estimate is
    committed through ``env.step``, so every wrapper (``TimeLimit`` included) sees it.
    ``TrackResult.estimates`` are the optimizer's poses in the model's units.

    Args:
        evaluations_per_frame: the budget of each frame, an integer >= 1.
        progress: ``None``, or a callable called as ``progress(frames_done, frames)`` after each
            frame (progress bars, bench workers). Per-frame lines go to the ``optimizers`` logger
            at INFO, one per 10 frames (``logging.basicConfig(level=logging.INFO)`` shows them).
        seed: an integer >= 0, or ``None`` (fresh randomness).
        max_frames: stop after this many frames (default: the whole sequence, or the env's
            ``max_episode_steps`` where its spec has one).

    Returns:
        A :class:`~optimizers.results.TrackResult` of ``T`` frames: estimates ``(T, D)`` (mm, degrees),
        ``matching_error`` ``(T,)``, ``joint_angle_error_deg`` ``(T,)`` (``None`` without ground truth),
        ``evaluations`` ``(T,)``, ``wall_time_s`` ``(T,)`` (seconds), and where the sequence has keypoints
        ``keypoint_errors_mm`` ``(T, K)`` with ``keypoint_names``.
    """
    budget, max_frames = _checked_arguments(optimizer, evaluations_per_frame, progress, seed, max_frames)
    space, actions = _search_space(env), ActionChain(env)
    score = actions.score
    _, info = env.reset(seed=seed)
    frames = _frame_count(env, max_frames)
    started = time.perf_counter()
    initial, spent_before = np.asarray(info["initial_pose"], np.float64), 0
    if info.get("initial_pose_source") == "centroid":  # a recording: search the first frame more widely
        initial, spent_before = coarse_initial_pose(score, space, initial, budget)
    optimizer.start(space, initial, budget, np.random.default_rng(seed))
    record = _Frames()
    for t in range(frames):
        if t > 0:
            started = time.perf_counter()
        pose, spent = _search_frame(optimizer, score, space, budget)
        if spent_before:  # the first frame's further rounds; the best estimate of them is committed
            pose, more = _more_rounds(optimizer, score, space, budget, pose)
            spent += more
        spent, spent_before = spent + spent_before, 0
        _, _, terminated, truncated, step_info = env.step(actions.to_actions(pose[None, :])[0])
        record.add(pose, step_info, spent, time.perf_counter() - started)
        if progress is not None:
            progress(t + 1, frames)
        if t % LOG_EVERY == 0 or t == frames - 1 or terminated or truncated:
            _log_frame(optimizer.name, t + 1, frames, record)
        if terminated or truncated:
            break
    return record.result(optimizer, env, seed, budget, space)


def _grid(pose: np.ndarray, axes: list[tuple[list[int], tuple[float, ...], bool]]) -> np.ndarray:
    """Every combination of the values on ``axes`` (DOF indices, values, added to ``pose`` or set), from ``pose``."""
    grid = [pose.copy()]
    for indices, values, add in axes:
        grid = [np.where(np.isin(np.arange(pose.shape[0]), indices), (p if add else 0.0) + v, p)
                for p in grid for v in values]
    return np.asarray(grid)


def _more_rounds(optimizer: Optimizer, score: Callable[[np.ndarray], np.ndarray], space: SearchSpace, budget: int,
                 pose: np.ndarray) -> tuple[np.ndarray, int]:
    """:data:`FIRST_FRAME_ROUNDS` - 1 more searches of the same frame; the round estimate that scores lowest
    (each estimate scored once more) and the evaluations spent."""
    estimates, spent = [pose], 0
    for _ in range(FIRST_FRAME_ROUNDS - 1):
        again, more = _search_frame(optimizer, score, space, budget)
        estimates.append(again)
        spent += more
    errors = np.asarray(score(np.stack(estimates)), dtype=np.float64)
    return estimates[int(np.argmin(errors))], spent + len(estimates)


def coarse_grids(space: SearchSpace, pose: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """The two stages' hypotheses around ``pose`` (the rest pose at the depth centroid), in bounds: ``(G1, D)``
    the palm moved by :data:`COARSE_SHIFT_MM` across and :data:`COARSE_DEPTH_MM` deeper; ``(G2, D)`` (from
    ``pose``: the caller moves it to the first stage's best) every :data:`COARSE_ROLL_DEG` x :data:`COARSE_TILT_DEG`
    x :data:`COARSE_TILT_DEG` rotation (``global_rz, rx, ry``) with all fingers at each :data:`COARSE_FLEXION_DEG`.
    ``None`` where the space lacks those DOF names."""
    names = space.dof_names
    needed = ("global_tx", "global_ty", "global_tz", "global_rx", "global_ry", "global_rz")
    if not all(n in names for n in needed):
        return None
    tx, ty, tz, rx, ry, rz = (names.index(n) for n in needed)
    flexion = [i for i, n in enumerate(names) if n.endswith("_flex")]
    place = _grid(pose, [([tx], COARSE_SHIFT_MM, True), ([ty], COARSE_SHIFT_MM, True), ([tz], COARSE_DEPTH_MM, True)])
    turn = _grid(pose, [([rz], COARSE_ROLL_DEG, True), ([rx], COARSE_TILT_DEG, True), ([ry], COARSE_TILT_DEG, True),
                        (flexion, COARSE_FLEXION_DEG, False)])
    return np.clip(place, space.lower, space.upper), np.clip(turn, space.lower, space.upper)


def coarse_initial_pose(score: Callable[[np.ndarray], np.ndarray], space: SearchSpace, pose: np.ndarray,
                        budget: int) -> tuple[np.ndarray, int]:
    """The best pose of the two stages of :func:`coarse_grids` (the second from the first's best; each evenly
    subsampled where larger, so that each stage scores at most ``budget // 2`` poses, the best so far
    included), scored by ``score``; returns it and the evaluations spent (at most ``budget``)."""
    grids = coarse_grids(space, pose)
    if grids is None or budget < 4:
        return pose.copy(), 0
    best, spent = pose.copy(), 0
    for stage, grid in enumerate(grids):
        if stage == 1:  # the rotations and flexion about the best place
            grid = grid + (best - pose)
            grid = np.clip(grid, space.lower, space.upper)
        if grid.shape[0] > budget // 2 - 1:  # with the best so far, each stage scores at most budget // 2
            grid = grid[np.linspace(0, grid.shape[0] - 1, budget // 2 - 1).round().astype(np.int64)]
        candidates = np.vstack([best[None], grid])
        errors = np.asarray(score(candidates), dtype=np.float64)
        best, spent = candidates[int(np.argmin(errors))].copy(), spent + candidates.shape[0]
    return best, spent


# ------------------------------------------------------------------------------------ argument checks
def check_budget(make: Callable[[], Optimizer], space: SearchSpace, budget: int,
                 initial: np.ndarray | None = None) -> None:
    """``ValueError`` unless a fresh optimizer from ``make()`` can search one frame of ``budget`` evaluations:
    it is started at ``initial`` (default: the middle of ``space``) and asked once (an error in ``start``
    or ``ask``, or more hypotheses than the budget, is the message). Checks before any rendering."""
    optimizer = make()
    pose = (space.lower + space.upper) / 2.0 if initial is None else np.asarray(initial, dtype=np.float64)
    try:
        optimizer.start(space, pose, budget, np.random.default_rng(0))
        optimizer.begin_frame()
        asked = np.asarray(optimizer.ask())
    except (ValueError, TypeError) as exc:
        raise ValueError(f"{optimizer.name} cannot run at {budget} evaluations per frame: {exc}") from exc
    if asked.ndim != 2 or asked.shape[0] > budget:
        raise ValueError(f"{optimizer.name} asks for {asked.shape[0] if asked.ndim else asked.size} hypotheses at "
                         f"once, more than the budget of {budget} evaluations per frame")


def _checked_arguments(optimizer: object, evaluations_per_frame: object, progress: object, seed: object,
                       max_frames: object) -> tuple[int, int | None]:
    """``(budget, max_frames)`` as ints, or the ``ValueError`` / ``TypeError`` naming the bad argument."""
    budget = integer("evaluations_per_frame", evaluations_per_frame, 1, whole_floats=True)
    frames = integer("max_frames", max_frames, 1, allow_none=True, whole_floats=True)
    if not isinstance(optimizer, Optimizer):
        hint = f" (e.g. optimizers.make({optimizer!r}))" if isinstance(optimizer, str) else ""
        raise TypeError(f"optimizer must be an optimizers.Optimizer{hint}, got {type(optimizer).__name__}")
    integer("seed", seed, 0, allow_none=True)
    if progress is not None and not callable(progress):
        raise TypeError(
            f"progress must be None or a callable progress(frames_done, frames), got {progress!r}; per-frame "
            "lines go to the 'optimizers' logger at INFO (e.g. logging.basicConfig(level=logging.INFO))"
        )
    return budget, frames


def _search_space(env: Any) -> SearchSpace:
    """The hand model's pose box (the unwrapped env's ``action_space``, mm and degrees) with its DOF names
    and finger DOF."""
    model, box = env.unwrapped.model, env.unwrapped.action_space
    return SearchSpace(box.low, box.high, tuple(model.dof_names), model.finger_dofs)


def _frame_count(env: Any, max_frames: int | None) -> int:
    """Frames to track: the sequence's, at most ``max_frames`` and the env spec's ``max_episode_steps``."""
    frames = env.unwrapped.num_frames
    if max_frames is not None:
        frames = min(max_frames, frames)
    limit = getattr(getattr(env, "spec", None), "max_episode_steps", None)  # a TimeLimit ends the episode there
    if limit is not None:
        frames = min(frames, int(limit))
    return frames


# ------------------------------------------------------------------------------------- one frame's search
def _search_frame(optimizer: Optimizer, score: Callable[[np.ndarray], np.ndarray], space: SearchSpace,
                  budget: int) -> tuple[np.ndarray, int]:
    """One frame's ask/tell search within ``budget``: the checked estimate ``(D,)`` and the evaluations spent."""
    optimizer.begin_frame()
    spent = 0
    while spent < budget and not optimizer.frame_done():
        poses = _check_asked(optimizer.ask(), optimizer, space, budget - spent)
        optimizer.tell(np.asarray(score(poses), dtype=np.float64).reshape(poses.shape[0]))
        spent += poses.shape[0]
    return _check_estimate(optimizer.estimate(), optimizer, space), spent


def _who(optimizer: Optimizer) -> str:
    return f"optimizer {optimizer.name!r} ({type(optimizer).__name__})"


def _check_asked(poses: object, optimizer: Optimizer, space: SearchSpace, left: int) -> np.ndarray:
    """``ask()``'s ``(k, D)`` poses as float64, ``1 <= k <= left``, finite and in bounds; else OptimizerError."""
    arr = np.asarray(poses)
    dim = space.dim
    if arr.ndim != 2 or arr.shape[1] != dim or arr.shape[0] == 0:
        raise OptimizerError(f"{_who(optimizer)}: ask() must return a non-empty (k, {dim}) array, got shape "
                             f"{arr.shape}")
    if arr.dtype.kind not in REAL_KINDS:
        raise OptimizerError(f"{_who(optimizer)}: ask() returned dtype {arr.dtype}; expected real numbers")
    arr = arr.astype(np.float64, copy=False)
    if not np.isfinite(arr).all():
        raise OptimizerError(f"{_who(optimizer)}: ask() returned NaN or infinite poses")
    if (arr < space.lower).any() or (arr > space.upper).any():
        raise OptimizerError(f"{_who(optimizer)}: ask() returned poses outside [lower, upper]; keep hypotheses "
                             "in bounds")
    if arr.shape[0] > left:
        raise OptimizerError(
            f"{_who(optimizer)}: ask() returned {arr.shape[0]} hypotheses but only {left} evaluations are left in "
            "this frame's budget; nothing was scored. Ask for at most what is left (start() receives the budget)"
        )
    return arr


def _check_estimate(pose: object, optimizer: Optimizer, space: SearchSpace) -> np.ndarray:
    """``estimate()``'s pose as a finite float64 ``(D,)`` in bounds; else OptimizerError."""
    arr = np.asarray(pose, dtype=np.float64) if np.asarray(pose).dtype != object else None
    if arr is None or arr.shape != space.lower.shape or not np.all(np.isfinite(arr)):
        raise OptimizerError(f"{_who(optimizer)}: estimate() must return a finite ({space.dim},) pose, got "
                             f"{pose!r}")
    if np.any(arr < space.lower) or np.any(arr > space.upper):
        raise OptimizerError(f"{_who(optimizer)}: estimate() returned a pose outside [lower, upper]")
    return arr


# ------------------------------------------------------------------------------------ what is recorded
@dataclass
class _Frames:
    """Per frame so far: committed poses, the env's errors, evaluations spent, seconds."""

    estimates: list[np.ndarray] = field(default_factory=list)
    matching_error: list[float] = field(default_factory=list)
    joint_angle_error_deg: list[float] = field(default_factory=list)
    evaluations: list[int] = field(default_factory=list)
    wall_time_s: list[float] = field(default_factory=list)
    keypoint_errors_mm: list[np.ndarray] = field(default_factory=list)

    def add(self, pose: np.ndarray, step_info: dict[str, Any], spent: int, seconds: float) -> None:
        """One committed frame: its pose ``(D,)``, ``env.step``'s info, evaluations spent and wall time (s)."""
        self.wall_time_s.append(seconds)
        self.estimates.append(pose)
        self.matching_error.append(step_info["matching_error"])
        self.joint_angle_error_deg.append(step_info.get("joint_angle_error_deg", np.nan))
        self.evaluations.append(spent)
        if "keypoint_errors_mm" in step_info:
            self.keypoint_errors_mm.append(np.asarray(step_info["keypoint_errors_mm"], dtype=np.float64))

    def result(self, optimizer: Optimizer, env: Any, seed: int | None, budget: int,
               space: SearchSpace) -> TrackResult:
        """The :class:`TrackResult` of the frames recorded on ``env`` (joint and keypoint errors ``None``
        where no frame had them)."""
        joint = np.asarray(self.joint_angle_error_deg, dtype=np.float64)
        keypoints = len(self.keypoint_errors_mm) == len(self.estimates) > 0
        return TrackResult(
            method=optimizer.name,
            sequence=env.unwrapped.sequence.name,
            seed=seed,
            evaluations_per_frame=budget,
            dof_names=list(space.dof_names),
            estimates=np.asarray(self.estimates),
            matching_error=np.asarray(self.matching_error, dtype=np.float64),
            joint_angle_error_deg=None if np.all(np.isnan(joint)) else joint,
            evaluations=np.asarray(self.evaluations, dtype=np.int64),
            wall_time_s=np.asarray(self.wall_time_s, dtype=np.float64),
            params=optimizer.params(),
            keypoint_errors_mm=np.stack(self.keypoint_errors_mm) if keypoints else None,
            keypoint_names=list(getattr(env.unwrapped, "keypoint_names", ())) if keypoints else [],
        )


def _log_frame(method: str, done: int, frames: int, record: _Frames) -> None:
    """``[method] frame done/frames: E = ..., joint error ... deg, ... s`` at INFO (the last frame recorded)."""
    if not logger.isEnabledFor(logging.INFO):
        return
    joint_error = record.joint_angle_error_deg[-1]
    joint = "" if np.isnan(joint_error) else f", joint error {joint_error:.2f} deg"
    logger.info("[%s] frame %d/%d: E = %.4f%s, %.2f s", method, done, frames, record.matching_error[-1], joint,
                record.wall_time_s[-1])
