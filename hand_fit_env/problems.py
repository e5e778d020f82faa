"""Single-frame problems: one frame's matching error ``E`` (the paper's Eq. 1) as a plain function of a pose, for
optimisers that know nothing of tracking (pycma's ``fmin``, nevergrad's ``minimize``, SciPy's ``minimize``).

An instance is (sequence, frame, start, seed): the environment is stepped through the sequence's earlier frames
on their ground truth, so frame ``t`` is observed as a tracker would see it there (segmented and cut at the
previous frame's wrist); the function scores poses ``(D,)`` or ``(N, D)`` (mm, degrees) on it. The start is the
previous frame's truth (``"previous"``, what a tracker starts from) or that moved by a seeded Gaussian step
(``"perturbed"``: :data:`PERTURBATION`), clipped to the pose box. The reference is the truth's pose and its
``E``: a method may go below it (sensor noise, the model's pixels), which is why it is a reference, not the
optimum.

:func:`suite_instances` lists 96 instances: 6 frames of each of the four suite sequences, clean and ``-noisy``
(Kinect v1), each from both starts; seed 0 for the noise and the perturbation.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from optimizers.checks import integer

#: the perturbed start's standard deviation per kind of DOF: global translation (mm), global rotation and finger
#: joints (degrees)
PERTURBATION = {"translation_mm": 10.0, "rotation_deg": 10.0, "finger_deg": 10.0}
STARTS = ("previous", "perturbed")
#: the suite's sequences and frames (6 spread over each, never the first: it has no previous frame)
SUITE_SEQUENCES = ("paper-synthetic", "fast-motion", "wrist-turn", "crossing-fingers")
SUITE_FRAMES_PER_SEQUENCE = 6


@dataclass(frozen=True)
class ProblemInstance:
    """One single-frame problem: ``sequence`` (a suite name), ``frame`` (>= 1), ``start`` (:data:`STARTS`),
    ``seed`` (the sensor noise's and the perturbation's), ``budget`` (evaluations, the paper's 1800 per frame)."""

    sequence: str
    frame: int
    start: str = "previous"
    seed: int = 0
    budget: int = 1800

    def __post_init__(self) -> None:
        integer("frame", self.frame, 1)
        integer("seed", self.seed, 0)
        integer("budget", self.budget, 1)
        if self.start not in STARTS:
            raise ValueError(f"start must be one of {STARTS}, got {self.start!r}")

    @property
    def name(self) -> str:
        """E.g. ``"fast-motion-noisy/f17/perturbed/s0"``."""
        return f"{self.sequence}/f{self.frame}/{self.start}/s{self.seed}"


class FrameProblem:
    """The matching error of one :class:`ProblemInstance` as a plain function; close it when done.

    Attributes:
        dimension: ``D`` (26).
        lower, upper: ``(D,)`` the pose box (mm, degrees).
        start: ``(D,)`` the instance's start.
        reference_pose: ``(D,)`` the frame's ground truth; reference_value: its ``E``.
        budget: the instance's evaluations.
        evaluations: poses scored so far (each pose of a batch counts once).
        dof_names: the ``D`` names.

    ``env_kwargs`` go to ``gym.make("HandFit-v0", ...)`` (default: the ray caster, one thread, 320 x 240, and
    ``out_of_bounds="clip"``: a pose outside the box is scored at its nearest point in it, as most black-box
    optimisers step outside a box now and then; ``"reject"`` makes that an error).
    """

    def __init__(self, instance: ProblemInstance, **env_kwargs: Any) -> None:
        import gymnasium as gym

        import hand_fit_env  # noqa: F401  (registers HandFit-v0)
        from hand_fit_env.camera import Camera

        settings = {"backend": "raycast", "threads": 1, "camera": Camera().scaled(0.5), "out_of_bounds": "clip",
                    **env_kwargs}
        self.instance = instance
        self._env = gym.make("HandFit-v0", sequence=instance.sequence, **settings).unwrapped
        try:
            truth = self._env.sequence.ground_truth
            if truth is None:
                raise ValueError(f"{instance.name}: {instance.sequence} has no ground truth to start from")
            if instance.frame >= len(truth):
                raise ValueError(f"{instance.name}: {instance.sequence} has {len(truth)} frames; frame must be "
                                 f"1..{len(truth) - 1}")
            self._env.reset(seed=instance.seed)
            for t in range(instance.frame):  # observed as a tracker that got every earlier frame right sees it
                self._env.step(truth[t])
            model = self._env.model
            self.dof_names = tuple(model.dof_names)
            self.dimension = model.dim
            self.lower, self.upper = model.lower.copy(), model.upper.copy()
            self.reference_pose = np.array(truth[instance.frame], dtype=np.float64)
            self.start = _start(instance, truth[instance.frame - 1], model)
            self.budget = instance.budget
            self.reference_value = float(self._env.evaluate(self.reference_pose[None, :])[0])
            self.evaluations = 0
        except BaseException:
            self._env.close()
            raise

    def __call__(self, poses: np.ndarray) -> float | np.ndarray:
        """``E`` of one pose ``(D,)`` (a float) or of a batch ``(N, D)`` (``(N,)``); outside the box as the
        ``out_of_bounds`` setting says (clipped by default)."""
        batch = np.asarray(poses, dtype=np.float64)
        one = batch.ndim == 1
        values = self._env.evaluate(batch[None, :] if one else batch)
        self.evaluations += 1 if one else batch.shape[0]
        return float(values[0]) if one else values

    def close(self) -> None:
        """Release the renderer."""
        self._env.close()

    def __enter__(self) -> FrameProblem:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _start(instance: ProblemInstance, previous: np.ndarray, model: Any) -> np.ndarray:
    start = np.array(previous, dtype=np.float64)
    if instance.start == "perturbed":
        rng = np.random.default_rng([instance.seed, instance.frame, 7])
        sigma = np.full(model.dim, PERTURBATION["finger_deg"])
        sigma[model.translation_dofs] = PERTURBATION["translation_mm"]
        rotations = [d for d in model.global_dofs if d not in set(model.translation_dofs.tolist())]
        sigma[rotations] = PERTURBATION["rotation_deg"]
        start = np.clip(start + rng.normal(0.0, sigma), model.lower, model.upper)
    return start


def suite_instances(budget: int = 1800, seed: int = 0) -> list[ProblemInstance]:
    """The suite's 96 instances (module docstring) at ``budget`` and ``seed``."""
    from hand_fit_env.model import HandModel
    from hand_fit_env.sequences import make_sequence

    model = HandModel()
    instances = []
    for name in SUITE_SEQUENCES:
        length = len(make_sequence(name, model))
        frames = np.linspace(1, length - 1, SUITE_FRAMES_PER_SEQUENCE).round().astype(int)
        for sequence in (name, f"{name}-noisy"):
            for frame in frames:
                for start in STARTS:
                    instances.append(ProblemInstance(sequence, int(frame), start, seed, budget))
    return instances
