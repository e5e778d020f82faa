"""Ours, beyond the paper: a motion prior on any ask/tell method (a MAP tracker), ``"prior:<name>"``.

Under sensor noise the matching error of eq. (1) is flat near the true pose: poses several degrees apart
score within the noise's own fluctuation of each other (docs/results/noise-diagnosis.md), so the pose with the
lowest ``E`` jitters from frame to frame. :class:`MotionPrior` has the method it wraps minimise

    ``E(x) + weight * mean_j rho(((x_j - c_j) / Sigma_j)^2)``

instead, where ``c`` is the damped extrapolation ``x_{t-1} + velocity (x_{t-1} - x_{t-2})`` of the last two
estimates (clipped into the bounds): the previous estimate itself with ``velocity=0``, the constant-velocity
``2 x_{t-1} - x_{t-2}`` with ``velocity=1``, 0.6 by default; ``Sigma`` the frame-transition standard
deviations of :mod:`optimizers.common` (those of the swarms, the paper's ``Sigma`` of section 4), and
``rho(s) = log(1 + s)`` (``robust=True``, a Cauchy prior whose pull stops growing for large moves, so a
fast motion is held back less than by a Gaussian prior) or ``rho(s) = s`` (a Gaussian prior). Centred on
the previous estimate, it holds back joints that move steadily while the depth barely constrains them
(docs/results/benchmark.md: crossing-fingers); the damped centre holds them back less. ``weight`` is in units of
``E``: a pose ``Sigma`` away in every DOF costs ``weight * log 2`` (robust) or ``weight``. The first
frame of a sequence has no motion prior.

An optional anatomical term (``coupling > 0``, every frame including the first) pulls each finger's distal
joint towards ``ratio`` times its middle joint, the coupling of the DIP to the PIP flexion observed in human
hands (``theta_DIP ~ 2/3 theta_PIP``; Lee & Kunii 1995, Rijpkema & Girard 1991): it adds
``coupling * mean_f rho(((x_DIP,f - ratio x_PIP,f) / coupling_sigma)^2)`` over the fingers ``f`` whose
``<f>_dip_flex`` and ``<f>_pip_flex`` DOF the search space names, ``rho`` as above. The distal joints are the
ones the depth sees least (short segments), and under noise the ones the search gets most wrong.

The environment still scores every hypothesis; the wrapped method is told the penalised values, so its
estimate is the pose it found with the lowest penalised value. The results record the estimate's ``E`` as
the environment scores it (without the prior). Where the tracker searches a recording's first frame in
several rounds, each round after the first is centred on the previous round's estimate, as the swarms'
elite particles are.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from optimizers.checks import number
from optimizers.common import check_sigma_argument, check_told, constant_velocity, resolve_sigma
from optimizers.protocol import Optimizer, SearchSpace
from optimizers.registry import make


class MotionPrior(Optimizer):
    """``inner`` searching the matching error plus a motion prior (module docstring).

    Args:
        inner: any ask/tell optimizer; it is started, asked and told through this wrapper only.
        weight: the prior's weight (units of ``E``, >= 0; 0: ``inner`` unchanged).
        velocity: the fraction of the last frame's change the prior's centre moves on by, in [0, 1]: 0 (or
            ``False``) the last estimate, 1 (or ``True``) the constant-velocity extrapolation of the last two.
        robust: Cauchy ``log(1 + s)`` (else Gaussian ``s``) of the squared normalised move ``s``.
        sigma: ``Sigma`` ``(D,)`` or a scalar, the prior's scale per DOF (default: the swarms').
        smoothing: ``a`` in [0, 1): the change the centre moves on by is the exponential average
            ``u_t = a u_{t-1} + (1 - a) (x_t - x_{t-1})`` of the frames' changes (started at the first
            change), ``c = x_{t-1} + velocity u``; 0 (the default): the last change alone.
        coupling: the anatomical term's weight (units of ``E``, >= 0; 0, the default: none).
        coupling_ratio: ``theta_DIP / theta_PIP`` the term pulls towards (default 2/3), in [0, 2].
        coupling_sigma: its scale in degrees (> 0).
    """

    def __init__(self, inner: Optimizer, weight: float = 0.3, velocity: float = 0.6, robust: bool = True,
                 sigma: Any = None, smoothing: float = 0.0, coupling: float = 0.0, coupling_ratio: float = 2 / 3,
                 coupling_sigma: float = 20.0) -> None:
        if not isinstance(inner, Optimizer):
            raise TypeError(f"inner must be an Optimizer, got {type(inner).__name__}")
        self.inner = inner
        self.weight = number("weight", weight, 0)
        self.velocity = float(velocity) if isinstance(velocity, bool) else number("velocity", velocity, 0, 1)
        self.robust = bool(robust)
        self.smoothing = number("smoothing", smoothing, 0, 1, exclusive_maximum=True)
        self.coupling = number("coupling", coupling, 0)
        self.coupling_ratio = number("coupling_ratio", coupling_ratio, 0, 2)
        self.coupling_sigma = number("coupling_sigma", coupling_sigma, 0, exclusive_minimum=True)
        check_sigma_argument(sigma)
        self.sigma = sigma

    def params(self) -> dict[str, Any]:
        return self.inner.params() | {"prior_weight": self.weight, "prior_velocity": self.velocity,
                                      "prior_robust": self.robust, "prior_smoothing": self.smoothing,
                                      "prior_coupling": self.coupling, "prior_coupling_ratio": self.coupling_ratio,
                                      "prior_coupling_sigma": self.coupling_sigma,
                                      "prior_sigma": None if self.sigma is None else np.asarray(self.sigma).tolist()}

    def start(self, space: SearchSpace, initial_pose: np.ndarray, budget: int, rng: np.random.Generator) -> None:
        self._sigma = resolve_sigma(self.sigma, space.dim, space.finger_dofs)
        if np.any(self._sigma <= 0):
            raise ValueError(f"the prior's sigma must be > 0 in every DOF, got {self._sigma.tolist()}")
        self._lower, self._upper = space.lower, space.upper
        self._dip, self._pip = coupled_joints(space.dof_names)
        if self.coupling > 0 and self._dip.size == 0:
            raise ValueError("coupling > 0 needs DOF named <finger>_dip_flex and <finger>_pip_flex in the search "
                             f"space; it has {list(space.dof_names)}")
        self._estimates: list[np.ndarray] = []  # the last two frames' estimates, oldest first
        self._change: np.ndarray | None = None  # u of the smoothing (with smoothing > 0)
        self._searched = False
        self._centre: np.ndarray | None = None
        self.inner.start(space, initial_pose, budget, rng)

    def begin_frame(self) -> None:
        if self._searched:
            self._estimates = (self._estimates + [np.asarray(self.inner.estimate(), np.float64).copy()])[-2:]
            if self.smoothing > 0 and len(self._estimates) == 2:
                change = self._estimates[1] - self._estimates[0]
                self._change = change if self._change is None else (
                    self.smoothing * self._change + (1 - self.smoothing) * change)
        self._searched = True
        self._centre = self._prior_centre()
        self.inner.begin_frame()

    def _prior_centre(self) -> np.ndarray | None:
        """``c`` of the module docstring ``(D,)``, or ``None`` before the first estimate."""
        if not self._estimates:
            return None
        last = self._estimates[-1]
        if self.velocity == 0 or len(self._estimates) < 2:
            return last
        before = last - self._change if self.smoothing > 0 else self._estimates[0]  # last - before: the change
        return constant_velocity(last, before, self._lower, self._upper, self.velocity)

    def penalty(self, poses: np.ndarray) -> np.ndarray:
        """``(k,)`` the prior's terms for ``(k, D)`` poses this frame (the motion term is 0 on the first frame)."""
        poses = np.asarray(poses, np.float64)
        total = np.zeros(poses.shape[0])
        if self._centre is not None and self.weight > 0:
            total += self.weight * np.mean(self._rho(((poses - self._centre) / self._sigma) ** 2), axis=1)
        if self.coupling > 0:
            offsets = (poses[:, self._dip] - self.coupling_ratio * poses[:, self._pip]) / self.coupling_sigma
            total += self.coupling * np.mean(self._rho(offsets ** 2), axis=1)
        return total

    def _rho(self, squared: np.ndarray) -> np.ndarray:
        return np.log1p(squared) if self.robust else squared

    def ask(self) -> np.ndarray:
        poses = self.inner.ask()
        self._asked = np.array(poses, dtype=np.float64)
        return poses

    def tell(self, errors: np.ndarray) -> None:
        errors = check_told(errors, self._asked.shape[0])
        self.inner.tell(errors + self.penalty(self._asked))

    def frame_done(self) -> bool:
        return self.inner.frame_done()

    def estimate(self) -> np.ndarray:
        return self.inner.estimate()


def coupled_joints(dof_names: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
    """Indices ``(dip, pip)`` ``(F,)`` of the fingers that have both a ``<f>_dip_flex`` and a ``<f>_pip_flex`` DOF
    in ``dof_names``, in the order of their DIP."""
    pairs = [(k, dof_names.index(name.replace("_dip_flex", "_pip_flex"))) for k, name in enumerate(dof_names)
             if name.endswith("_dip_flex") and name.replace("_dip_flex", "_pip_flex") in dof_names]
    return np.array([d for d, _ in pairs], np.int64), np.array([p for _, p in pairs], np.int64)


def with_motion_prior(member: str, prior_weight: float = 0.3, prior_velocity: float = 0.6, prior_robust: bool = True,
                      prior_sigma: Any = None, prior_smoothing: float = 0.0, prior_coupling: float = 0.0,
                      prior_coupling_ratio: float = 2 / 3, prior_coupling_sigma: float = 20.0,
                      **params: Any) -> MotionPrior:
    """The family ``"prior:<member>"``: the method ``member`` (made with ``params``) in a :class:`MotionPrior` of
    ``prior_weight``, ``prior_velocity``, ``prior_robust``, ``prior_sigma``, ``prior_smoothing`` and the
    ``prior_coupling*`` arguments (``coupling*``). The defaults
    were chosen with ``psopf-es`` on the tuning seeds (docs/results/benchmark.md)."""
    return MotionPrior(make(member, **params), weight=prior_weight, velocity=prior_velocity, robust=prior_robust,
                       sigma=prior_sigma, smoothing=prior_smoothing, coupling=prior_coupling,
                       coupling_ratio=prior_coupling_ratio, coupling_sigma=prior_coupling_sigma)
