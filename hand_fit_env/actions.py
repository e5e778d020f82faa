"""How a pose in the hand model's units reaches a wrapped environment: :class:`ActionChain`.

:func:`~optimizers.tracking.track` searches the model's own pose space (mm and degrees, where the
methods' step sizes mean something) whatever wraps the environment. Each hypothesis is mapped to the
outermost action by undoing the action wrappers that change the action space, then scored as
``env.step`` would commit that action: every ``gymnasium.ActionWrapper`` transforms it on the way in.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np


def _same_box(outer: Any, inner: Any) -> bool:
    return (isinstance(outer, gym.spaces.Box) and isinstance(inner, gym.spaces.Box) and outer.shape == inner.shape
            and np.array_equal(outer.low, inner.low) and np.array_equal(outer.high, inner.high))


def _unbounded(space: Any) -> bool:
    return isinstance(space, gym.spaces.Box) and not np.any(np.isfinite(space.low) | np.isfinite(space.high))


def _inverse(layer: gym.ActionWrapper) -> Callable[[np.ndarray], np.ndarray]:
    """``inner action (k, D) -> this layer's action (k, D)``, the inverse of the layer's ``action``.

    ``RescaleAction``: its affine map undone (clipped into the outer box against rounding); a wrapper
    whose action space is the one inside it (e.g. a ``TransformAction`` that shifts poses) or unbounded
    (``ClipAction``, the identity inside the bounds): the pose as it is. Any other is a ``ValueError``.
    """
    outer, inner = layer.action_space, layer.env.action_space
    if isinstance(layer, gym.wrappers.RescaleAction):
        low, high = np.asarray(inner.low, np.float64), np.asarray(inner.high, np.float64)
        new_low, new_high = np.asarray(outer.low, np.float64), np.asarray(outer.high, np.float64)
        return lambda poses: np.clip(new_low + (poses - low) * ((new_high - new_low) / (high - low)),
                                     new_low, new_high)
    if _same_box(outer, inner) or _unbounded(outer):
        return lambda poses: poses
    raise ValueError(
        f"track cannot search through {type(layer).__name__}: its action space {outer} is not the one inside "
        f"it ({inner}) and no inverse is known for it, so a pose in the hand model's units cannot be turned "
        "into its action; track supports RescaleAction, ClipAction and action wrappers that keep the action space"
    )


class ActionChain:
    """The action wrappers of ``env``, outermost first, as two maps over a batch of poses.

    Args:
        env: a ``HandFit-v0`` environment, wrapped or not (raises ``ValueError`` for an action wrapper
            whose change of action space cannot be undone, see :func:`_inverse`).
    """

    def __init__(self, env: Any) -> None:
        self._forward: list[Callable[[np.ndarray], Any]] = []
        self._inverse: list[Callable[[np.ndarray], np.ndarray]] = []
        layer = env
        while isinstance(layer, gym.Wrapper):
            if isinstance(layer, gym.ActionWrapper):
                self._forward.append(layer.action)
                self._inverse.append(_inverse(layer))
            layer = layer.env
        self._evaluate = env.unwrapped.evaluate

    @property
    def empty(self) -> bool:
        """Whether no action wrapper is present (actions are the model's poses)."""
        return not self._forward

    def to_actions(self, poses: np.ndarray) -> np.ndarray:
        """``(k, D)`` model poses (mm, degrees) -> ``(k, D)`` outermost actions (innermost wrapper undone first)."""
        actions = np.asarray(poses, dtype=np.float64)
        for inverse in reversed(self._inverse):
            actions = inverse(actions)
        return actions

    def committed(self, actions: np.ndarray) -> np.ndarray:
        """``(k, D)`` outermost actions -> ``(k, D)`` the poses the unwrapped env would commit for them."""
        poses = []
        for action in actions:
            for transform in self._forward:
                action = transform(action)
            poses.append(np.asarray(action, dtype=np.float64))
        return np.stack(poses)

    def score(self, poses: np.ndarray) -> np.ndarray:
        """``(k, D)`` model poses -> ``(k,)`` E of what ``env.step`` would commit for each (mapped to actions,
        then through every wrapper's transform, then scored by the unwrapped env)."""
        if self.empty:
            return self._evaluate(poses)
        return self._evaluate(self.committed(self.to_actions(poses)))
