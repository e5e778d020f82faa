"""Experiments on our problems for nevergrad's own benchmark runner (an ``--imports`` file of
``python -m nevergrad.benchmark``):

    python -m nevergrad.benchmark handfit_frames --imports scripts/nevergrad_benchmark.py --seed 1 \\
        --repetitions 2 --plot docs/results/nevergrad-frames
    python -m nevergrad.benchmark handfit_sequence --imports scripts/nevergrad_benchmark.py --seed 1 --plot

``handfit_frames``: four single-frame instances (``hand_fit_env.problems``: frames of ``fast-motion-noisy`` and
``crossing-fingers-noisy``, from the perturbed start), ``handfit_sequence``: three consecutive frames of
``wrist-turn-noisy`` tracked offline as one 78-dimensional problem
(``hand_fit_env.nevergrad_problems.SequenceExperiment``); each with the optimisers of :data:`OPTIMIZERS` at the
budgets given. nevergrad writes ``<experiment>.csv`` (one row per run: optimiser, budget, the function's
descriptors, loss = the best ``E`` found, elapsed time) and, with ``--plot``, its regret-against-budget
("xpresults") and win-rate ("fight") plots. Needs ``nevergrad.benchmark`` importable (docs/problems.md).
"""

from __future__ import annotations

import itertools
from collections.abc import Iterator

from nevergrad.benchmark import registry
from nevergrad.benchmark.xpbase import Experiment, create_seed_generator

from hand_fit_env.nevergrad_problems import FrameExperiment, SequenceExperiment

#: nevergrad's names: its wizard, CMA-ES, PSO, differential evolution, a (1+1) strategy and random search
OPTIMIZERS = ("NGOpt", "CMA", "PSO", "TwoPointsDE", "OnePlusOne", "RandomSearch")
FRAME_INSTANCES = (("fast-motion-noisy", 17), ("fast-motion-noisy", 34),
                   ("crossing-fingers-noisy", 20), ("crossing-fingers-noisy", 39))
FRAME_BUDGETS = (100, 300, 1000)
SEQUENCE_BUDGETS = (300, 1000, 3000)


def _plain(seed: object) -> int | None:
    """nevergrad 1.0.12's seed generator yields ``numpy.uint32``, which Python 3.11's ``random.seed`` refuses."""
    return None if seed is None else int(seed)


@registry.register
def handfit_frames(seed: int | None = None) -> Iterator[Experiment]:
    """Four frames from a perturbed start, six optimisers, budgets 100-1000."""
    seeds = create_seed_generator(seed)
    for (sequence, frame), budget, name in itertools.product(FRAME_INSTANCES, FRAME_BUDGETS, OPTIMIZERS):
        function = FrameExperiment(sequence, frame, "perturbed", seed=0, budget=budget)
        yield Experiment(function, name, budget=budget, num_workers=1, seed=_plain(next(seeds)))


@registry.register
def handfit_sequence(seed: int | None = None) -> Iterator[Experiment]:
    """Frames 10-12 of wrist-turn-noisy as one problem, six optimisers, budgets 300-3000."""
    seeds = create_seed_generator(seed)
    for budget, name in itertools.product(SEQUENCE_BUDGETS, OPTIMIZERS):
        function = SequenceExperiment("wrist-turn-noisy", first=10, frames=3, seed=0, budget=budget)
        yield Experiment(function, name, budget=budget, num_workers=1, seed=_plain(next(seeds)))
