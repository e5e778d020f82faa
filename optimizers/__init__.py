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

The package stands alone: it needs numpy (and the baselines' optional libraries) and imports nothing of
``hand_fit_env``. ``import optimizers`` loads the protocol, the registry and the loop only; a method's module
is imported when it is first made or named (``optimizers.ImprovedPSOPF``).

Modules, one job each: :mod:`optimizers.protocol` (the ask/tell protocol, :class:`SearchSpace`,
:class:`OptimizerError`), :mod:`optimizers.registry` (names -> factories, one
:class:`~optimizers.registry.OptimizerSpec` per name), :mod:`optimizers.builtins` (the built-in names),
:mod:`optimizers.tracking` (:func:`track`, the loop over any :class:`TrackedEnv`; ``hand_fit_env.track`` runs
it on a hand environment), :mod:`optimizers.checks` (argument checks), :mod:`optimizers.common` (pieces the
methods share), and one module per method. :func:`track` logs per-frame lines on the ``optimizers`` logger at
INFO.
"""

from __future__ import annotations

import importlib
import logging
from typing import Any

from optimizers.builtins import register_built_in
from optimizers.protocol import Optimizer, OptimizerError, SearchSpace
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
from optimizers.tracking import LossTest, TrackedEnv, TrackInterrupted, TrackRecord, check_budget, track

logging.getLogger(__name__).addHandler(logging.NullHandler())  # a library's logger: the application shows it

register_built_in()

#: the methods' classes, imported from their modules on first use (PEP 562)
_METHODS = {
    "CMAES": "optimizers.cma_es",
    "ESRefinedPSOPF": "optimizers.refined_es",
    "GaussianPSO": "optimizers.pso",
    "ImprovedPSOPF": "optimizers.psopf",
    "MotionPrior": "optimizers.motion_prior",
    "NevergradOptimizer": "optimizers.nevergrad_family",
    "ParticleFilter": "optimizers.pf",
    "RefinedPSOPF": "optimizers.refined",
    "with_motion_prior": "optimizers.motion_prior",
}


def __getattr__(name: str) -> Any:
    if name in _METHODS:
        return getattr(importlib.import_module(_METHODS[name]), name)
    raise AttributeError(f"module 'optimizers' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_METHODS))


__all__ = [
    "CMAES",
    "ESRefinedPSOPF",
    "ENTRY_POINT_GROUP",
    "GaussianPSO",
    "LossTest",
    "ImprovedPSOPF",
    "MotionPrior",
    "NevergradOptimizer",
    "Optimizer",
    "OptimizerError",
    "ParticleFilter",
    "PluginLoadError",
    "RefinedPSOPF",
    "SearchSpace",
    "TrackRecord",
    "TrackedEnv",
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
    "TrackInterrupted",
    "unregister",
    "with_motion_prior",
]
