"""A pose from 3-D keypoints: the model's 26 DOF fitted to keypoints in mm (inverse kinematics by least
squares), so that a tracker can start from a dataset's first annotated frame, as the field's trackers do, and
a keypoint sequence can be turned into joint angles.

The fit minimises the sum of squared distances (mm^2) between the model's keypoints
(:meth:`~hand_fit_env.model.HandModel.keypoints`) and the targets over the pose box, by Levenberg-Marquardt
with forward-difference Jacobians, steps projected onto the box. Without a start it first fits the six global
DOF to the palm's points (wrist, MCPs, thumb CMC; all targets where fewer than three of those are given) from
a grid of 27 rotations (the hand's orientation is
the one thing a local search can miss), then all DOF from the best.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import product

import numpy as np

from hand_fit_env.keypoints import keypoint_indices
from hand_fit_env.model import HandModel
from hand_fit_env.shape import HandShape

#: the keypoints whose positions fix the palm (and so the global pose) when they are among the targets
PALM_POINTS = ("wrist", "thumb_tm", "index_mcp", "middle_mcp", "ring_mcp", "little_mcp")
#: the global rotation starts (degrees) tried without a start pose
ROTATION_STARTS = (-120.0, 0.0, 120.0)
#: finite-difference step (mm or degrees)
STEP = 1e-4
#: how often :func:`fit_shape_and_poses` searches every frame's pose again at the shape it found
RESTARTS = 3


@dataclass(frozen=True)
class KeypointFit:
    """A fitted ``pose`` ``(D,)`` (mm, degrees) and ``residual_mm`` ``(K,)``: each target's distance to the
    model's keypoint after the fit; ``iterations`` of the last stage."""

    pose: np.ndarray
    residual_mm: np.ndarray
    iterations: int

    @property
    def mean_residual_mm(self) -> float:
        """The mean distance in mm between the fitted model's keypoints and the targets."""
        return float(np.mean(self.residual_mm))


def fit_pose_to_keypoints(model: HandModel, keypoints_mm: np.ndarray, names: tuple[str, ...] | list[str],
                          start: np.ndarray | None = None, iterations: int = 200) -> KeypointFit:
    """The pose of ``model`` whose keypoints ``names`` lie closest to ``keypoints_mm`` ``(K, 3)`` (mm, camera
    frame: x right, y down, z forward).

    ``start`` ``(D,)``: a pose to start from (the previous frame's fit, in a sequence); without it the global
    pose is searched first (module docstring), on the palm points among ``names`` where there are three,
    else on all of them. Fewer than four keypoints is a ``ValueError``.
    """
    target = np.asarray(keypoints_mm, dtype=np.float64)
    names = tuple(names)
    if target.shape != (len(names), 3) or not np.all(np.isfinite(target)):
        raise ValueError(f"keypoints must be finite (K, 3) mm with K = {len(names)} names, got {target.shape}")
    index = keypoint_indices(names)
    palm = [i for i, n in enumerate(names) if n in PALM_POINTS]
    if len(palm) < 3:  # NYU's matched joints hold no palm point: the global search uses them all
        palm = list(range(len(names)))
    if len(names) < 4:
        raise ValueError(f"a pose needs at least 4 keypoints; got {list(names)}")
    if start is None:
        start = _global_start(model, target, index, palm)
    else:
        start = np.clip(model.validate_poses(start)[0], model.lower, model.upper)
    pose, used = _levenberg_marquardt(model, target, index, start, np.arange(model.dim), iterations)
    residual = np.linalg.norm(model.keypoints(pose)[0, index] - target, axis=1)
    return KeypointFit(pose, residual, used)


def fit_sequence(model: HandModel, keypoints_mm: np.ndarray, names: tuple[str, ...] | list[str],
                 iterations: int = 200) -> list[KeypointFit]:
    """:func:`fit_pose_to_keypoints` for each frame of ``keypoints_mm`` ``(T, K, 3)``, each frame from the
    previous frame's pose (the first from the global search)."""
    fits: list[KeypointFit] = []
    for frame in np.asarray(keypoints_mm, dtype=np.float64):
        fits.append(fit_pose_to_keypoints(model, frame, names, fits[-1].pose if fits else None, iterations))
    return fits


@dataclass(frozen=True)
class ShapeFit:
    """A fitted ``shape`` and, per frame, the pose fitted with it (:class:`KeypointFit`, residuals in mm)."""

    shape: HandShape
    fits: list[KeypointFit]


def fit_shape_and_poses(model: HandModel, keypoints_mm: np.ndarray, names: tuple[str, ...] | list[str],
                        iterations: int = 60) -> ShapeFit:
    """The hand shape (:class:`~hand_fit_env.shape.HandShape`, within its bounds) and the poses of ``F``
    frames ``keypoints_mm`` ``(F, K, 3)`` fitted together: each frame's pose first at ``model``'s shape
    (:func:`fit_pose_to_keypoints`), then the shape's 26 parameters and all ``F`` poses by one least-squares
    fit (Levenberg-Marquardt, the shape's columns of the Jacobian by rebuilding the model), then up to
    :data:`RESTARTS` times each pose searched again from a cold start at the shape found and the whole fit
    redone from there while that lowers the residual. A few frames of
    different poses (4-8) fix the segment lengths; the finger widths only move the fingertips a little."""
    targets = np.asarray(keypoints_mm, dtype=np.float64)
    names = tuple(names)
    if targets.ndim != 3 or targets.shape[1:] != (len(names), 3) or targets.shape[0] < 1:
        raise ValueError(f"keypoints must be (F, K, 3) mm with K = {len(names)} names, got {targets.shape}")
    index = keypoint_indices(names)
    poses = np.stack([f.pose for f in fit_sequence(model, targets, names)])
    base = model.shape if model.shape is not None else HandShape()
    low, high = HandShape.bounds()
    frames, dim = poses.shape
    lower = np.concatenate([low, np.tile(model.lower, frames)])
    upper = np.concatenate([high, np.tile(model.upper, frames)])
    x = np.concatenate([base.to_vector(), poses.ravel()])

    def keypoints_of(vector: np.ndarray) -> np.ndarray:
        shaped = model.with_shape(HandShape.from_vector(vector[:low.size]))
        return shaped.keypoints(vector[low.size:].reshape(frames, dim))[:, index].ravel()

    def jacobian(vector: np.ndarray, at: np.ndarray) -> np.ndarray:
        columns = np.zeros((at.size, vector.size))
        for j in range(low.size):  # the shape: one rebuilt model per parameter
            step = STEP if vector[j] + STEP <= upper[j] else -STEP
            moved = vector.copy()
            moved[j] += step
            columns[:, j] = (keypoints_of(moved) - at) / step
        shaped = model.with_shape(HandShape.from_vector(vector[:low.size]))
        for f in range(frames):  # each frame's pose moves only its own keypoints
            pose = vector[low.size + f * dim: low.size + (f + 1) * dim]
            rows = slice(f * index.size * 3, (f + 1) * index.size * 3)
            columns[rows, low.size + f * dim: low.size + (f + 1) * dim] = _jacobian(
                shaped, pose, index, np.arange(dim), at[rows])
        return columns

    def solve(start: np.ndarray) -> tuple[np.ndarray, float]:
        found, _ = _least_squares(lambda v: keypoints_of(v) - targets.ravel(),
                                  lambda v, r: jacobian(v, r + targets.ravel()), start, lower, upper, iterations)
        residual = keypoints_of(found) - targets.ravel()
        return found, float(residual @ residual)

    x, cost = solve(x)
    for _ in range(RESTARTS):  # poses first fitted at the wrong shape can hold the fit in a wrong grip: each
        # frame searched again from a cold start at the shape found, the whole fit again from there if better
        shaped = model.with_shape(HandShape.from_vector(x[:low.size]))
        again = np.stack([fit_pose_to_keypoints(shaped, frame, names).pose for frame in targets])
        candidate, candidate_cost = solve(np.concatenate([x[:low.size], again.ravel()]))
        if candidate_cost >= cost * (1 - 1e-9):
            break
        x, cost = candidate, candidate_cost
    shape = HandShape.from_vector(x[:low.size])
    shaped = model.with_shape(shape)
    fitted = x[low.size:].reshape(frames, dim)
    residuals = np.linalg.norm(shaped.keypoints(fitted)[:, index] - targets, axis=2)
    return ShapeFit(shape, [KeypointFit(p, r, iterations) for p, r in zip(fitted, residuals, strict=True)])


def _least_squares(residual_of, jacobian_of, x: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                   iterations: int) -> tuple[np.ndarray, int]:
    """Levenberg-Marquardt on ``residual_of(x)`` with ``jacobian_of(x, residual)``, steps clipped to the box;
    the solution and the iterations used (the one that no longer improved included)."""
    damping = 1e-3
    residual = residual_of(x)
    cost = float(residual @ residual)
    for iteration in range(1, iterations + 1):
        jacobian = jacobian_of(x, residual)
        normal, gradient = jacobian.T @ jacobian, jacobian.T @ residual
        improved = False
        while damping < 1e10:
            scaled = normal + damping * (np.diag(np.diag(normal)) + 1e-9 * np.eye(x.size))
            trial = np.clip(x + np.linalg.solve(scaled, -gradient), lower, upper)
            trial_residual = residual_of(trial)
            trial_cost = float(trial_residual @ trial_residual)
            if trial_cost < cost:
                improved = cost - trial_cost > 1e-12 * max(cost, 1e-12)
                x, residual, cost = trial, trial_residual, trial_cost
                damping = max(damping / 3.0, 1e-9)
                break
            damping *= 4.0
        if not improved or cost < 1e-16:
            return x, iteration
    return x, iterations


def _global_start(model: HandModel, target: np.ndarray, index: np.ndarray, palm: list[int]) -> np.ndarray:
    """The best of :data:`ROTATION_STARTS` (cubed) after fitting the global DOF to the palm points."""
    rotations = [model.index(n) for n in ("global_rx", "global_ry", "global_rz")]
    translations = model.translation_dofs
    best, best_cost = model.rest_pose, np.inf
    for angles in product(ROTATION_STARTS, repeat=3):
        pose = model.rest_pose.copy()
        pose[rotations] = angles
        moved = model.keypoints(pose)[0, index[palm]]
        pose[translations] += np.mean(target[palm] - moved, axis=0)  # the translation DOF move along x, y, z
        pose = np.clip(pose, model.lower, model.upper)
        pose, _ = _levenberg_marquardt(model, target[palm], index[palm], pose, model.global_dofs, 30)
        cost = float(np.sum((model.keypoints(pose)[0, index[palm]] - target[palm]) ** 2))
        if cost < best_cost:
            best, best_cost = pose, cost
    return best


def _levenberg_marquardt(model: HandModel, target: np.ndarray, index: np.ndarray, pose: np.ndarray,
                         free: np.ndarray, iterations: int) -> tuple[np.ndarray, int]:
    """Minimise the squared keypoint distances over the DOF ``free``, within the pose box
    (:func:`_least_squares` on ``pose[free]``); the pose and the iterations used."""
    def with_free(values: np.ndarray) -> np.ndarray:
        full = pose.copy()
        full[free] = values
        return full

    def residual_of(values: np.ndarray) -> np.ndarray:
        return (model.keypoints(with_free(values))[0, index] - target).ravel()

    def jacobian_of(values: np.ndarray, residual: np.ndarray) -> np.ndarray:
        return _jacobian(model, with_free(values), index, free, residual + target.ravel())

    found, used = _least_squares(residual_of, jacobian_of, pose[free].copy(), model.lower[free], model.upper[free],
                                 iterations)
    return with_free(found), used


def _jacobian(model: HandModel, pose: np.ndarray, index: np.ndarray, free: np.ndarray,
              keypoints: np.ndarray) -> np.ndarray:
    """``(3K, len(free))`` forward differences (backward at an upper bound) of the flattened ``keypoints``
    (the model's at ``pose``) in one batch of poses."""
    steps = np.where(pose[free] + STEP <= model.upper[free], STEP, -STEP)
    batch = np.repeat(pose[None, :], len(free), axis=0)
    batch[np.arange(len(free)), free] += steps
    moved = model.keypoints(batch)[:, index].reshape(len(free), -1)
    return ((moved - keypoints) / steps[:, None]).T
