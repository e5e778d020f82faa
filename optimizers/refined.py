"""Ours, beyond the paper: the improved PSOPF with two elite particles, then a local refinement of its best pose.

The paper's swarm (Li & Zhou 2014, section 4) finds the basin of the right pose, but
within 1800 evaluations it leaves the distal finger joints, to which the matching
error barely responds, several degrees off, and the global pose compensates for them.
:class:`RefinedPSOPF` spends the first part of each frame's budget on the paper's
improved PSOPF and the rest on a derivative-free local search around the best pose
found. Two particles of each frame's swarm start at poses the tracker already has:
the previous frame's estimate (elitism, so the swarm never starts worse than where it
was) and its constant-velocity extrapolation ``2 x_{t-1} - x_{t-2}`` (clipped into the
bounds); the other particles start as in eq. (5). The local search:

- one round probes every DOF at ``c +- s_j`` (``2 D`` hypotheses in one batch);
- per DOF, a parabola through ``E(c - s_j), E(c), E(c + s_j)`` gives a step (its
  minimum where it is convex, clipped to ``2 s_j``; otherwise towards the better
  probe); all the steps together, and half of them, are scored as two more hypotheses;
- the best hypothesis seen becomes the new centre; a DOF whose probes did not improve
  on the centre halves its step, one that did grows it by half (capped at ``4 Sigma``).

Every hypothesis is scored by the environment and counts against the budget; the
method sees only ``E`` values. The estimate is the best pose scored in the frame.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from optimizers.checks import number, positive_number
from optimizers.common import check_told, constant_velocity
from optimizers.protocol import SearchSpace
from optimizers.psopf import ImprovedPSOPF


class RefinedPSOPF(ImprovedPSOPF):
    """Improved PSOPF with two elite particles, then per-DOF parabolic pattern search (ours, not the paper's).

    Args:
        swarm_share: fraction of the per-frame budget for the swarm (whole iterations of
            ``particles``); the rest goes to the refinement. Default 2/3.
        elitism: start one particle of each frame at the previous estimate.
        velocity_elite: start another at the previous estimate moved on by the last frame's
            change (constant velocity).
        initial_step: refinement steps start at ``initial_step * Sigma`` per DOF (0.25: of the
            values tried on paper-synthetic, 0.25, 0.5, 1 and 2, the one with the lowest mean ``E``).
        **psopf: the paper's parameters, as for :class:`~optimizers.psopf.ImprovedPSOPF`.
    """

    def __init__(self, swarm_share: float = 2.0 / 3.0, elitism: bool = True, initial_step: float = 0.25,
                 velocity_elite: bool = True, **psopf: Any) -> None:
        if psopf.get("iterations") is not None:
            raise ValueError("RefinedPSOPF sizes the swarm from the budget and swarm_share; do not pass iterations")
        super().__init__(**psopf)
        self.swarm_share = number("swarm_share", swarm_share, 0, 1, exclusive_minimum=True)
        self.elitism = bool(elitism)
        self.velocity_elite = bool(velocity_elite)
        self.initial_step = positive_number("initial_step", initial_step)

    def params(self) -> dict[str, Any]:
        return super().params() | {"swarm_share": self.swarm_share, "elitism": self.elitism,
                                   "velocity_elite": self.velocity_elite,
                                   "initial_step": self.initial_step, "budget": self._frame_budget()}

    def _frame_budget(self) -> int:
        return 1800 if self._budget is None else self._budget

    def _resolved_iterations(self) -> int:
        budget = self._frame_budget()
        if budget < self.particles:
            raise ValueError(f"a budget of {budget} evaluations per frame is less than one iteration of "
                             f"{self.particles} particles; use fewer particles or a larger budget")
        return max(1, int(budget * self.swarm_share) // self.particles)

    def start(self, space: SearchSpace, initial_pose: np.ndarray, budget: int, rng: np.random.Generator) -> None:
        super().start(space, initial_pose, budget, rng)
        self._max_step = 4.0 * self._sigma
        self._before = self._g.copy()  # the estimate two frames back
        self._last = self._g.copy()

    def begin_frame(self) -> None:
        super().begin_frame()
        self._left = self._frame_budget() - self._iterations * self.particles
        self._refining = False
        self._probing = True

    def initial_positions(self) -> np.ndarray:
        x = super().initial_positions()
        self._before, self._last = self._last, self._g.copy()
        row = 0
        if self.elitism:
            x[row] = self._g  # still the previous frame's estimate (or the initial pose)
            row += 1
        if self.velocity_elite and row < x.shape[0]:
            x[row] = constant_velocity(self._last, self._before, self._lower, self._upper)
        return x

    # the refinement phase after the swarm's iterations --------------------------------------------
    def ask(self) -> np.ndarray:
        if not self._refining:
            return super().ask()
        if self._probing:
            # every DOF, or where the budget runs short those with the largest steps (relative to Sigma)
            count = min(self._lower.shape[0], self._left // 2)
            relative = self._step / np.maximum(self._sigma, 1e-12)
            self._dofs = np.argsort(-relative, kind="stable")[:max(count, 1)]
            if count == 0:  # one evaluation left: a single probe, c + s of the largest step
                offsets = np.zeros((1, self._lower.shape[0]))
                offsets[0, self._dofs[0]] = self._step[self._dofs[0]]
            else:
                offsets = np.zeros((2 * count, self._lower.shape[0]))
                offsets[np.arange(count), self._dofs] = -self._step[self._dofs]
                offsets[count + np.arange(count), self._dofs] = self._step[self._dofs]
            self._asked = np.clip(self._centre + offsets, self._lower, self._upper)
        else:
            moves = np.stack([self._move_by, 0.5 * self._move_by])
            self._asked = np.clip(self._centre + moves, self._lower, self._upper)
            self._asked = self._asked[: self._left]
        return self._asked.copy()

    def tell(self, errors: np.ndarray) -> None:
        if not self._refining:
            super().tell(errors)  # the swarm; its last iteration resamples the seeds of the next frame
            if self._k >= self._iterations:
                self._centre, self._centre_err = self._g.copy(), self._g_err
                self._step = self.initial_step * self._sigma.copy()
                self._refining = True
            return
        errors = check_told(errors, self._asked.shape[0])
        self._left -= errors.shape[0]
        if self._probing and errors.shape[0] > 1:
            self._plan_move(errors)
        self._take_best(errors)
        self._probing = not self._probing

    def _plan_move(self, errors: np.ndarray) -> None:
        """Per probed DOF, the parabola's step; steps grow where a probe improved and shrink elsewhere."""
        count = self._dofs.shape[0]
        minus, plus, centre = errors[:count], errors[count:], self._centre_err
        s = self._step[self._dofs]
        curvature = plus + minus - 2.0 * centre
        with np.errstate(divide="ignore", invalid="ignore"):
            vertex = np.where(curvature > 0, 0.5 * s * (minus - plus) / curvature, 0.0)
        towards_better = np.where(plus < minus, s, -s) * (np.minimum(plus, minus) < centre)
        delta = np.where(curvature > 0, np.clip(vertex, -2.0 * s, 2.0 * s), towards_better)
        self._move_by = np.zeros(self._lower.shape[0])
        self._move_by[self._dofs] = delta
        improved = np.minimum(plus, minus) < centre
        self._step[self._dofs] = np.where(improved, np.minimum(1.5 * s, self._max_step[self._dofs]), 0.5 * s)

    def _take_best(self, errors: np.ndarray) -> None:
        best = int(np.argmin(errors))
        if errors[best] < self._centre_err:
            self._centre, self._centre_err = self._asked[best].copy(), float(errors[best])
        if self._centre_err < self._g_err:
            self._g, self._g_err = self._centre.copy(), self._centre_err

    def frame_done(self) -> bool:
        return self._refining and self._left <= 0
