"""The built-in names of the registry, registered without importing their modules.

Each name's factory is a :class:`~optimizers.registry.LazyFactory`: ``"module:object"`` and fixed arguments,
imported when an optimizer is first made, so ``import optimizers`` loads the protocol,
the registry and the loop only, whatever the methods import (pycma and nevergrad only where they are used).
"""

from __future__ import annotations

from optimizers.registry import LazyFactory, available, families, register, register_family

#: name, factory, description
BUILT_IN = (
    ("pf", LazyFactory("optimizers.pf:ParticleFilter"),
     "the paper's baseline, a SIR particle filter (sections 4.1 and 5, eq. 2)"),
    ("pso", LazyFactory("optimizers.pso:GaussianPSO"), "the paper's Gaussian PSO tracker (section 4.2, eq. 3-4)"),
    ("psopf", LazyFactory("optimizers.psopf:ImprovedPSOPF"),
     "the paper's improved PSOPF: annealing and partial randomisation (section 4.3)"),
    # ablations of the paper's two improvements
    ("psopf-sa", LazyFactory("optimizers.psopf:ImprovedPSOPF", randomisation=False),
     "ablation: improved PSOPF with simulated annealing (eq. 6) only, no partial randomisation"),
    ("psopf-pr", LazyFactory("optimizers.psopf:ImprovedPSOPF", annealing=False),
     "ablation: improved PSOPF with partial randomisation (eq. 7) only, no annealing"),
    ("psopf-plain", LazyFactory("optimizers.psopf:ImprovedPSOPF", annealing=False, randomisation=False),
     "ablation: plain PSOPF, neither annealing nor partial randomisation (section 4.3)"),
    # ours, beyond the paper
    ("psopf-refine", LazyFactory("optimizers.refined:RefinedPSOPF"),
     "ours: improved PSOPF with two elite particles, then per-DOF parabolic pattern search"),
    ("psopf-es", LazyFactory("optimizers.refined_es:ESRefinedPSOPF"),
     "ours: improved PSOPF with two elite particles, a diagonal evolution strategy, then a parabolic polish"),
    ("psopf-map", LazyFactory("optimizers.motion_prior:with_motion_prior", "psopf-es", prior_coupling=0.3),
     "ours: psopf-es minimising E plus a motion prior and a DIP-PIP coupling prior (a MAP tracker; prior_* params)"),
    # general-purpose baselines (the [baselines] extra)
    ("cma", LazyFactory("optimizers.cma_es:CMAES"),
     "pycma's CMA-ES, restarted each frame at the previous estimate (the [baselines] extra)"),
)

#: prefix, factory, description
BUILT_IN_FAMILIES = (
    ("ng", LazyFactory("optimizers.nevergrad_family:NevergradOptimizer"),
     "any nevergrad optimizer by its registry name, e.g. ng:NGOpt, ng:TwoPointsDE (the [baselines] extra)"),
    ("prior", LazyFactory("optimizers.motion_prior:with_motion_prior"),
     "ours: any method minimising E plus a robust motion prior towards a damped extrapolation of its last two "
     "estimates (and with prior_coupling= a DIP-PIP coupling prior), e.g. prior:psopf-es, prior:cma "
     "(prior_weight= etc.)"),
)


def register_built_in() -> None:
    """Register :data:`BUILT_IN` and :data:`BUILT_IN_FAMILIES` where their names are free."""
    for name, factory, description in BUILT_IN:
        if name not in available():
            register(name, factory, description=description)
    for prefix, factory, description in BUILT_IN_FAMILIES:
        if prefix not in families():
            register_family(prefix, factory, description)
