"""The ask/tell protocol every search method implements, the registry, and the tracking loop.

A tracker is a per-sequence object. The environment, not the optimizer, decides how
a batch of hypotheses is scored (one render call, several processes, a GPU)::

    optimizer.start(space, initial_pose, budget, rng)   # once per sequence
    for each frame:
        optimizer.begin_frame()
        while budget left and not optimizer.frame_done():
            poses = optimizer.ask()                # (k, D), 1 <= k <= evaluations left
            optimizer.tell(env.evaluate(poses))    # (k,) matching errors, same order
        env.step(optimizer.estimate())             # (D,)

Five methods are required (``start``, ``begin_frame``, ``ask``, ``tell``, ``estimate``);
``frame_done`` (default: never, the budget ends the frame) and ``params`` are optional.
:func:`track` checks what a method returns (shapes, finite values, bounds, batch sizes)
and hands ``tell`` a ``(k,)`` float64 array for the last ``ask``, so a method need not.

The registry maps names to factories (a small module-level table, like Gymnasium's
environment registry); :func:`make` also finds optimizers that installed packages
declare under the entry-point group ``hand_fit_env.optimizers``.
"""

from __future__ import annotations

import sys
import time
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from importlib import metadata
from typing import Any

import numpy as np

from optimizers.results import TrackResult

ENTRY_POINT_GROUP = "hand_fit_env.optimizers"


@dataclass(frozen=True, eq=False)
class SearchSpace:
    """The box a tracker searches, in pose units (mm, degrees).

    Attributes:
        lower, upper: ``(D,)`` float64 bounds, read-only.
        dof_names: the ``D`` pose dimensions' names.
        finger_dofs: ``(F,)`` int indices of the finger DOF (the rest are the global pose).
    """

    lower: np.ndarray
    upper: np.ndarray
    dof_names: tuple[str, ...]
    finger_dofs: np.ndarray

    def __post_init__(self) -> None:
        lower = np.array(self.lower, dtype=np.float64)
        upper = np.array(self.upper, dtype=np.float64)
        if lower.ndim != 1 or lower.shape != upper.shape or not np.all(lower <= upper):
            raise ValueError(f"lower and upper must be (D,) bounds with lower <= upper, got {lower} and {upper}")
        names = tuple(str(n) for n in self.dof_names)
        if len(names) != lower.shape[0]:
            raise ValueError(f"{len(names)} DOF names for {lower.shape[0]} bounds")
        fingers = np.array(self.finger_dofs, dtype=np.int64)
        if fingers.ndim != 1 or np.any((fingers < 0) | (fingers >= lower.shape[0])):
            raise ValueError(f"finger_dofs must be indices in 0..{lower.shape[0] - 1}, got {self.finger_dofs!r}")
        for array in (lower, upper, fingers):
            array.setflags(write=False)
        object.__setattr__(self, "lower", lower)
        object.__setattr__(self, "upper", upper)
        object.__setattr__(self, "dof_names", names)
        object.__setattr__(self, "finger_dofs", fingers)

    @property
    def dim(self) -> int:
        """``D``, the number of pose dimensions."""
        return int(self.lower.shape[0])

    @classmethod
    def of(cls, model: Any) -> SearchSpace:
        """The space of a :class:`~hand_fit_env.model.HandModel` (its bounds, DOF names, finger DOF)."""
        return cls(model.lower, model.upper, tuple(model.dof_names), model.finger_dofs)

    @classmethod
    def box(cls, lower: Sequence[float], upper: Sequence[float], finger_dofs: Sequence[int] = ()) -> SearchSpace:
        """A space with DOF named ``x0, x1, ...`` (tests, toy problems)."""
        return cls(np.asarray(lower), np.asarray(upper), tuple(f"x{i}" for i in range(len(lower))),
                   np.asarray(finger_dofs, dtype=np.int64))


class Optimizer(ABC):
    """A search method driven by ask/tell, one instance per sequence.

    Poses are ``(D,)`` float64 vectors in the environment's units (mm, degrees).
    """

    #: name shown in results; the registry name when made with :func:`make`
    name: str = "optimizer"

    @abstractmethod
    def start(self, space: SearchSpace, initial_pose: np.ndarray, budget: int, rng: np.random.Generator) -> None:
        """Once per sequence: the search space, the initial pose ``(D,)``, the evaluations each frame
        may spend (``budget >= 1``; methods whose size follows the budget adapt here), randomness.
        Raise ``ValueError`` if the method cannot run at this budget."""

    @abstractmethod
    def begin_frame(self) -> None:
        """A new frame arrived: predict / re-seed."""

    @abstractmethod
    def ask(self) -> np.ndarray:
        """``(k, D)`` hypotheses to score next."""

    @abstractmethod
    def tell(self, errors: np.ndarray) -> None:
        """``(k,)`` matching errors of the last :meth:`ask`, in the same order."""

    def frame_done(self) -> bool:
        """True when this frame's search is over before the budget is (a stopping rule of the method's
        own); the default, False, lets the budget end every frame."""
        return False

    @abstractmethod
    def estimate(self) -> np.ndarray:
        """``(D,)`` the pose to commit for this frame."""

    def params(self) -> dict[str, Any]:
        """Constructor parameters, for results files (JSON-friendly)."""
        return {}


OptimizerFactory = Callable[..., Optimizer]
_REGISTRY: dict[str, OptimizerFactory] = {}
#: prefix -> (factory(member, **params), one-line description); makes every name "<prefix>:<member>"
_FAMILIES: dict[str, tuple[Callable[..., Optimizer], str]] = {}


_DESCRIPTIONS: dict[str, str] = {}


def register(name: str, factory: OptimizerFactory, *, overwrite: bool = False, description: str | None = None) -> None:
    """Register ``factory(**params) -> Optimizer`` under ``name`` in this process.

    The registry lives in this process only: another process (a ``hand-fit`` command, a
    bench worker) sees an optimizer that a package declares under the entry-point group
    :data:`ENTRY_POINT_GROUP` instead. ``description``: one line for :func:`describe`
    (default: the first line of the factory's docstring).
    """
    if not isinstance(name, str) or not name:
        raise ValueError(f"optimizer name must be a non-empty string, got {name!r}")
    if not callable(factory):
        raise TypeError(f"factory for {name!r} must be callable, got {factory!r}")
    if name in _REGISTRY and not overwrite:
        raise ValueError(f"an optimizer named {name!r} is already registered; pass overwrite=True to replace it")
    _REGISTRY[name] = factory
    _DESCRIPTIONS.pop(name, None)
    if description is not None:
        _DESCRIPTIONS[name] = str(description)


def unregister(name: str) -> None:
    """Remove ``name`` from this process's registry (``KeyError`` if it is not registered here)."""
    if name not in _REGISTRY:
        raise KeyError(f"no optimizer named {name!r} is registered in this process")
    del _REGISTRY[name]
    _DESCRIPTIONS.pop(name, None)


def origin(name: str) -> str:
    """Where ``name`` comes from: ``"registered"``, ``"plugin <distribution> (<module:object>)"``, or
    ``"family <prefix>"``; ``ValueError`` for an unknown name."""
    if name in _REGISTRY:
        return "registered"
    plugins = _entry_points()
    if name in plugins:
        dist = plugins[name].dist
        return f"plugin {dist.name if dist else '?'} ({plugins[name].value})"
    prefix, colon, member = name.partition(":")
    if colon and member and prefix in _FAMILIES:
        return f"family {prefix}"
    raise ValueError(f"unknown optimizer {name!r}")


def describe(name: str) -> str:
    """One line on ``name``: its registered description, else the first docstring line of its factory's
    class (a plain factory function is called once without parameters to see what it makes); a
    family member gets the family's description."""
    if name in _DESCRIPTIONS:
        return _DESCRIPTIONS[name]
    prefix, colon, member = name.partition(":")
    if name not in _REGISTRY and colon and prefix in _FAMILIES and name not in _entry_points():
        return _FAMILIES[prefix][1]
    if name in _REGISTRY:
        factory = _REGISTRY[name]
    elif name in _entry_points():
        factory = _entry_points()[name].load()
    else:
        raise ValueError(f"unknown optimizer {name!r}")
    target = getattr(factory, "func", factory)  # functools.partial
    if not isinstance(target, type):
        try:
            target = type(factory())
        except Exception:  # noqa: BLE001  (the function's own docstring is the fallback)
            pass
    doc = (getattr(target, "__doc__", None) or "").strip().splitlines()
    label = getattr(target, "__name__", type(target).__name__)
    return f"{label}: {doc[0].strip() if doc else ''}".replace("``", "")


def register_family(prefix: str, factory: Callable[..., Optimizer], description: str, *,
                    overwrite: bool = False) -> None:
    """Register ``factory(member, **params) -> Optimizer`` for every name ``"<prefix>:<member>"``.

    A family wraps a library's own registry (``"ng:<name>"`` is any nevergrad optimizer);
    the factory decides which members exist and raises ``ValueError`` for others.
    """
    if not isinstance(prefix, str) or not prefix or ":" in prefix:
        raise ValueError(f"family prefix must be a non-empty string without ':', got {prefix!r}")
    if not callable(factory):
        raise TypeError(f"factory for family {prefix!r} must be callable, got {factory!r}")
    if prefix in _FAMILIES and not overwrite:
        raise ValueError(f"an optimizer family {prefix!r} is already registered; pass overwrite=True to replace it")
    _FAMILIES[prefix] = (factory, description)


def families() -> dict[str, str]:
    """Registered families: prefix -> description (names are ``"<prefix>:<member>"``)."""
    return {prefix: description for prefix, (_, description) in sorted(_FAMILIES.items())}


def is_known(name: str) -> bool:
    """True if :func:`make` knows ``name``: registered, a plugin, or ``"<prefix>:<member>"`` of a
    family (whether the member exists is the family's to say when it is made)."""
    prefix, colon, member = name.partition(":")
    return name in _REGISTRY or name in _entry_points() or bool(colon and member and prefix in _FAMILIES)


def _entry_points() -> dict[str, metadata.EntryPoint]:
    return {ep.name: ep for ep in metadata.entry_points(group=ENTRY_POINT_GROUP)}


def available() -> list[str]:
    """Registered names and entry-point plugin names, sorted (families: see :func:`families`)."""
    return sorted(set(_REGISTRY) | set(_entry_points()))


def make(name: str, **params: Any) -> Optimizer:
    """A new optimizer ``name`` built with ``params``."""
    factory = _REGISTRY.get(name)
    prefix, colon, member = name.partition(":") if isinstance(name, str) else ("", "", "")
    if factory is None and colon and prefix in _FAMILIES:
        if not member:
            raise ValueError(f"optimizer {name!r} names no member of the {prefix!r} family; use {prefix}:<name>")
        family_factory = _FAMILIES[prefix][0]
        factory = lambda **kwargs: family_factory(member, **kwargs)  # noqa: E731
    if factory is None:
        ep = _entry_points().get(name)
        if ep is None:
            names = available() + [f"{p}:<name>" for p in families()]
            raise ValueError(f"unknown optimizer {name!r}; available: {', '.join(names)}")
        factory = ep.load()
    optimizer = factory(**params)
    if not isinstance(optimizer, Optimizer):
        raise TypeError(f"factory for {name!r} returned {type(optimizer).__name__}, not an optimizers.Optimizer")
    optimizer.name = name
    return optimizer


class OptimizerError(RuntimeError):
    """An optimizer broke the ask/tell protocol (bad shape, NaN, out of bounds, over budget)."""


def _check_asked(poses: object, optimizer: Optimizer, lower: np.ndarray, upper: np.ndarray, left: int) -> np.ndarray:
    who = f"optimizer {optimizer.name!r} ({type(optimizer).__name__})"
    arr = np.asarray(poses)
    dim = lower.shape[0]
    if arr.ndim != 2 or arr.shape[1] != dim or arr.shape[0] == 0:
        raise OptimizerError(f"{who}: ask() must return a non-empty (k, {dim}) array, got shape {arr.shape}")
    if not np.issubdtype(arr.dtype, np.floating) and not np.issubdtype(arr.dtype, np.integer):
        raise OptimizerError(f"{who}: ask() returned dtype {arr.dtype}; expected real numbers")
    arr = arr.astype(np.float64, copy=False)
    if not np.all(np.isfinite(arr)):
        raise OptimizerError(f"{who}: ask() returned NaN or infinite poses")
    if np.any(arr < lower) or np.any(arr > upper):
        raise OptimizerError(f"{who}: ask() returned poses outside [lower, upper]; keep hypotheses in bounds")
    if arr.shape[0] > left:
        raise OptimizerError(
            f"{who}: ask() returned {arr.shape[0]} hypotheses but only {left} evaluations are left in this frame's "
            "budget; nothing was scored. Ask for at most what is left (start() receives the budget)"
        )
    return arr


def _check_estimate(pose: object, optimizer: Optimizer, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    who = f"optimizer {optimizer.name!r} ({type(optimizer).__name__})"
    arr = np.asarray(pose, dtype=np.float64) if np.asarray(pose).dtype != object else None
    if arr is None or arr.shape != lower.shape or not np.all(np.isfinite(arr)):
        raise OptimizerError(f"{who}: estimate() must return a finite ({lower.shape[0]},) pose, got {pose!r}")
    if np.any(arr < lower) or np.any(arr > upper):
        raise OptimizerError(f"{who}: estimate() returned a pose outside [lower, upper]")
    return arr


def _scorer(env: Any) -> Callable[[np.ndarray], np.ndarray]:
    """``score(poses (k, D)) -> (k,)`` errors of what ``env.step`` would commit for each pose: every
    Gymnasium ``ActionWrapper`` around the environment transforms each pose (outermost first), as it
    transforms the action of ``step``, then the unwrapped environment evaluates them."""
    import gymnasium as gym

    transforms = []
    layer = env
    while isinstance(layer, gym.Wrapper):
        if isinstance(layer, gym.ActionWrapper):
            transforms.append(layer.action)
        layer = layer.env
    evaluate = env.unwrapped.evaluate
    if not transforms:
        return evaluate

    def score(poses: np.ndarray) -> np.ndarray:
        committed = []
        for pose in poses:
            for transform in transforms:
                pose = transform(pose)
            committed.append(np.asarray(pose, dtype=np.float64))
        return evaluate(np.stack(committed))

    return score


def track(
    env: Any,
    optimizer: Optimizer,
    evaluations_per_frame: int = 1800,
    progress: bool | Callable[[int, int], None] = False,
    seed: int | None = None,
    max_frames: int | None = None,
) -> TrackResult:
    """Track a whole sequence of ``env`` (a ``HandFit-v0`` env, wrapped or not) with ``optimizer``.

    The loop ends after the last frame, after ``max_frames``, or when ``env.step`` reports
    ``terminated`` or ``truncated`` (so a ``TimeLimit``, e.g. ``gym.make("HandFit-v0",
    max_episode_steps=8)``, ends it as it ends any Gymnasium episode).

    Each frame gets exactly ``evaluations_per_frame`` matching-error evaluations at
    most: the loop stops asking when the budget is spent or ``frame_done()`` says so. An
    ``ask()`` may return fewer hypotheses than are left; one that returns more raises
    :class:`OptimizerError` and nothing of it is scored (batches are never silently
    truncated). The environment is reset with ``seed`` and the optimizer gets
    ``np.random.default_rng(seed)``; the run is deterministic for a seed.

    Hypotheses are scored as ``env.step`` would commit them: the search space is
    ``env.action_space`` (the outermost one), and every ``gymnasium.ActionWrapper`` around
    the environment transforms each hypothesis before the unwrapped environment scores it,
    as it transforms the committed pose; the estimate is committed through ``env.step``,
    so every wrapper (``TimeLimit`` included) sees it. ``TrackResult.estimates`` are the
    optimizer's poses, before any action wrapper.

    Args:
        max_frames: stop after this many frames (default: the whole sequence, or the env's
            ``max_episode_steps`` where its spec has one).
        progress: ``True`` prints one line per 10 frames to stderr; a callable is called as
            ``progress(frames_done, frames)`` after each frame (progress bars, bench workers).
    """
    if int(evaluations_per_frame) != evaluations_per_frame or evaluations_per_frame < 1:
        raise ValueError(f"evaluations_per_frame must be an integer >= 1, got {evaluations_per_frame!r}")
    if max_frames is not None and (int(max_frames) != max_frames or max_frames < 1):
        raise ValueError(f"max_frames must be an integer >= 1 or None, got {max_frames!r}")
    if not isinstance(optimizer, Optimizer):
        hint = f" (e.g. optimizers.make({optimizer!r}))" if isinstance(optimizer, str) else ""
        raise TypeError(f"optimizer must be an optimizers.Optimizer{hint}, got {type(optimizer).__name__}")
    if seed is not None and (isinstance(seed, bool) or int(seed) != seed or seed < 0):
        raise ValueError(f"seed must be an integer >= 0 or None, got {seed!r}")
    budget = int(evaluations_per_frame)
    base = env.unwrapped
    space = SearchSpace(env.action_space.low, env.action_space.high, tuple(base.model.dof_names),
                        base.model.finger_dofs)
    lower, upper = space.lower, space.upper
    score = _scorer(env)
    _, info = env.reset(seed=seed)
    frames = base.num_frames if max_frames is None else min(int(max_frames), base.num_frames)
    limit = getattr(getattr(env, "spec", None), "max_episode_steps", None)  # a TimeLimit ends the episode there
    if limit is not None:
        frames = min(frames, int(limit))
    optimizer.start(space, np.asarray(info["initial_pose"], np.float64), budget, np.random.default_rng(seed))
    estimates, errors, joint_errors, used, wall = [], [], [], [], []
    for t in range(frames):
        started = time.perf_counter()
        optimizer.begin_frame()
        spent = 0
        while spent < budget and not optimizer.frame_done():
            poses = _check_asked(optimizer.ask(), optimizer, lower, upper, budget - spent)
            optimizer.tell(np.asarray(score(poses), dtype=np.float64).reshape(poses.shape[0]))
            spent += poses.shape[0]
        pose = _check_estimate(optimizer.estimate(), optimizer, lower, upper)
        _, _, terminated, truncated, step_info = env.step(pose)
        wall.append(time.perf_counter() - started)
        estimates.append(pose)
        errors.append(step_info["matching_error"])
        joint_errors.append(step_info.get("joint_angle_error_deg", np.nan))
        used.append(spent)
        if callable(progress):
            progress(t + 1, frames)
        elif progress and (t % 10 == 0 or t == frames - 1 or terminated or truncated):
            joint = "" if np.isnan(joint_errors[-1]) else f", joint error {joint_errors[-1]:.2f} deg"
            print(f"[{optimizer.name}] frame {t + 1}/{frames}: E = {errors[-1]:.4f}{joint}, {wall[-1]:.2f} s",
                  file=sys.stderr)
        if terminated or truncated:
            break
    joint = np.asarray(joint_errors, dtype=np.float64)
    return TrackResult(
        method=optimizer.name,
        sequence=base.sequence.name,
        seed=seed,
        evaluations_per_frame=budget,
        dof_names=list(space.dof_names),
        estimates=np.asarray(estimates),
        matching_errors=np.asarray(errors, dtype=np.float64),
        joint_angle_errors=None if np.all(np.isnan(joint)) else joint,
        evaluations=np.asarray(used, dtype=np.int64),
        wall_time_s=np.asarray(wall, dtype=np.float64),
        params=optimizer.params(),
    )
