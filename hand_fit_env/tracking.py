"""Tracking a ``HandFit-v0`` environment: :func:`track`, the adapter :class:`GymTracking` and the first frame's
coarse search.

:func:`optimizers.tracking.track` is the loop (budgets, protocol checks, the first frame's rounds); it sees the
environment only through :class:`optimizers.tracking.TrackedEnv`. :class:`GymTracking` is that protocol for a
Gymnasium hand environment, wrapped or not: the pose box of the hand model, ``env.reset`` / ``env.step``, the
action wrappers undone (:class:`~hand_fit_env.actions.ActionChain`), and the coarse first-frame search keyed on
the hand's DOF names. :func:`track` runs the loop on it and returns a :class:`~hand_fit_env.results.TrackResult`.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any

import numpy as np

from hand_fit_env.actions import ActionChain
from hand_fit_env.results import TrackResult
from optimizers.protocol import Optimizer, SearchSpace
from optimizers.tracking import FIRST_FRAME_ROUNDS, LossTest, Progress, TrackInterrupted, TrackRecord, check_arguments
from optimizers.tracking import track as track_frames

logger = logging.getLogger(__name__)

#: :func:`track`'s ``start``: the default, or the pose fitted to frame 0's annotated keypoints
STARTS = ("auto", "keypoints")

#: the coarse search, in two stages: the palm's place (offsets from the depth centroid, mm), then its
#: rotation about the camera's axis and the other two, and the fingers' flexion (deg)
COARSE_SHIFT_MM = (-30.0, -20.0, -10.0, 0.0, 10.0, 20.0, 30.0)
COARSE_DEPTH_MM = (0.0, 20.0)
COARSE_ROLL_DEG = tuple(float(v) for v in range(-90, 91, 15))
COARSE_TILT_DEG = (-30.0, 0.0, 30.0)
COARSE_FLEXION_DEG = (0.0, 40.0)

__all__ = ["FIRST_FRAME_ROUNDS", "GymTracking", "coarse_grids", "coarse_initial_pose", "track"]


def track(
    env: Any,
    optimizer: Optimizer,
    evaluations_per_frame: int = 1800,
    progress: Progress | None = None,
    seed: int | None = None,
    max_frames: int | None = None,
    reinitialise: bool | str | LossTest = "auto",
    start: str = "auto",
) -> TrackResult:
    """Track a whole sequence of ``env`` (a ``HandFit-v0`` env, wrapped or not) with ``optimizer``.

    The loop (:func:`optimizers.tracking.track`) ends after the last frame, after ``max_frames``, or when
    ``env.step`` reports ``terminated`` or ``truncated`` (so a ``TimeLimit``, e.g. ``gym.make("HandFit-v0",
    max_episode_steps=8)``, ends it as it ends any Gymnasium episode).

    Each frame gets exactly ``evaluations_per_frame`` matching-error evaluations at most. The one exception is a
    first frame whose pose nothing tells (``info["initial_pose_source"] == "centroid"``: a recording without
    ground truth, where the environment starts at the rest pose at the depth centroid): :func:`coarse_initial_pose`
    first scores a grid of rotations, depths and finger flexions (at most one frame's budget) and the method starts
    from the best, then searches that frame :data:`FIRST_FRAME_ROUNDS` times over (``evaluations[0]`` says what it
    spent; every method gets the same). The environment is reset with ``seed`` and the optimizer gets
    ``np.random.default_rng(seed)``; the run is deterministic for a seed.

    Hypotheses are scored as ``env.step`` would commit them: the search space is the hand model's pose box (the
    unwrapped env's ``action_space``, mm and degrees, whatever wraps it); each hypothesis is turned into the
    outermost action by undoing the action wrappers that change the action space (``RescaleAction``;
    ``ClipAction`` and wrappers that keep the space pass it as it is; any other is a ``ValueError`` before the
    first frame), then every ``gymnasium.ActionWrapper`` transforms it before the unwrapped environment scores
    it, as it transforms the committed action. The estimate is committed through ``env.step``, so every wrapper
    (``TimeLimit`` included) sees it. ``TrackResult.estimates`` are the optimizer's poses in the model's units.

    Args:
        evaluations_per_frame: the budget of each frame, an integer >= 1.
        progress: ``None``, or a callable called as ``progress(frames_done, frames)`` after each frame (progress
            bars, bench workers). Per-frame lines go to the ``optimizers`` logger at INFO, one per 10 frames
            (``logging.basicConfig(level=logging.INFO)`` shows them).
        seed: an integer >= 0, or ``None`` (fresh randomness).
        max_frames: stop after this many frames (default: the whole sequence, or the env's
            ``max_episode_steps`` where its spec has one).
        reinitialise: re-initialise a lost track (:class:`~optimizers.tracking.LossTest`: a frame whose first
            batch's best ``E`` is far above its recent median is observed again without the cut at the last
            estimate's wrist and searched from the observed blob with the rest of its budget, half of that on
            the coarse searches of :meth:`GymTracking.relocate`).
            ``"auto"`` (the default): on where the frames may show more than the tracker's own hand alone (the
            forearm cut is on: recordings and sequences drawn with a scene; sequences with jumps), off for the
            suite's hand-alone sequences, whose results are those of earlier versions; ``True``, ``False``, or a
            ``LossTest`` with other thresholds.
        start: where the first frame starts: ``"auto"`` (the default: the ground truth where known, else the
            coarse search from the depth centroid) or ``"keypoints"``: the pose fitted to frame 0's annotated
            keypoints (``env.reset(options={"initial_pose_from": "keypoints"})``; a dataset's first annotation,
            as the field's trackers start), searched as a known start.

    Returns:
        A :class:`~hand_fit_env.results.TrackResult` of ``T`` frames: estimates ``(T, D)`` (mm, degrees),
        ``matching_error`` ``(T,)``, ``joint_angle_error_deg`` ``(T,)`` (``None`` without ground truth),
        ``evaluations`` ``(T,)``, ``wall_time_s`` ``(T,)`` (seconds), and where the sequence has keypoints
        ``keypoint_errors_mm`` ``(T, K)`` with ``keypoint_names``; ``relocated_frames`` lists the re-initialised
        frames (``None`` where re-initialisation was off).

    Raises:
        optimizers.tracking.TrackInterrupted: a Ctrl-C after at least one frame; its ``result`` is the
            :class:`~hand_fit_env.results.TrackResult` of the frames committed before it.
    """
    check_arguments(optimizer, evaluations_per_frame, progress, seed, max_frames)  # before the env is read
    check_start(start)
    adapter = GymTracking(env, {"initial_pose_from": "keypoints"} if start == "keypoints" else None)
    loss_test = _loss_test(reinitialise, env)
    try:
        record = track_frames(adapter, optimizer, evaluations_per_frame, progress, seed, max_frames, loss_test)
    except TrackInterrupted as exc:  # the frames so far as a result too: the caller may keep them
        exc.result = result_of(exc.record, env, loss_test is not None)
        raise
    return result_of(record, env, loss_test is not None)


def check_start(start: object) -> None:
    """``ValueError`` unless ``start`` is one of :data:`STARTS` (:func:`track`'s ``start``)."""
    if start not in STARTS:
        raise ValueError(f"start must be {' or '.join(repr(s) for s in STARTS)}, got {start!r}")


def _loss_test(reinitialise: bool | str | LossTest, env: Any) -> LossTest | None:
    """The :class:`~optimizers.tracking.LossTest` in force: ``"auto"`` -> the default one where the frames may
    show more than a hand alone drawn by the tracker's model (``env``'s forearm cut is on, its model carries the
    forearm, or the sequence has jumps), else ``None``; ``True`` / ``False`` / a ``LossTest`` as given."""
    if isinstance(reinitialise, LossTest):
        return reinitialise
    if reinitialise == "auto":
        base = env.unwrapped  # another env than HandFit-v0 (a user's double) may have neither
        config = getattr(base, "config", None)
        cut = getattr(config, "forearm_cut_mm", None)
        forearm = bool(getattr(getattr(config, "settings", None), "model_forearm", False))
        on = cut is not None or forearm or bool(getattr(getattr(base, "sequence", None), "jumps", ()))
        return LossTest() if on else None
    if isinstance(reinitialise, bool):
        return LossTest() if reinitialise else None
    raise ValueError(f"reinitialise must be 'auto', True, False or an optimizers.tracking.LossTest, got "
                     f"{reinitialise!r}")


class GymTracking:
    """:class:`optimizers.tracking.TrackedEnv` for a ``HandFit-v0`` environment ``env``, wrapped or not, reset
    with ``reset_options`` (``env.reset``'s ``options``).

    Raises ``ValueError`` (from :class:`~hand_fit_env.actions.ActionChain`) for an action wrapper whose change of
    action space cannot be undone.
    """

    def __init__(self, env: Any, reset_options: dict[str, Any] | None = None) -> None:
        self.env = env
        self._reset_options = reset_options
        model, box = env.unwrapped.model, env.unwrapped.action_space
        self._space = SearchSpace(box.low, box.high, tuple(model.dof_names), model.finger_dofs)
        self._actions = ActionChain(env)
        self.score: Callable[[np.ndarray], np.ndarray] = self._actions.score

    def search_space(self) -> SearchSpace:
        """The hand model's pose box (the unwrapped env's ``action_space``, mm and degrees)."""
        return self._space

    def reset(self, seed: int | None) -> tuple[np.ndarray, bool]:
        """``env.reset(seed=seed)``: its ``initial_pose``, known unless it is the depth centroid's guess."""
        _, info = self.env.reset(seed=seed, options=self._reset_options)
        if "keypoint_fit_residual_mm" in info:
            logger.info(f"frame 0 starts from the pose fitted to its keypoints: mean residual "
                        f"{info['keypoint_fit_residual_mm']:.2f} mm")
        return np.asarray(info["initial_pose"], np.float64), info.get("initial_pose_source") != "centroid"

    def frames(self) -> int:
        """The sequence's frames, at most the env spec's ``max_episode_steps``."""
        frames = self.env.unwrapped.num_frames
        limit = getattr(getattr(self.env, "spec", None), "max_episode_steps", None)
        return frames if limit is None else min(frames, int(limit))

    def initial_search(self, pose: np.ndarray, budget: int) -> tuple[np.ndarray, int]:
        """:func:`coarse_initial_pose` around ``pose``."""
        return coarse_initial_pose(self.score, self._space, pose, budget)

    def commit(self, pose: np.ndarray) -> tuple[float, dict[str, Any], bool]:
        """``env.step`` of ``pose`` as the outermost action: its ``matching_error``, its info, episode over."""
        _, _, terminated, truncated, info = self.env.step(self._actions.to_actions(pose[None, :])[0])
        return float(info["matching_error"]), info, bool(terminated or truncated)

    def relocate(self, budget: int) -> tuple[np.ndarray, int] | None:
        """The track is lost: ``env.unwrapped.relocate()`` (the frame observed again without the cut at the last
        estimate's wrist; the rest pose at its centroid), then :func:`coarse_initial_pose` twice with half the
        budget each: from that guess, and from the last estimate moved to the centroid with its fingers kept (a
        jump seldom changes the grip). The starts, ``(3, D)``: the two bests and the first with the last
        estimate's fingers (the loop refines each a little and goes on from the best: the coarse ``E``
        alone often prefers a wrong grip). The last estimate is the previous frame's, the last one not lost
        (the loss test watches a frame's first batch). ``None`` where no hand pixel is observed."""
        last = np.asarray(self.env.unwrapped.previous_estimate, np.float64)
        guess = self.env.unwrapped.relocate()
        if guess is None:
            return None
        names = self._space.dof_names
        place = [i for i, name in enumerate(names) if name in ("global_tx", "global_ty", "global_tz")]
        fingers = [i for i, name in enumerate(names) if not name.startswith("global_")]
        moved = last.copy()
        moved[place] = guess[place]
        rest_best, spent = coarse_initial_pose(self.score, self._space, guess, budget // 2)
        last_best, more = coarse_initial_pose(self.score, self._space, moved, budget // 2, keep_fingers=True)
        with_fingers = rest_best.copy()
        with_fingers[fingers] = last[fingers]
        return np.stack([rest_best, last_best, with_fingers]), spent + more

    def frame_note(self, info: dict[str, Any]) -> str:
        """``", joint error 3.12 deg"`` where the frame has ground truth, else ``""``."""
        error = info.get("joint_angle_error_deg")
        return "" if error is None or np.isnan(error) else f", joint error {error:.2f} deg"


def result_of(record: TrackRecord, env: Any, relocating: bool = False) -> TrackResult:
    """The :class:`TrackResult` of the loop's ``record`` on ``env`` (joint and keypoint errors ``None`` where no
    frame had them; the relocated frames where ``relocating``, else ``None``)."""
    joint = np.asarray([info.get("joint_angle_error_deg", np.nan) for info in record.infos], dtype=np.float64)
    keypoints = [np.asarray(info["keypoint_errors_mm"], np.float64) for info in record.infos
                 if "keypoint_errors_mm" in info]
    has_keypoints = len(keypoints) == len(record.infos) > 0
    return TrackResult(
        method=record.method,
        sequence=env.unwrapped.sequence.name,
        seed=record.seed,
        evaluations_per_frame=record.budget,
        dof_names=list(record.space.dof_names),
        estimates=record.estimates,
        matching_error=record.values,
        joint_angle_error_deg=None if np.all(np.isnan(joint)) else joint,
        evaluations=record.evaluations,
        wall_time_s=record.wall_time_s,
        params=record.params,
        keypoint_errors_mm=np.stack(keypoints) if has_keypoints else None,
        keypoint_names=list(getattr(env.unwrapped, "keypoint_names", ())) if has_keypoints else [],
        relocated_frames=np.asarray(record.relocated, dtype=np.int64) if relocating else None,
        subset_keypoints=list(getattr(env.unwrapped.sequence, "evaluation_keypoints", ())) if has_keypoints else [],
        anytime=record.anytime if record.anytime.size else None,
    )


# ---------------------------------------------------------------------------------- the first frame's search
def _grid(pose: np.ndarray, axes: list[tuple[list[int], tuple[float, ...], bool]]) -> np.ndarray:
    """Every combination of the values on ``axes`` (DOF indices, values, added to ``pose`` or set), from ``pose``."""
    grid = [pose.copy()]
    for indices, values, add in axes:
        grid = [np.where(np.isin(np.arange(pose.shape[0]), indices), (p if add else 0.0) + v, p)
                for p in grid for v in values]
    return np.asarray(grid)


def coarse_grids(space: SearchSpace, pose: np.ndarray,
                 keep_fingers: bool = False) -> tuple[np.ndarray, np.ndarray] | None:
    """The two stages' hypotheses around ``pose`` (the rest pose at the depth centroid), in bounds: ``(G1, D)``
    the palm moved by :data:`COARSE_SHIFT_MM` across and :data:`COARSE_DEPTH_MM` deeper; ``(G2, D)`` (from
    ``pose``: the caller moves it to the first stage's best) every :data:`COARSE_ROLL_DEG` x :data:`COARSE_TILT_DEG`
    x :data:`COARSE_TILT_DEG` rotation (``global_rz, rx, ry``) with all fingers at each :data:`COARSE_FLEXION_DEG`
    (with ``keep_fingers``, the fingers as ``pose`` has them). ``None`` where the space lacks those DOF names."""
    names = space.dof_names
    needed = ("global_tx", "global_ty", "global_tz", "global_rx", "global_ry", "global_rz")
    if not all(n in names for n in needed):
        return None
    tx, ty, tz, rx, ry, rz = (names.index(n) for n in needed)
    flexion = [i for i, n in enumerate(names) if n.endswith("_flex")]
    place = _grid(pose, [([tx], COARSE_SHIFT_MM, True), ([ty], COARSE_SHIFT_MM, True), ([tz], COARSE_DEPTH_MM, True)])
    turn = _grid(pose, [([rz], COARSE_ROLL_DEG, True), ([rx], COARSE_TILT_DEG, True), ([ry], COARSE_TILT_DEG, True),
                        (flexion, (0.0,) if keep_fingers else COARSE_FLEXION_DEG, keep_fingers)])
    return np.clip(place, space.lower, space.upper), np.clip(turn, space.lower, space.upper)


def coarse_initial_pose(score: Callable[[np.ndarray], np.ndarray], space: SearchSpace, pose: np.ndarray,
                        budget: int, keep_fingers: bool = False) -> tuple[np.ndarray, int]:
    """The best pose of the two stages of :func:`coarse_grids` (the second from the first's best; each evenly
    subsampled where larger, so that each stage scores at most ``budget // 2`` poses, the best so far
    included), scored by ``score``; returns it and the evaluations spent (at most ``budget``)."""
    grids = coarse_grids(space, pose, keep_fingers)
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
