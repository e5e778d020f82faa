"""Search methods for hand tracking behind one ask/tell protocol.

Built in: ``"pf"`` (SIR particle filter), ``"pso"`` (Gaussian PSO tracker),
``"psopf"`` (the paper's improved PSOPF), and its ablations ``"psopf-sa"``
(annealing only), ``"psopf-pr"`` (partial randomisation only) and
``"psopf-plain"`` (neither: plain PSOPF); and ours, beyond the paper,
``"psopf-refine"`` (:class:`RefinedPSOPF`: the improved PSOPF on part of each frame's budget,
with two elite particles started at the previous estimate and at its constant-velocity
extrapolation, then a per-DOF parabolic pattern search around the best pose with the rest) and
``"psopf-es"`` (:class:`ESRefinedPSOPF`: the swarm on 40 % of the budget, then a diagonal evolution
strategy, then the parabolic search on the last quarter), and ``"psopf-map"`` (``psopf-es`` in a
:class:`MotionPrior` with the motion prior and the DIP-PIP coupling term: a MAP tracker).
General-purpose baselines from libraries (the ``[baselines]`` extra): ``"cma"`` (pycma's
CMA-ES, :class:`CMAES`) and ``"ng:<name>"`` (any nevergrad optimizer,
:class:`NevergradOptimizer`). Third-party optimizers subclass :class:`Optimizer` and are
registered with :func:`register` or declared under the ``hand_fit_env.optimizers``
entry-point group.

Modules, one job each: :mod:`optimizers.protocol` (the ask/tell protocol, :class:`SearchSpace`,
:class:`OptimizerError`), :mod:`optimizers.registry` (names -> factories, one
:class:`~optimizers.registry.OptimizerSpec` per name), :mod:`optimizers.tracking` (:func:`track`,
the loop), :mod:`optimizers.results` (:class:`TrackResult`), :mod:`optimizers.common` (pieces the
methods share), and one module per method. :func:`track` logs per-frame lines on the
``optimizers`` logger at INFO.
"""

from __future__ import annotations

import logging
from functools import partial

from optimizers.cma_es import CMAES
from optimizers.motion_prior import MotionPrior, with_motion_prior
from optimizers.nevergrad_family import NevergradOptimizer
from optimizers.pf import ParticleFilter
from optimizers.protocol import Optimizer, OptimizerError, SearchSpace
from optimizers.pso import GaussianPSO
from optimizers.psopf import ImprovedPSOPF
from optimizers.refined import RefinedPSOPF
from optimizers.refined_es import ESRefinedPSOPF
from optimizers.registry import (
    ENTRY_POINT_GROUP,
    PluginLoadError,
    available,
    describe,
    families,
    is_known,
    make,
    origin,
    register,
    register_family,
    unregister,
)
from optimizers.results import TrackResult
from optimizers.tracking import check_budget, track

logging.getLogger(__name__).addHandler(logging.NullHandler())  # a library's logger: the application shows it

_BUILT_IN = (
    ("pf", ParticleFilter, "the paper's baseline, a SIR particle filter (sections 4.1 and 5, eq. 2)"),
    ("pso", GaussianPSO, "the paper's Gaussian PSO tracker (section 4.2, eq. 3-4)"),
    ("psopf", ImprovedPSOPF, "the paper's improved PSOPF: annealing and partial randomisation (section 4.3)"),
    # ablations of the paper's two improvements
    ("psopf-sa", partial(ImprovedPSOPF, randomisation=False),
     "ablation: improved PSOPF with simulated annealing (eq. 6) only, no partial randomisation"),
    ("psopf-pr", partial(ImprovedPSOPF, annealing=False),
     "ablation: improved PSOPF with partial randomisation (eq. 7) only, no annealing"),
    ("psopf-plain", partial(ImprovedPSOPF, annealing=False, randomisation=False),
     "ablation: plain PSOPF, neither annealing nor partial randomisation (section 4.3)"),
    # ours, beyond the paper
    ("psopf-refine", RefinedPSOPF,
     "ours: improved PSOPF with two elite particles, then per-DOF parabolic pattern search"),
    ("psopf-es", ESRefinedPSOPF,
     "ours: improved PSOPF with two elite particles, a diagonal evolution strategy, then a parabolic polish"),
    ("psopf-map", partial(with_motion_prior, "psopf-es", prior_coupling=0.3),
     "ours: psopf-es minimising E plus a motion prior and a DIP-PIP coupling prior (a MAP tracker; prior_* params)"),
    # general-purpose baselines (the [baselines] extra)
    ("cma", CMAES, "pycma's CMA-ES, restarted each frame at the previous estimate (the [baselines] extra)"),
)
for _name, _factory, _description in _BUILT_IN:
    if _name not in available():
        register(_name, _factory, description=_description)
if "ng" not in families():
    register_family("ng", NevergradOptimizer, "any nevergrad optimizer by its registry name, e.g. ng:NGOpt, "
                    "ng:TwoPointsDE (the [baselines] extra)")
if "prior" not in families():
    register_family("prior", with_motion_prior, "ours: any method minimising E plus a robust motion prior towards "
                    "the previous estimate (and with prior_coupling= a DIP-PIP coupling prior), e.g. prior:psopf-es, "
                    "prior:cma (prior_weight= etc.)")

__all__ = [
    "CMAES",
    "ESRefinedPSOPF",
    "ENTRY_POINT_GROUP",
    "GaussianPSO",
    "ImprovedPSOPF",
    "MotionPrior",
    "NevergradOptimizer",
    "Optimizer",
    "OptimizerError",
    "ParticleFilter",
    "PluginLoadError",
    "RefinedPSOPF",
    "SearchSpace",
    "TrackResult",
    "available",
    "check_budget",
    "describe",
    "families",
    "is_known",
    "make",
    "origin",
    "register",
    "register_family",
    "track",
    "unregister",
]
