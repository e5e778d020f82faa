"""Pieces the built-in methods share: the frame-transition noise, the constant-velocity extrapolation, weights,
resampling, ``tell``'s check, and what the library adapters share (:class:`LibrarySearch`)."""

from __future__ import annotations

import importlib
from collections.abc import Sequence
from contextlib import AbstractContextManager
from dataclasses import dataclass
from types import ModuleType
from typing import Any

import numpy as np

from optimizers.protocol import Optimizer, SearchSpace

# Standard deviations of the frame-to-frame transition N(0, Sigma) for the bundled
# hand's layout (3 translations, 3 rotations, 20 finger angles). The paper sets Sigma
# "from the largest plausible change between frames" without numbers: these are ours.
DEFAULT_SIGMA_TRANSLATION_MM = 1.0
DEFAULT_SIGMA_ROTATION_DEG = 1.0
DEFAULT_SIGMA_FINGER_DEG = 2.0


def default_sigma(dim: int, finger_dofs: np.ndarray) -> np.ndarray:
    """``(D,)`` transition std devs: fingers, then the global DOF as translations-then-rotations.

    The global (non-finger) DOF are taken to be 3 translations followed by rotations,
    as in the bundled hand; pass ``sigma=`` for other layouts.
    """
    sigma = np.full(dim, DEFAULT_SIGMA_FINGER_DEG)
    global_dofs = np.setdiff1d(np.arange(dim), finger_dofs)
    sigma[global_dofs] = DEFAULT_SIGMA_ROTATION_DEG
    sigma[global_dofs[:3]] = DEFAULT_SIGMA_TRANSLATION_MM
    return sigma


def resolve_sigma(sigma: float | Sequence[float] | np.ndarray | None, dim: int, finger_dofs: np.ndarray) -> np.ndarray:
    """``sigma`` as a ``(D,)`` array: ``None`` -> :func:`default_sigma`, a scalar -> all DOF."""
    if sigma is None:
        return default_sigma(dim, finger_dofs)
    arr = np.asarray(sigma, dtype=np.float64)
    if arr.ndim == 0:
        arr = np.full(dim, float(arr))
    if arr.shape != (dim,) or not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise ValueError(f"sigma must be a scalar or ({dim},) finite std devs >= 0, got {sigma!r}")
    return arr


def check_sigma_argument(sigma: object) -> None:
    """Early validation of a user ``sigma`` (shape is checked at ``start``)."""
    if sigma is None:
        return
    arr = np.asarray(sigma, dtype=np.float64)
    if arr.ndim > 1 or not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise ValueError(f"sigma must be a scalar or a 1-D array of finite std devs >= 0, got {sigma!r}")


def constant_velocity(last: np.ndarray, before: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                      fraction: float = 1.0) -> np.ndarray:
    """``last + fraction (last - before)`` (the pose moved on by that fraction of the last frame's change; exactly
    ``2 last - before`` at 1), clipped into ``[lower, upper]``."""
    moved = 2.0 * last - before if fraction == 1 else last + fraction * (last - before)
    return np.clip(moved, lower, upper)


def perturb(poses: np.ndarray, sigma: np.ndarray, lower: np.ndarray, upper: np.ndarray,
            rng: np.random.Generator) -> np.ndarray:
    """``poses + N(0, diag(sigma^2))``, clipped into ``[lower, upper]``."""
    return np.clip(poses + rng.normal(size=poses.shape) * sigma, lower, upper)


def normalised_weights(errors: np.ndarray, lambda_e: float) -> np.ndarray:
    """``w_i ∝ exp(-lambda_e E_i)`` (eq. 2), summing to 1, computed without overflow."""
    log_w = -lambda_e * (errors - np.min(errors))
    w = np.exp(log_w)
    return w / w.sum()


def systematic_resample(weights: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Indices of ``len(weights)`` particles drawn by systematic resampling."""
    n = weights.shape[0]
    positions = (rng.random() + np.arange(n)) / n
    cumulative = np.cumsum(weights)
    cumulative[-1] = 1.0
    return np.searchsorted(cumulative, positions, side="right").clip(0, n - 1)


def import_extra(module: str, optimizer: str, extra: str = "baselines") -> ModuleType:
    """``importlib.import_module(module)``, or an ImportError naming the extra that installs it."""
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise ImportError(f"optimizer {optimizer!r} needs the {module!r} package: "
                          f"pip install 'hand-fit-env[{extra}]'") from exc


def check_positive_sigma(sigma: np.ndarray, optimizer: str) -> np.ndarray:
    """``sigma`` unchanged if every entry is > 0 (library searches scale by it), else a ValueError."""
    if np.any(sigma <= 0):
        raise ValueError(f"{optimizer} needs sigma > 0 for every DOF (it scales the search), got {sigma.tolist()}")
    return sigma


class LibrarySearch(Optimizer):
    """What the library adapters share: a new search each frame that spends the frame's budget, the best
    pose scored in the frame as the estimate, per-DOF Sigma > 0 as the search's scale, and the library's
    code run with BLAS on one thread (:class:`SerialBLAS`).

    A subclass sets ``self.sigma`` (the user's Sigma or ``None``), builds its search in
    :meth:`begin_frame` after ``super().begin_frame()``, sets ``self._asked`` in ``ask`` and passes
    ``tell``'s errors through :meth:`_scored`, then :meth:`_spent`.
    """

    sigma: Any = None

    def __getstate__(self) -> dict[str, Any]:
        """Picklable mid-frame: the library modules held (pycma, nevergrad) travel by name and are imported
        again by :meth:`__setstate__`; the library's own search state pickles as the library defines."""
        return {name: _ModuleName(value.__name__) if isinstance(value, ModuleType) else value
                for name, value in self.__dict__.items()}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update({name: importlib.import_module(value.name) if isinstance(value, _ModuleName) else value
                              for name, value in state.items()})

    def _label(self) -> str:
        """The method's name in messages."""
        return self.name

    def start(self, space: SearchSpace, initial_pose: np.ndarray, budget: int, rng: np.random.Generator) -> None:
        self._budget = int(budget)
        self._lower, self._upper, self._rng = space.lower, space.upper, rng
        self._sigma = check_positive_sigma(resolve_sigma(self.sigma, space.dim, space.finger_dofs), self._label())
        self._estimate = BestOfFrame(initial_pose)
        self._serial = SerialBLAS()

    def begin_frame(self) -> None:
        self._estimate = BestOfFrame(self._estimate.pose)
        self._left = self._budget

    def _scored(self, errors: object) -> np.ndarray:
        """``tell``'s errors checked against the last ask, as float64 ``(k,)``."""
        return check_told(errors, self._asked.shape[0])

    def _spent(self, errors: np.ndarray) -> None:
        """The last ask's poses and errors count: the best pose of the frame, the budget left."""
        self._estimate.update(self._asked, errors)
        self._left -= self._asked.shape[0]

    def frame_done(self) -> bool:
        return self._left <= 0

    def estimate(self) -> np.ndarray:
        return self._estimate.pose.copy()


@dataclass(frozen=True)
class _ModuleName:
    """A module in a pickled :class:`LibrarySearch`, by its import name."""

    name: str


class BestOfFrame:
    """The best pose scored in the current frame (lowest ``E``), for methods whose estimate is that."""

    def __init__(self, fallback: np.ndarray) -> None:
        self.pose = np.asarray(fallback, dtype=np.float64).copy()
        self.error = np.inf

    def update(self, poses: np.ndarray, errors: np.ndarray) -> None:
        best = int(np.argmin(errors))
        if errors[best] < self.error:
            self.pose, self.error = np.asarray(poses[best], dtype=np.float64).copy(), float(errors[best])


def check_told(errors: object, asked: int) -> np.ndarray:
    """``errors`` as float64 ``(asked,)``, or a ValueError naming the shape that was expected."""
    arr = np.asarray(errors, dtype=np.float64)
    if arr.shape != (asked,):
        raise ValueError(f"tell() expects ({asked},) errors for the last ask, got shape {arr.shape}")
    return arr


class SerialBLAS:
    """A context that runs NumPy's BLAS/LAPACK on one thread (threadpoolctl, in the ``[baselines]``
    extra; without it, a no-op).

    Library searches decompose small ``D x D`` matrices each generation. A multithreaded BLAS
    then contends with the renderer's worker threads for the same cores: on 2 cores pycma took
    1.25 s per frame of 1800 evaluations with the ray caster's two threads, 0.36 s with BLAS on
    one thread, the same result.
    """

    def __init__(self) -> None:
        try:
            from threadpoolctl import ThreadpoolController
        except ImportError:
            self._controller = None
        else:
            self._controller = ThreadpoolController()

    def __getstate__(self) -> dict[str, Any]:
        return {}  # the controller holds library handles; a copy finds them again in its own process

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__init__()

    def __call__(self) -> AbstractContextManager:
        import contextlib

        if self._controller is None:
            return contextlib.nullcontext()
        return self._controller.limit(limits=1, user_api="blas")
