"""hand-fit-env: model-based 3D hand tracking from depth as a Gymnasium benchmark.

Importing this package registers ``HandFit-v0``::

    import gymnasium as gym
    import hand_fit_env  # noqa: F401
    env = gym.make("HandFit-v0")

MuJoCo picks the OpenGL platform of ``mujoco.Renderer`` when ``mujoco`` is first
imported, from ``MUJOCO_GL``. The environment renders through EGL, so importing this
package before ``mujoco`` sets ``MUJOCO_GL=egl`` where it is unset; a program that
imports ``mujoco`` first sets it itself.
"""

from __future__ import annotations

import os
import sys

if "mujoco" not in sys.modules:
    os.environ.setdefault("MUJOCO_GL", "egl")

from hand_fit_env.calibration import CalibrationResult, calibrate  # noqa: E402
from hand_fit_env.camera import Camera, RegionOfInterest  # noqa: E402
from hand_fit_env.env import HandFitEnv  # noqa: E402
from hand_fit_env.evaluation import FrameEvaluator  # noqa: E402
from hand_fit_env.model import HandModel, bundled_model_path  # noqa: E402
from hand_fit_env.objective import ErrorTerms, ObjectiveWeights, likelihood, matching_error  # noqa: E402
from hand_fit_env.registration import ENV_ID, register  # noqa: E402
from hand_fit_env.render import DepthRenderer, EGLDepthRenderer, RendererError, make_renderer  # noqa: E402
from hand_fit_env.results import TrackResult  # noqa: E402
from hand_fit_env.sequences import DepthSequence, FrameSequence, SyntheticSequence, make_sequence  # noqa: E402
from hand_fit_env.settings import CLI_DEFAULTS, EnvSettings  # noqa: E402
from hand_fit_env.shape import HandShape  # noqa: E402
from hand_fit_env.tracking import track  # noqa: E402

register()

__version__ = "0.1.0"

__all__ = [
    "CLI_DEFAULTS",
    "CalibrationResult",
    "ENV_ID",
    "EnvSettings",
    "Camera",
    "DepthRenderer",
    "DepthSequence",
    "EGLDepthRenderer",
    "ErrorTerms",
    "FrameEvaluator",
    "HandFitEnv",
    "HandModel",
    "HandShape",
    "ObjectiveWeights",
    "RegionOfInterest",
    "RendererError",
    "FrameSequence",
    "SyntheticSequence",
    "TrackResult",
    "bundled_model_path",
    "calibrate",
    "likelihood",
    "make_renderer",
    "make_sequence",
    "matching_error",
    "track",
]
