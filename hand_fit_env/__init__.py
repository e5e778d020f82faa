"""hand-fit-env: model-based 3D hand tracking from depth as a Gymnasium benchmark.

Importing this package registers ``HandFit-v0``::

    import gymnasium as gym
    import hand_fit_env  # noqa: F401
    env = gym.make("HandFit-v0")
"""

from __future__ import annotations

import gymnasium as gym

from hand_fit_env.camera import Camera, RegionOfInterest
from hand_fit_env.env import HandFitEnv
from hand_fit_env.evaluation import FrameEvaluator
from hand_fit_env.model import HandModel, bundled_model_path
from hand_fit_env.objective import ErrorTerms, ObjectiveWeights, likelihood, matching_error
from hand_fit_env.render import DepthRenderer, EGLDepthRenderer, RendererError, make_renderer
from hand_fit_env.sequences import DepthSequence, Sequence, SyntheticSequence, make_sequence

ENV_ID = "HandFit-v0"

if ENV_ID not in gym.registry:
    gym.register(id=ENV_ID, entry_point="hand_fit_env.env:HandFitEnv")

__version__ = "0.1.0"

__all__ = [
    "ENV_ID",
    "Camera",
    "DepthRenderer",
    "DepthSequence",
    "EGLDepthRenderer",
    "ErrorTerms",
    "FrameEvaluator",
    "HandFitEnv",
    "HandModel",
    "ObjectiveWeights",
    "RegionOfInterest",
    "RendererError",
    "Sequence",
    "SyntheticSequence",
    "bundled_model_path",
    "likelihood",
    "make_renderer",
    "make_sequence",
    "matching_error",
]
