"""Gymnasium wrappers for learning agents: :class:`HandCrop`, a small observation around the hand.

``HandFit-v0`` observes the whole depth frame (640 x 480 float32 by default, 1.2 MB), which a replay
buffer stores twice per step. A learning agent needs the hand, not the frame: :class:`HandCrop` is an
``ObservationWrapper`` (its contract: only the observation changes; rewards, actions, ``info`` and episode
ends are the environment's) that crops a square around the observed hand, resizes it to ``size x size``
and expresses depth relative to the hand, with the crop's place in the frame beside it.
"""

from __future__ import annotations

from typing import Any

import cv2
import gymnasium as gym
import numpy as np
from gymnasium import spaces

from optimizers.checks import integer, number, positive_number


class HandCrop(gym.ObservationWrapper, gym.utils.RecordConstructorArgs):
    """``{"depth", "previous_estimate"}`` -> ``{"depth", "crop", "previous_estimate"}``:

    - ``depth`` ``(size, size)`` float32 in ``[-1, 1]``: the square around the observed hand's pixels (their
      bounding box grown by ``margin`` of its side on each side, centred, no data beyond the frame), resized
      with nearest-neighbour sampling (no depth is blended with no data), as ``(z - z_hand) / band_mm``
      clipped to ``[-1, 1]``, where ``z_hand`` is the median depth of the hand's pixels; pixels without
      data are ``1`` (as far as the band).
    - ``crop`` ``(4,)`` float32: ``[u0, v0, side, z_hand]``, the square's top-left corner and side in the
      frame's pixels and ``z_hand`` in mm, so that an agent can tell where the hand is; a frame without a
      hand gives ``[0, 0, 0, 0]`` and a depth of ones.
    - ``previous_estimate``: the environment's, unchanged.

    Args:
        env: a ``HandFit-v0`` environment (or one wrapped so that its observation is still that dict).
        size: the side of the cropped depth, in pixels (>= 8).
        margin: the fraction of the hand's bounding-box side added on each side (>= 0).
        band_mm: the depth range, in mm, that ``[-1, 1]`` spans on each side of ``z_hand`` (> 0).
    """

    def __init__(self, env: gym.Env, size: int = 64, margin: float = 0.15, band_mm: float = 150.0) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, size=size, margin=margin, band_mm=band_mm)
        gym.ObservationWrapper.__init__(self, env)
        self.size = integer("size", size, minimum=8)
        self.margin = number("margin", margin, 0.0)
        self.band_mm = positive_number("band_mm", band_mm)
        inner = env.observation_space
        if not isinstance(inner, spaces.Dict) or "depth" not in inner.spaces:
            raise TypeError(f"HandCrop wraps an environment observing {{'depth': ..., ...}}, got {inner}")
        width, height = inner["depth"].shape[1], inner["depth"].shape[0]
        self.observation_space = spaces.Dict({
            "depth": spaces.Box(-1.0, 1.0, shape=(self.size, self.size), dtype=np.float32),
            "crop": spaces.Box(np.zeros(4, np.float32),
                               np.array([width, height, 4 * max(width, height), np.finfo(np.float32).max],
                                        dtype=np.float32), dtype=np.float32),
            **{k: v for k, v in inner.spaces.items() if k != "depth"},
        })

    def observation(self, observation: dict[str, Any]) -> dict[str, Any]:
        depth = np.asarray(observation["depth"], dtype=np.float32)
        crop, box = hand_square(depth, self.margin)
        result = {k: v for k, v in observation.items() if k != "depth"}
        if box is None:
            result["depth"] = np.ones((self.size, self.size), np.float32)
            result["crop"] = np.zeros(4, np.float32)
            return result
        u0, v0, side = box
        valid = crop > 0
        z_hand = float(np.median(crop[valid]))
        relative = np.where(valid, np.clip((crop - z_hand) / self.band_mm, -1.0, 1.0), 1.0).astype(np.float32)
        result["depth"] = cv2.resize(relative, (self.size, self.size), interpolation=cv2.INTER_NEAREST)
        result["crop"] = np.array([max(u0, 0), max(v0, 0), side, z_hand], dtype=np.float32)
        return result


def hand_square(depth: np.ndarray, margin: float) -> tuple[np.ndarray, tuple[int, int, int] | None]:
    """The square of ``depth`` ``(H, W)`` (mm, 0: no data) around its non-zero pixels, grown by ``margin`` of
    the bounding box's longer side on each side, and ``(u0, v0, side)`` in pixels (``u0``, ``v0`` may lie
    outside the frame: the square is padded with no data there); ``(empty array, None)`` without any."""
    rows = np.flatnonzero(depth.any(axis=1))
    if rows.size == 0:
        return np.zeros((0, 0), np.float32), None
    cols = np.flatnonzero(depth.any(axis=0))
    top, bottom, left, right = rows[0], rows[-1] + 1, cols[0], cols[-1] + 1
    side = int(np.ceil(max(bottom - top, right - left) * (1 + 2 * margin)))
    v0 = int((top + bottom) // 2 - side // 2)
    u0 = int((left + right) // 2 - side // 2)
    square = np.zeros((side, side), np.float32)
    height, width = depth.shape
    src_v, src_u = slice(max(v0, 0), min(v0 + side, height)), slice(max(u0, 0), min(u0 + side, width))
    square[src_v.start - v0:src_v.stop - v0, src_u.start - u0:src_u.stop - u0] = depth[src_v, src_u]
    return square, (u0, v0, side)
