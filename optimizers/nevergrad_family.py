"""Any nevergrad optimizer as a tracker (the ``[baselines]`` extra): ``"ng:<name>"``."""

from __future__ import annotations

import contextlib
import difflib
from collections.abc import Iterator
from typing import Any

import numpy as np

from optimizers.checks import integer
from optimizers.common import LibrarySearch, check_sigma_argument, import_extra

#: how a user sees every valid ``ng:<name>``
LIST_COMMAND = "hand-fit bench --list ng"


@contextlib.contextmanager
def _global_rng_kept() -> Iterator[None]:
    """NumPy's global generator as it was before: nevergrad seeds sub-parameters' random states from it."""
    state = np.random.get_state()  # noqa: NPY002  (the legacy global generator is what is kept)
    try:
        yield
    finally:
        np.random.set_state(state)  # noqa: NPY002


def nevergrad_names() -> list[str]:
    """The names in nevergrad's optimizer registry, sorted (needs the ``[baselines]`` extra)."""
    ng = import_extra("nevergrad", "ng:<name>")
    return sorted(ng.optimizers.registry)


class NevergradOptimizer(LibrarySearch):
    """A nevergrad optimizer by its registry name, a new instance each frame at the previous estimate.

    Each frame builds ``nevergrad.optimizers.registry[optimizer]`` with ``budget`` = the
    frame's budget and ``num_workers`` = ``batch``, on an ``Array`` parametrization that
    starts at the previous frame's estimate, mutates DOF ``j`` with standard deviation
    ``Sigma_j`` (Sigma as for the swarms, :mod:`optimizers.common`) and keeps values inside
    the bounds by nevergrad's own ``"bouncing"`` method (``full_range_sampling=False``, so
    no optimizer samples the whole joint range). Each ``ask`` returns ``batch`` candidates
    (fewer where the budget has fewer left), each is told its ``E``; the estimate is the
    pose with the lowest ``E`` scored in the frame. nevergrad's random state is seeded from
    the tracker's generator each frame, so a seed gives the same run; NumPy's global
    generator, which nevergrad draws from to seed sub-parameters, is restored afterwards. nevergrad runs with
    BLAS on one thread (:class:`~optimizers.common.SerialBLAS`).

    Args:
        optimizer: a name in ``nevergrad.optimizers.registry`` (``"NGOpt"``, ``"TwoPointsDE"``,
            ``"PSO"``, ``"OnePlusOne"``, ``"TBPSA"``, ...; ``hand-fit bench --list ng`` lists them).
        batch: candidates per ``ask`` and nevergrad's ``num_workers`` (60, the swarms' size).
        sigma: Sigma ``(D,)`` or a scalar, every entry > 0 (default: the swarms').
    """

    def __init__(self, optimizer: str, batch: int = 60, sigma: Any = None) -> None:
        self._ng = import_extra("nevergrad", f"ng:{optimizer}")
        registry = self._ng.optimizers.registry
        if optimizer not in registry:
            close = difflib.get_close_matches(str(optimizer), list(registry), n=5, cutoff=0.6)
            hint = f"; close matches: {', '.join('ng:' + c for c in close)}" if close else ""
            raise ValueError(f"nevergrad has no optimizer {optimizer!r}{hint}; `{LIST_COMMAND}` lists all "
                             f"{len(registry)} (names are case-sensitive)")
        self.optimizer = optimizer
        self.batch = integer("batch", batch, 1, whole_floats=True)
        check_sigma_argument(sigma)
        self.sigma = sigma
        self._budget: int | None = None

    def params(self) -> dict[str, Any]:
        return {"optimizer": self.optimizer, "batch": self.batch,
                "sigma": None if self.sigma is None else np.asarray(self.sigma).tolist(),
                "nevergrad": self._ng.__version__}

    def _label(self) -> str:
        return f"ng:{self.optimizer}"

    def begin_frame(self) -> None:
        super().begin_frame()
        with _global_rng_kept():
            self._search = self._new_search(self._ng)

    def _new_search(self, ng: Any) -> Any:
        space = ng.p.Array(init=self._estimate.pose)
        space.set_bounds(self._lower, self._upper, method="bouncing", full_range_sampling=False)
        space.set_mutation(sigma=self._sigma)
        space.random_state = np.random.RandomState(int(self._rng.integers(2**32)))
        workers = min(self.batch, self._budget)
        with self._serial():
            search = ng.optimizers.registry[self.optimizer](parametrization=space, budget=self._budget,
                                                           num_workers=workers)
        return search

    def ask(self) -> np.ndarray:
        with self._serial(), _global_rng_kept():
            self._candidates = [self._search.ask() for _ in range(min(self.batch, self._left))]
        self._asked = np.array([c.value for c in self._candidates], dtype=np.float64)
        return self._asked.copy()

    def tell(self, errors: np.ndarray) -> None:
        errors = self._scored(errors)
        with self._serial(), _global_rng_kept():
            for candidate, error in zip(self._candidates, errors, strict=True):
                self._search.tell(candidate, float(error))
        self._spent(errors)
