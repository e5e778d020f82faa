"""pycma's CMA-ES as a tracker (the ``[baselines]`` extra): ``"cma"``."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from optimizers.checks import integer, positive_number
from optimizers.common import LibrarySearch, check_sigma_argument, import_extra
from optimizers.protocol import SearchSpace


class CMAES(LibrarySearch):
    """pycma's CMA-ES (Hansen), a new ``CMAEvolutionStrategy`` each frame at the previous estimate.

    Each frame starts a fresh evolution strategy whose mean is the previous frame's
    estimate and whose initial standard deviation of DOF ``j`` is ``sigma_scale * Sigma_j``
    (pycma's ``CMA_stds``; Sigma as for the swarms, :mod:`optimizers.common`). pycma keeps
    the samples inside the bounds itself (its default ``BoundTransform``); nothing is
    clipped after ``ask``. A frame's budget ``B`` runs ``B // popsize`` full generations;
    the ``B % popsize`` evaluations left over are a last, smaller batch sampled from the
    final distribution, scored but not told to pycma. pycma's stopping rules are not
    consulted: the frame always spends its budget. The estimate is the pose with the
    lowest ``E`` scored in the frame. pycma runs with BLAS on one thread
    (:class:`~optimizers.common.SerialBLAS`). Random numbers come from the tracker's generator
    (pycma's ``randn`` option), so a seed gives the same run and NumPy's global state is
    never touched.

    Args:
        popsize: samples per generation; ``None``: pycma's default ``4 + floor(3 ln D)``
            (13 for the bundled hand), or the budget if that is smaller.
        sigma: Sigma ``(D,)`` or a scalar, every entry > 0 (default: the swarms').
        sigma_scale: pycma's ``sigma0`` (the initial step, in units of Sigma).
        options: more pycma options (e.g. ``{"CMA_elitist": True, "CMA_diagonal": True}``); those
            this adapter sets (:data:`RESERVED_OPTIONS`) are refused.
    """

    #: pycma options the adapter owns: the start, bounds, population and random numbers
    RESERVED_OPTIONS = ("CMA_stds", "bounds", "popsize", "randn", "seed")

    def __init__(self, popsize: int | None = None, sigma: Any = None, sigma_scale: float = 1.0,
                 options: dict[str, Any] | None = None) -> None:
        self._cma = import_extra("cma", "cma")
        options = dict(options or {})
        reserved = {name.lower() for name in self.RESERVED_OPTIONS}  # pycma's option names ignore case
        taken = sorted(name for name in options if str(name).lower() in reserved)
        if taken:
            raise ValueError(f"cma sets the pycma options {', '.join(taken)} itself; use popsize=, sigma= and "
                             "sigma_scale= instead")
        self.options = options
        self.popsize = integer("popsize", popsize, 2, allow_none=True, none_means="pycma's default",
                               whole_floats=True)
        check_sigma_argument(sigma)
        self.sigma = sigma
        self.sigma_scale = positive_number("sigma_scale", sigma_scale)
        self._budget: int | None = None

    def params(self) -> dict[str, Any]:
        return {"popsize": self.popsize, "sigma": None if self.sigma is None else np.asarray(self.sigma).tolist(),
                "sigma_scale": self.sigma_scale, "options": self.options, "pycma": self._cma.__version__}

    @property
    def generations(self) -> int:
        """The pycma generations told in the current frame (each a full batch of ``popsize``; a frame's
        smaller last batch is not one); 0 before the first frame. Read-only."""
        es = getattr(self, "_es", None)
        return 0 if es is None else int(es.countiter)

    def _label(self) -> str:
        return "cma"

    def start(self, space: SearchSpace, initial_pose: np.ndarray, budget: int, rng: np.random.Generator) -> None:
        if budget < 2:
            raise ValueError(f"cma needs at least 2 evaluations per frame (one generation of 2), got {budget}")
        super().start(space, initial_pose, budget, rng)
        default = 4 + int(math.floor(3.0 * math.log(space.dim)))
        self._popsize = min(self.popsize or default, self._budget)

    def begin_frame(self) -> None:
        super().begin_frame()
        options = {
            "CMA_stds": self._sigma, "bounds": [self._lower, self._upper], "popsize": self._popsize,
            "randn": _StandardNormal(self._rng),
            "seed": float("nan"),  # never reseed NumPy's global generator
            "verbose": -9, "verb_log": 0, "verb_disp": 0,
        } | self.options
        with self._serial():
            self._es = self._cma.CMAEvolutionStrategy(self._estimate.pose, self.sigma_scale, options)

    def ask(self) -> np.ndarray:
        count = self._popsize if self._left >= self._popsize else self._left
        with self._serial():
            self._asked = np.asarray(self._es.ask(number=count), dtype=np.float64)
        return self._asked.copy()

    def tell(self, errors: np.ndarray) -> None:
        errors = self._scored(errors)
        if self._asked.shape[0] == self._popsize:
            with self._serial():
                self._es.tell(list(self._asked), errors.tolist())
        self._spent(errors)


class _StandardNormal:
    """pycma's ``randn(count, dim)`` from the optimizer's generator: a class, not a lambda, so that an
    optimizer pickled mid-frame takes its evolution strategy along (the generator is shared with it in
    the same pickle)."""

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng

    def __call__(self, count: int, dim: int) -> np.ndarray:
        return self.rng.standard_normal((count, dim))
