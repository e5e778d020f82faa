"""The ask/tell protocol every search method implements, and the box it searches.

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
``frame_done`` (default: never, the budget ends the frame) and ``params`` are optional; what a method was
made with is recorded by the base class (:meth:`Optimizer.configuration`).
:func:`optimizers.tracking.track` runs this loop: it checks what a method returns (shapes,
finite values, bounds, batch sizes), raising :class:`OptimizerError`, and hands ``tell`` a
``(k,)`` float64 array for the last ``ask``, so a method need not.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np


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

    #: name shown in results; the registry name when made with :func:`~optimizers.registry.make`
    name: str = "optimizer"

    def __new__(cls, *args: Any, **kwargs: Any) -> Optimizer:
        # the constructor's call, for :meth:`configuration`: what a method was made with needs no params()
        instance = super().__new__(cls)
        instance._constructor_call = (args, dict(kwargs))
        return instance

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

    def configuration(self) -> dict[str, Any]:
        """``{"class": ..., "arguments": ...}``: this method's class and its constructor's arguments, bound,
        with the defaults, JSON values (:func:`optimizers.configuration.configuration`). What decides a
        bench job's identity; a subclass need not override it."""
        from optimizers.configuration import configuration

        return configuration(self)

    def params(self) -> dict[str, Any]:
        """Parameters shown in results files (JSON-friendly); by default the constructor's arguments
        (:meth:`configuration`). A method may add what it derives (sizes that follow the budget). Results
        files show them; a bench job's identity does not read them."""
        return dict(self.configuration()["arguments"] or {})


class OptimizerError(RuntimeError):
    """An optimizer broke the ask/tell protocol (bad shape, NaN, out of bounds, over budget)."""
