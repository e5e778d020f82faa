"""The tracking loop: :func:`track` runs an :class:`~optimizers.protocol.Optimizer` over a sequence of frames.

The loop knows nothing of hands, images or Gymnasium: it sees the environment only through
:class:`TrackedEnv`, the few calls it needs (its search space, a reset, a batch score, a commit). The hand
environment's adapter is :class:`hand_fit_env.tracking.GymTracking` (``hand_fit_env.track`` wraps an env in it);
the tests' toy problem implements the protocol directly.

Per frame the loop drives ``begin_frame`` / ``ask`` / ``tell`` within the frame's budget, checks what the
optimizer returns (:class:`OptimizerError` for a broken protocol), commits the estimate and records the frame.
Every 10th frame (and the last) is logged at INFO on the ``optimizers`` logger::

    [psopf] frame 11/90: E = 0.4213, joint error 3.12 deg, 0.41 s
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

from optimizers.checks import REAL_KINDS, integer, number
from optimizers.protocol import Optimizer, OptimizerError, SearchSpace

logger = logging.getLogger(__name__)

#: ``progress(frames_done, frames)``, called after each frame
Progress = Callable[[int, int], None]
#: ``score(poses (k, D)) -> (k,)`` objective values
Score = Callable[[np.ndarray], np.ndarray]

#: log a frame's line every this many frames (and the last frame)
LOG_EVERY = 10
#: a first frame whose pose nothing tells gets the environment's wide search (:meth:`TrackedEnv.initial_search`,
#: at most one frame's budget), then this many rounds of the method's own search
FIRST_FRAME_ROUNDS = 2


@runtime_checkable
class TrackedEnv(Protocol):
    """What :func:`track` needs of an environment: the whole of it (``hand_fit_env.tracking.GymTracking`` is the
    hand environment's; a test double implements it in a few lines)."""

    def search_space(self) -> SearchSpace:
        """The box the optimizer searches (bounds, DOF names, finger DOF)."""

    def reset(self, seed: int | None) -> tuple[np.ndarray, bool]:
        """Start the sequence: the initial pose ``(D,)`` and whether it is known (``False``: a guess, so the first
        frame gets :meth:`initial_search` and :data:`FIRST_FRAME_ROUNDS` rounds)."""

    def frames(self) -> int:
        """How many frames the sequence has (after :meth:`reset`; an episode limit included)."""

    def score(self, poses: np.ndarray) -> np.ndarray:
        """``(k, D)`` poses -> ``(k,)`` objective values of the current frame, as :meth:`commit` would score them."""

    def initial_search(self, pose: np.ndarray, budget: int) -> tuple[np.ndarray, int]:
        """A wide search of the first frame from the guess ``pose`` with at most ``budget`` evaluations of
        :meth:`score`: the best pose and the evaluations spent (``(pose, 0)`` where there is none)."""

    def relocate(self, budget: int) -> tuple[np.ndarray, int] | None:
        """The track is lost: a wide search of the current frame from what is observed, with at most ``budget``
        evaluations: the poses to start the method from (``(K, D)``, or one ``(D,)``) and the evaluations
        spent; ``None`` where nothing is observed to search from (the hand is out of view)."""

    def commit(self, pose: np.ndarray) -> tuple[float, dict[str, Any], bool]:
        """Commit the frame's estimate and move to the next frame: its objective value, what the environment
        records of the frame (a JSON-friendly dict), and whether the episode is over."""

    def frame_note(self, info: dict[str, Any]) -> str:
        """What the log line adds for a committed frame (e.g. ``", joint error 3.12 deg"``; ``""``: nothing)."""


@dataclass(frozen=True)
class LossTest:
    """When :func:`track` takes the track for lost, and what it then spends (ours, not the paper's).

    The test watches each frame's first batch: the best value of the first hypotheses the method asks for,
    which lie about the previous estimate. Above ``factor`` times the median of that value over the last
    ``window`` frames not lost, more than ``margin`` above that median, and above ``floor``, after at least
    ``min_frames`` such frames, the track is lost:
    the rest of the frame's budget goes to re-initialising it. :meth:`TrackedEnv.relocate` searches the frame
    widely with ``share`` of what is left and proposes ``K`` starts; the method is started again at each
    (``start()``, as on a new sequence) and searches the frame with an equal part of half the rest, the start or
    estimate that scores lowest goes on, and the method started there searches the frame with the other half;
    the next frame is searched by the method started again at its estimate with the whole budget. A frame's
    evaluations never exceed its budget. Where ``relocate`` finds nothing to search from (the hand out of view),
    the frame is committed at the last estimate and the next frame is re-initialised at once. While the
    first-batch values stay above the line, a frame whose value is lower than the frame before is recovering
    and is tracked on; one that is not is lost again. After ``window`` frames in a row above the line, the
    recent values are forgotten (their level has changed, not the track) and relearnt.

    The ratio alone fires on normal frames where the recent values are low (clean scene frames, whose forearm
    strip is scored one-sided: medians of 0.8-0.9, fast frames' first batches 3.2-5.1, up to 4.2 above it);
    a lost track's first batch is far above (after a 100 mm jump or the hand's return into view: 38-43 above
    its median), so ``margin`` lies between (measured on tuning seeds 100-101, docs/scenes.md).
    """

    factor: float = 3.0
    window: int = 10
    floor: float = 1.5
    margin: float = 10.0
    min_frames: int = 3
    share: float = 0.5

    def __post_init__(self) -> None:
        number("factor", self.factor, 1.0, exclusive_minimum=True)
        integer("window", self.window)
        number("floor", self.floor, 0.0)
        number("margin", self.margin, 0.0)
        integer("min_frames", self.min_frames)
        number("share", self.share, 0.0, 1.0, exclusive_minimum=True, exclusive_maximum=True)

    def lost(self, history: list[float], value: float) -> bool:
        """Whether ``value`` (a frame's first-batch best) is above the line after ``history``, the values of the
        frames not lost."""
        recent = history[-self.window:]
        if len(recent) < self.min_frames or value <= self.floor:
            return False
        median = float(np.median(recent))
        return value > self.factor * median and value > median + self.margin


@dataclass
class TrackRecord:
    """What :func:`track` recorded over ``T`` committed frames of a ``D``-dimensional search.

    Attributes:
        method, seed, budget, space: the optimizer's name, the seed (or ``None``), evaluations per frame, the box.
        params: the optimizer's ``params()`` after the run.
        estimates: ``(T, D)`` float64 committed poses; values: ``(T,)`` float64 their objective values
            (:meth:`TrackedEnv.commit`).
        evaluations: ``(T,)`` int64 evaluations spent per frame; wall_time_s: ``(T,)`` float64 seconds per frame.
        infos: ``T`` dicts, what the environment recorded of each frame.
        relocated: the frames re-initialised after a lost track (:class:`LossTest`), in order.
        anytime: ``(M, 3)`` float64 rows ``(frame, evaluations, best)``: within each frame, the best value
            scored so far after that many of the frame's evaluations, at each evaluation where it improved
            (every scored hypothesis counts, a first frame's wider search included; empty where the env's
            ``score`` could not be watched).
    """

    method: str
    seed: int | None
    budget: int
    space: SearchSpace
    params: dict[str, Any]
    estimates: np.ndarray
    values: np.ndarray
    evaluations: np.ndarray
    wall_time_s: np.ndarray
    infos: list[dict[str, Any]]
    relocated: list[int] = field(default_factory=list)
    anytime: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))

    @property
    def num_frames(self) -> int:
        """``T``, the number of frames committed."""
        return int(self.values.shape[0])


class TrackInterrupted(KeyboardInterrupt):
    """A Ctrl-C (``KeyboardInterrupt``) during :func:`track` after at least one committed frame: ``record`` is
    the :class:`TrackRecord` of the frames committed before it, ``frames`` how many were to be tracked. A
    ``KeyboardInterrupt``, so code that stops on one stops on this too."""

    def __init__(self, record: Any, frames: int) -> None:
        super().__init__(f"interrupted after {record.num_frames} of {frames} frames")
        self.record = record
        self.frames = frames


@dataclass
class _Frames:
    """The frames committed so far (lists, made arrays by :meth:`record`)."""

    estimates: list[np.ndarray] = field(default_factory=list)
    values: list[float] = field(default_factory=list)
    evaluations: list[int] = field(default_factory=list)
    wall_time_s: list[float] = field(default_factory=list)
    infos: list[dict[str, Any]] = field(default_factory=list)
    relocated: list[int] = field(default_factory=list)
    anytime: Anytime | None = None

    def add(self, pose: np.ndarray, value: float, spent: int, seconds: float, info: dict[str, Any]) -> None:
        for items, item in ((self.estimates, pose), (self.values, float(value)), (self.evaluations, spent),
                            (self.wall_time_s, seconds), (self.infos, info)):
            items.append(item)

    def record(self, optimizer: Optimizer, seed: int | None, budget: int, space: SearchSpace) -> TrackRecord:
        return TrackRecord(optimizer.name, seed, budget, space, optimizer.params(),
                           np.asarray(self.estimates, dtype=np.float64).reshape(-1, space.dim),
                           np.asarray(self.values, dtype=np.float64), np.asarray(self.evaluations, dtype=np.int64),
                           np.asarray(self.wall_time_s, dtype=np.float64), self.infos, self.relocated,
                           np.zeros((0, 3)) if self.anytime is None else self.anytime.points(len(self.values)))


class Anytime:
    """Watches a ``score`` function: within each frame, the best value so far at each evaluation that improved
    it (:attr:`TrackRecord.anytime`). One running minimum per batch: negligible beside the scoring."""

    def __init__(self, score: Callable[[np.ndarray], np.ndarray]) -> None:
        self._score = score
        self._rows: list[np.ndarray] = []
        self._frame, self._spent, self._best = 0, 0, np.inf

    def __call__(self, poses: np.ndarray) -> np.ndarray:
        values = self._score(poses)
        flat = np.asarray(values, dtype=np.float64).reshape(-1)
        if flat.size and flat.min() < self._best:  # most batches improve nothing: one min() and done
            running = np.minimum.accumulate(flat)
            better = np.flatnonzero((running < self._best) & np.concatenate([[True], running[1:] < running[:-1]]))
            if better.size:
                self._rows.append(np.column_stack([np.full(better.size, self._frame), self._spent + better + 1,
                                                   running[better]]))
                self._best = float(running[-1])
        self._spent += flat.size
        return values

    @property
    def spent(self) -> int:
        """The evaluations scored in the current frame so far."""
        return self._spent

    def next_frame(self) -> None:
        """The frame was committed: the next evaluations belong to the next frame."""
        self._frame, self._spent, self._best = self._frame + 1, 0, np.inf

    def points(self, frames: int) -> np.ndarray:
        """``(M, 3)`` rows ``(frame, evaluations, best)`` of the first ``frames`` frames."""
        rows = np.concatenate(self._rows) if self._rows else np.zeros((0, 3))
        return rows[rows[:, 0] < frames]


def track(
    env: TrackedEnv,
    optimizer: Optimizer,
    evaluations_per_frame: int = 1800,
    progress: Progress | None = None,
    seed: int | None = None,
    max_frames: int | None = None,
    loss_test: LossTest | None = None,
) -> TrackRecord:
    """Track the frames of ``env`` (a :class:`TrackedEnv`) with ``optimizer``.

    The loop ends after the last frame, after ``max_frames``, or when :meth:`TrackedEnv.commit` says the episode
    is over. Each frame gets ``evaluations_per_frame`` evaluations at most: the loop stops asking when the budget
    is spent or ``frame_done()`` says so. The one exception is a first frame whose pose is a guess
    (:meth:`TrackedEnv.reset` says so): :meth:`TrackedEnv.initial_search` first spends at most one frame's budget
    and the method starts from its best, then searches that frame :data:`FIRST_FRAME_ROUNDS` times over and the
    round estimate that scores lowest is committed (``evaluations[0]`` says what it all spent; every method gets
    the same). An ``ask()`` may return fewer hypotheses than are left; one that returns more raises
    :class:`OptimizerError` and nothing of it is scored (batches are never silently truncated); a Ctrl-C after a
    committed frame raises :class:`TrackInterrupted` with the frames committed so far. The optimizer gets
    ``np.random.default_rng(seed)``; the run is deterministic for a seed where the environment is.

    Args:
        evaluations_per_frame: the budget of each frame, an integer >= 1.
        progress: ``None``, or a callable called as ``progress(frames_done, frames)`` after each frame.
        seed: an integer >= 0, or ``None`` (fresh randomness); also passed to :meth:`TrackedEnv.reset`.
        max_frames: stop after this many frames (default: :meth:`TrackedEnv.frames`).
        loss_test: ``None`` (the default: never re-initialise), or a :class:`LossTest`: a frame lost at its
            first batch is re-initialised from :meth:`TrackedEnv.relocate` with the rest of its budget
            (``TrackRecord.relocated`` lists those frames).
    """
    budget, max_frames = check_arguments(optimizer, evaluations_per_frame, progress, seed, max_frames)
    if loss_test is not None and not isinstance(loss_test, LossTest):
        raise TypeError(f"loss_test must be None or an optimizers.tracking.LossTest, got {loss_test!r}")
    space = env.search_space()
    initial, known = env.reset(seed)
    frames = env.frames() if max_frames is None else min(max_frames, env.frames())
    started = time.perf_counter()
    initial, spent_before = np.asarray(initial, np.float64), 0
    if not known:  # a guess: search the first frame more widely
        initial, spent_before = env.initial_search(initial, budget)
    rng = np.random.default_rng(seed)
    optimizer.start(space, initial, budget, rng)
    frames_done, watch = _Frames(), _Watch(loss_test)
    watched = _watch_score(env, frames_done)
    try:
        _track_frames(env, optimizer, space, budget, rng, watch, frames_done, frames, started, spent_before,
                      progress)
    except KeyboardInterrupt as exc:
        if not frames_done.estimates or isinstance(exc, TrackInterrupted):
            raise
        raise TrackInterrupted(frames_done.record(optimizer, seed, budget, space), frames) from None
    finally:
        watched()
    return frames_done.record(optimizer, seed, budget, space)  # params() after the run, as start() may size it


def _watch_score(env: TrackedEnv, frames_done: _Frames) -> Callable[[], None]:
    """``env.score`` replaced by an :class:`Anytime` watching it (the env's own searches call it too) for the
    loop; returns what puts the env's own back. An env whose ``score`` cannot be replaced is not watched."""
    original = env.__dict__.get("score") if hasattr(env, "__dict__") else None
    watcher = Anytime(env.score)
    try:
        env.score = watcher  # type: ignore[misc]
    except (AttributeError, TypeError):
        return lambda: None
    frames_done.anytime = watcher

    def restore() -> None:
        if original is None:
            del env.score  # type: ignore[misc]
        else:
            env.score = original  # type: ignore[misc]
    return restore


def _track_frames(env: TrackedEnv, optimizer: Optimizer, space: SearchSpace, budget: int, rng: np.random.Generator,
                  watch: _Watch, frames_done: _Frames, frames: int, started: float, spent_before: int,
                  progress: Progress | None) -> None:
    """:func:`track`'s loop over the frames, into ``frames_done``."""
    for t in range(frames):
        if t > 0:
            started = time.perf_counter()
        pose, spent = _watched_frame(env, optimizer, space, budget, rng, watch, frames_done, t)
        if spent_before:  # the first frame's further rounds; the best estimate of them is committed
            pose, more = _more_rounds(optimizer, env.score, space, budget, pose)
            spent += more
        spent, spent_before = spent + spent_before, 0
        value, info, done = env.commit(pose)
        frames_done.add(pose, value, spent, time.perf_counter() - started, info)
        if frames_done.anytime is not None:
            frames_done.anytime.next_frame()
        if progress is not None:
            progress(t + 1, frames)
        if t % LOG_EVERY == 0 or t == frames - 1 or done:
            _log_frame(optimizer.name, t + 1, frames, frames_done, env.frame_note(info))
        if done:
            break


def _watched_frame(env: TrackedEnv, optimizer: Optimizer, space: SearchSpace, budget: int, rng: np.random.Generator,
                   watch: _Watch, done: _Frames, t: int) -> tuple[np.ndarray, int]:
    """Frame ``t``'s search under the :class:`LossTest` (``watch``; none: :func:`search_frame`): the estimate and
    the evaluations spent. A frame lost at its first batch, or after a frame with nothing in view, is
    re-initialised (:func:`_relocated`) with what is left of ``budget``."""
    if watch.test is None or t == 0:
        return search_frame(optimizer, env.score, space, budget)
    spent = 0
    if watch.state != "lost":
        if watch.state == "relocated":  # the method started again at the last estimate, with the whole budget
            optimizer.start(space, done.estimates[-1], budget, rng)
        pose, spent = _search(optimizer, env.score, space, budget, watch.lost_at)
        if pose is not None:
            watch.state = "tracking"
            return pose, spent
    found = _relocated(env, optimizer, space, budget - spent, rng, watch.test)
    if found is None:  # nothing in view (or no budget left): the last estimate; the next frame tries again
        watch.state = "lost"
        return np.asarray(done.estimates[-1], np.float64), spent
    done.relocated.append(t)
    watch.state = "relocated"
    return found[0], spent + found[1]


def _relocated(env: TrackedEnv, optimizer: Optimizer, space: SearchSpace, budget: int, rng: np.random.Generator,
               loss_test: LossTest) -> tuple[np.ndarray, int] | None:
    """A lost frame: :meth:`TrackedEnv.relocate` with ``share`` of ``budget``; with ``K > 1`` starts the method
    started at each searches the frame with an equal part of half of what is left, and the start or estimate
    that scores lowest goes on; the method started there searches the frame with the rest but two, which score
    its estimate beside where it started. The lowest and the evaluations spent (at most ``budget``), or
    ``None`` where there is nothing to search from or ``budget`` is below 2. A search the method refuses at
    its budget (``start()`` raises ``ValueError``: too small for one iteration) is left out: the starts are
    then scored as they are."""
    if budget < 2:
        return None
    found = env.relocate(max(1, int(budget * loss_test.share)))
    if found is None:
        return None
    starts, spent = np.atleast_2d(np.asarray(found[0], np.float64)), int(found[1])
    if starts.shape[0] > 1:
        best, more = _best_of(env, optimizer, space, starts, (budget - spent) // 2, rng)
        spent += more
    else:
        best = starts[0]
    refined = _refined(env, optimizer, space, best, budget - spent - 2, rng)
    if refined is None:
        return best, spent
    candidates = np.stack([refined[0], best])
    values = np.asarray(env.score(candidates), dtype=np.float64)
    return candidates[int(np.argmin(values))], spent + refined[1] + 2


def _refined(env: TrackedEnv, optimizer: Optimizer, space: SearchSpace, start: np.ndarray, budget: int,
             rng: np.random.Generator) -> tuple[np.ndarray, int] | None:
    """The method started at ``start`` searches the frame with ``budget``: its estimate and the evaluations
    spent, or ``None`` where ``budget`` is below 1 or ``start()`` refuses it (``ValueError``)."""
    if budget < 1:
        return None
    try:
        optimizer.start(space, start, budget, rng)
    except ValueError:  # e.g. less than one iteration of its swarm
        return None
    return search_frame(optimizer, env.score, space, budget)


def _best_of(env: TrackedEnv, optimizer: Optimizer, space: SearchSpace, starts: np.ndarray, budget: int,
             rng: np.random.Generator) -> tuple[np.ndarray, int]:
    """The method started at each of ``starts`` ``(K, D)`` with an equal part of ``budget`` less ``2 K``, which
    score the starts and the estimates side by side: the lowest and the evaluations spent (where the method
    refuses so small a part, the starts alone are scored; with ``budget`` below ``K``, the first start)."""
    if budget < starts.shape[0]:
        return starts[0], 0
    estimates, spent = [], 0
    for start in starts:
        refined = _refined(env, optimizer, space, start, (budget - 2 * starts.shape[0]) // starts.shape[0], rng)
        if refined is None:
            estimates = []
            break
        estimates.append(refined[0])
        spent += refined[1]
    candidates = np.vstack(estimates + [starts]) if estimates else starts
    values = np.asarray(env.score(candidates), dtype=np.float64)
    return candidates[int(np.argmin(values))], spent + candidates.shape[0]


@dataclass
class _Watch:
    """The :class:`LossTest`'s state over a run: ``state`` is ``"tracking"``, ``"lost"`` (the last frame had
    nothing in view: re-initialise this one at once) or ``"relocated"`` (the last frame was re-initialised:
    start the method again at its estimate)."""

    test: LossTest | None
    state: str = "tracking"
    kept: list[float] = field(default_factory=list)  # the first-batch values of the frames not lost
    high: list[float] = field(default_factory=list)  # those of the frames in a row above the test's line

    def lost_at(self, value: float) -> bool:
        """Whether a frame whose first batch's best is ``value`` is lost (:class:`LossTest`)."""
        if not self.test.lost(self.kept, value):
            self.kept.append(value)
            self.high = []
            return False
        recovering = bool(self.high) and value < self.high[-1]
        self.high.append(value)
        if len(self.high) >= self.test.window:  # the level has changed, not the track: relearn it
            self.kept, self.high = [], []
            return False
        return not recovering


def _more_rounds(optimizer: Optimizer, score: Score, space: SearchSpace, budget: int,
                 pose: np.ndarray) -> tuple[np.ndarray, int]:
    """:data:`FIRST_FRAME_ROUNDS` - 1 more searches of the same frame; the round estimate that scores lowest
    (each estimate scored once more) and the evaluations spent."""
    estimates, spent = [pose], 0
    for _ in range(FIRST_FRAME_ROUNDS - 1):
        again, more = search_frame(optimizer, score, space, budget)
        estimates.append(again)
        spent += more
    errors = np.asarray(score(np.stack(estimates)), dtype=np.float64)
    return estimates[int(np.argmin(errors))], spent + len(estimates)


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


def check_arguments(optimizer: object, evaluations_per_frame: object, progress: object, seed: object,
                       max_frames: object) -> tuple[int, int | None]:
    """:func:`track`'s arguments checked: ``(budget, max_frames)`` as ints, or the ``ValueError`` /
    ``TypeError`` naming the bad argument (for a caller that checks them before it builds its environment)."""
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


# ------------------------------------------------------------------------------------- one frame's search
def search_frame(optimizer: Optimizer, score: Score, space: SearchSpace, budget: int) -> tuple[np.ndarray, int]:
    """One frame's ask/tell search within ``budget``: the checked estimate ``(D,)`` and the evaluations spent."""
    pose, spent = _search(optimizer, score, space, budget)
    return pose, spent


def _search(optimizer: Optimizer, score: Score, space: SearchSpace, budget: int,
            first: Callable[[float], bool] | None = None) -> tuple[np.ndarray | None, int]:
    """:func:`search_frame`; where ``first`` (called with the first batch's best value) says so, the search stops
    there, nothing told: ``(None, the batch's size)``."""
    optimizer.begin_frame()
    spent = 0
    while spent < budget and not optimizer.frame_done():
        poses = _check_asked(optimizer.ask(), optimizer, space, budget - spent)
        values = np.asarray(score(poses), dtype=np.float64).reshape(poses.shape[0])
        spent += poses.shape[0]
        if first is not None:
            if first(float(np.min(values))):
                return None, spent
            first = None
        optimizer.tell(values)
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
    """``estimate()``'s pose as a finite float64 ``(D,)`` in bounds (real numbers, as :func:`_check_asked`
    wants them: a complex pose is refused, not cast); else OptimizerError."""
    given = np.asarray(pose)
    if given.dtype.kind not in REAL_KINDS:
        raise OptimizerError(f"{_who(optimizer)}: estimate() returned dtype {given.dtype}; expected a real "
                             f"({space.dim},) pose")
    arr = given.astype(np.float64, copy=False)
    if arr.shape != space.lower.shape or not np.all(np.isfinite(arr)):
        raise OptimizerError(f"{_who(optimizer)}: estimate() must return a finite ({space.dim},) pose, got "
                             f"{pose!r}")
    if np.any(arr < space.lower) or np.any(arr > space.upper):
        raise OptimizerError(f"{_who(optimizer)}: estimate() returned a pose outside [lower, upper]")
    return arr


def _log_frame(method: str, done: int, frames: int, record: _Frames, note: str) -> None:
    """``[method] frame done/frames: E = ...<note>, ... s`` at INFO (the last frame recorded)."""
    if logger.isEnabledFor(logging.INFO):
        logger.info("[%s] frame %d/%d: E = %.4f%s, %.2f s", method, done, frames, record.values[-1], note,
                    record.wall_time_s[-1])
