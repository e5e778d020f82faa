"""Ours, beyond the paper: the improved PSOPF with elites, an evolution strategy, then a parabolic polish.

:class:`~optimizers.refined.RefinedPSOPF`'s per-DOF parabolas fit three values each; sensor noise makes the
matching error rugged at that scale, and on the noisy sequences the parabolic refinement gains almost nothing
(docs/results/noise-diagnosis.md). :class:`ESRefinedPSOPF` splits each frame's budget in three:

1. the swarm (``swarm_share``): the paper's improved PSOPF (section 4.3) with the two elite particles of
   :class:`~optimizers.refined.RefinedPSOPF`;
2. a diagonal ``(mu/mu_w, lambda)`` evolution strategy around the swarm's best pose, which ranks a
   population instead of fitting values:

   - each generation samples ``popsize`` poses ``m + sigma * z`` (``z ~ N(0, I)``, per-DOF ``sigma``, clipped
     into the bounds) around the mean ``m``, which starts at the swarm's best pose with
     ``sigma = es_step * Sigma``;
   - the better half, weighted by rank (``w_i ~ log(mu + 1/2) - log i``), moves the mean:
     ``m += sigma * sum w_i z_i``;
   - each DOF's ``sigma`` is multiplied by ``exp(0.3 (s_j - 1))``, ``s_j`` the weighted RMS of the selected
     ``z`` in DOF ``j`` (selected steps wider than the samples widen the DOF, narrower ones narrow it), and
     every ``sigma`` by ``exp(0.2 (|sum w_i z_i| sqrt(mu_eff / D) - 1))`` (a long mean step widens all),
     kept within ``[0.01, 2] Sigma``; a generation cut short only counts for the best pose. (Under neutral
     selection ``s_j`` averages about 0.95 for ``mu = 8``, so a DOF that does not affect the ranking
     narrows by about 1.5 % per generation; the rule was measured as it is);

3. about the last ``polish_share`` of the budget (it starts once that much is left, so up to ``popsize - 1``
   evaluations fewer): :class:`~optimizers.refined.RefinedPSOPF`'s per-DOF parabolic
   refinement from the best pose so far (steps from ``initial_step * Sigma``), which settles the fine
   digits where the error is smooth (clean data), and where it is not, costs little.

Every hypothesis is scored by the environment and counts against the budget. The estimate is the best pose
scored in the frame.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from optimizers.checks import integer, number, positive_number
from optimizers.common import check_told
from optimizers.refined import RefinedPSOPF

#: learning rates of the per-DOF and the global step adaptation (see the module docstring)
DOF_STEP_RATE, GLOBAL_STEP_RATE = 0.3, 0.2
#: the steps stay within these multiples of Sigma
STEP_LIMITS = (0.01, 2.0)


class ESRefinedPSOPF(RefinedPSOPF):
    """Improved PSOPF with two elite particles, a diagonal evolution strategy, then RefinedPSOPF's parabolic
    refinement as a polish (ours, not the paper's).

    Args:
        popsize: poses per generation of the evolution strategy (>= 4; the better half recombines).
        es_step: its steps start at ``es_step * Sigma`` per DOF.
        swarm_share: fraction of the per-frame budget for the swarm (whole iterations of ``particles``).
        polish_share: fraction of the per-frame budget for the final parabolic refinement (0: none);
            the evolution strategy gets what the swarm and the polish leave.
        **refined: as for :class:`~optimizers.refined.RefinedPSOPF` (elitism, velocity_elite,
            ``initial_step`` of the polish, the paper's parameters).

    The defaults were chosen by trying (``swarm_share`` 1/3, 0.4, 1/2; ``es_step`` 0.25, 0.5; ``polish_share``
    0, 0.15, 0.25, 1/3) on seeds 100 and 101 of the first 60 frames of paper-synthetic, wrist-turn,
    fast-motion-noisy and wrist-turn-noisy, not on the seeds the benchmark reports (0 onwards). Those frames
    are the whole of wrist-turn (60) and fast-motion (51), whose motion does not depend on the seed: only
    paper-synthetic(-noisy) past frame 60 and crossing-fingers(-noisy) took no part in the choice.
    """

    def __init__(self, popsize: int = 16, es_step: float = 0.5, swarm_share: float = 0.4, polish_share: float = 0.25,
                 **refined: Any) -> None:
        super().__init__(swarm_share=swarm_share, **refined)
        self.popsize = integer("popsize", popsize, 4, whole_floats=True)
        self.es_step = positive_number("es_step", es_step)
        self.polish_share = number("polish_share", polish_share, 0, 1, exclusive_maximum=True)
        if self.swarm_share + self.polish_share > 1:
            raise ValueError(f"swarm_share + polish_share must be at most 1, got {self.swarm_share} + "
                             f"{self.polish_share}")

    def params(self) -> dict[str, Any]:
        return super().params() | {"popsize": self.popsize, "es_step": self.es_step,
                                   "polish_share": self.polish_share}

    def begin_frame(self) -> None:
        super().begin_frame()
        self._polishing = False

    def _start_polish(self) -> None:
        """From the evolution strategy to the parabolic refinement once ``polish_share`` of the budget is left."""
        if self._refining and not self._polishing and self._left <= int(self.polish_share * self._frame_budget()):
            self._polishing = True
            self._centre, self._centre_err = self._g.copy(), self._g_err
            self._step = self.initial_step * self._sigma.copy()
            self._probing = True

    def ask(self) -> np.ndarray:
        self._start_polish()
        if self._polishing:
            return RefinedPSOPF.ask(self)
        if not self._refining:
            return super().ask()
        count = min(self.popsize, self._left)
        self._z = self._rng.standard_normal((count, self._lower.shape[0]))
        self._asked = np.clip(self._mean + self._z * self._es_sigma, self._lower, self._upper)
        return self._asked.copy()

    def tell(self, errors: np.ndarray) -> None:
        if self._polishing:
            RefinedPSOPF.tell(self, errors)
            return
        if not self._refining:
            super().tell(errors)
            if self._refining:  # the swarm's last iteration: the strategy starts at its best pose
                self._mean = self._g.copy()
                self._es_sigma = self.es_step * self._sigma
            return
        errors = check_told(errors, self._asked.shape[0])
        self._left -= errors.shape[0]
        best = int(np.argmin(errors))
        if errors[best] < self._g_err:
            self._g, self._g_err = self._asked[best].copy(), float(errors[best])
        if errors.shape[0] == self.popsize:
            self._recombine(errors)

    def _recombine(self, errors: np.ndarray) -> None:
        """The mean and the steps after one whole generation (module docstring)."""
        mu = self.popsize // 2
        chosen = np.argsort(errors, kind="stable")[:mu]
        weights = np.log(mu + 0.5) - np.log(np.arange(1, mu + 1))
        weights /= weights.sum()
        mu_eff = 1.0 / np.sum(weights**2)
        step = weights @ self._z[chosen]
        self._mean = np.clip(self._mean + self._es_sigma * step, self._lower, self._upper)
        spread = np.sqrt(weights @ self._z[chosen] ** 2)
        length = np.linalg.norm(step) * np.sqrt(mu_eff / step.shape[0])
        self._es_sigma = self._es_sigma * np.exp(DOF_STEP_RATE * (spread - 1.0) + GLOBAL_STEP_RATE * (length - 1.0))
        self._es_sigma = np.clip(self._es_sigma, STEP_LIMITS[0] * self._sigma, STEP_LIMITS[1] * self._sigma)
