"""Registration of ``HandFit-v0`` with Gymnasium (importing :mod:`hand_fit_env` does it)."""

from __future__ import annotations

import gymnasium as gym

ENV_ID = "HandFit-v0"


def register() -> None:
    """Register ``HandFit-v0`` (entry point ``hand_fit_env.env:HandFitEnv``) unless it is already."""
    if ENV_ID not in gym.registry:
        gym.register(id=ENV_ID, entry_point="hand_fit_env.env:HandFitEnv")
