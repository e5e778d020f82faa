"""Search methods for hand tracking behind one ask/tell protocol.

Built in: ``"pf"`` (SIR particle filter), ``"pso"`` (Gaussian PSO tracker),
``"psopf"`` (the paper's improved PSOPF), and its ablations ``"psopf-sa"``
(annealing only), ``"psopf-pr"`` (partial randomisation only) and
``"psopf-plain"`` (neither: plain PSOPF); and ours, beyond the paper,
``"psopf-refine"`` (:class:`RefinedPSOPF`: an elite particle and a local refinement of
the best pose with part of the budget). General-purpose baselines from libraries (the
``[baselines]`` extra): ``"cma"`` (pycma's CMA-ES, :class:`CMAES`) and ``"ng:<name>"``
(any nevergrad optimizer, :class:`NevergradOptimizer`). Third-party optimizers subclass
:class:`Optimizer` and are registered with :func:`register` or declared under the
``hand_fit_env.optimizers`` entry-point group.
"""

from __future__ import annotations

from functools import partial

from optimizers.base import (
    ENTRY_POINT_GROUP,
    Optimizer,
    OptimizerError,
    available,
    families,
    is_known,
    make,
    register,
    register_family,
    track,
)
from optimizers.cma_es import CMAES
from optimizers.nevergrad_family import NevergradOptimizer
from optimizers.pf import ParticleFilter
from optimizers.pso import GaussianPSO
from optimizers.psopf import ImprovedPSOPF
from optimizers.refined import RefinedPSOPF
from optimizers.results import TrackResult

_BUILT_IN = (
    ("pf", ParticleFilter),
    ("pso", GaussianPSO),
    ("psopf", ImprovedPSOPF),
    # ablations of the paper's two improvements
    ("psopf-sa", partial(ImprovedPSOPF, randomisation=False)),
    ("psopf-pr", partial(ImprovedPSOPF, annealing=False)),
    ("psopf-plain", partial(ImprovedPSOPF, annealing=False, randomisation=False)),
    # ours, beyond the paper
    ("psopf-refine", RefinedPSOPF),
    # general-purpose baselines (the [baselines] extra)
    ("cma", CMAES),
)
for _name, _factory in _BUILT_IN:
    if _name not in available():
        register(_name, _factory)
if "ng" not in families():
    register_family("ng", NevergradOptimizer, "any nevergrad optimizer by its registry name, e.g. ng:NGOpt, "
                    "ng:TwoPointsDE (the [baselines] extra)")

__all__ = [
    "CMAES",
    "ENTRY_POINT_GROUP",
    "GaussianPSO",
    "ImprovedPSOPF",
    "NevergradOptimizer",
    "Optimizer",
    "OptimizerError",
    "ParticleFilter",
    "RefinedPSOPF",
    "TrackResult",
    "available",
    "families",
    "is_known",
    "make",
    "register",
    "register_family",
    "track",
]
