"""The simple path: one ``mujoco.Renderer``, one pose at a time, numpy error.

This is the reference ``evaluate()`` is measured against (``hand-fit speed``) and
checked against (``tests/test_fast_path_matches_naive.py``): what a user would write first. For each
pose it sets ``qpos``, runs ``mj_kinematics`` and ``mj_camlight``, ``Renderer.update_scene`` and
``Renderer.render`` with depth rendering on, converts metres to millimetres, and
scores it with :func:`~hand_fit_env.objective.matching_error`. The model keeps its own
visual quality (MuJoCo's default tessellation and multisampling).
"""

from __future__ import annotations

import copy

import mujoco
import numpy as np

from hand_fit_env.camera import Camera, RegionOfInterest
from hand_fit_env.model import HandModel
from hand_fit_env.objective import ErrorTerms, ObjectiveWeights, matching_error


class NaiveEvaluator:
    """Matching errors by a plain ``mujoco.Renderer`` loop over a region of ``camera``'s image.

    Args:
        model: the hand.
        camera: full-image intrinsics.
        region: the pixels to render (default: the full image); the observed frame is cut to it.
        weights: objective constants.
    """

    def __init__(self, model: HandModel, camera: Camera, region: RegionOfInterest | None = None,
                 weights: ObjectiveWeights | None = None, camera_name: str = "depth") -> None:
        self.model = model
        self.region = region or camera.full_region
        self.weights = weights or ObjectiveWeights()
        sub = camera.crop(self.region)
        m = copy.copy(model.mj_model)
        self._cam_id = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, camera_name)
        sub.apply_to_model(m, self._cam_id)
        m.vis.global_.offwidth = max(int(m.vis.global_.offwidth), sub.width)
        m.vis.global_.offheight = max(int(m.vis.global_.offheight), sub.height)
        self._model = m
        self._data = mujoco.MjData(m)
        self._renderer = mujoco.Renderer(m, height=sub.height, width=sub.width)
        self._renderer.enable_depth_rendering()
        self._far_m = float(m.vis.map.zfar * m.stat.extent)

    def render(self, pose: np.ndarray) -> np.ndarray:
        """``(h, w)`` float32 depth in mm of one pose ``(D,)``, 0 where nothing is drawn."""
        self._data.qpos[:] = self.model.pose_to_qpos(np.asarray(pose, np.float64)[None, :])[0]
        mujoco.mj_kinematics(self._model, self._data)
        mujoco.mj_camlight(self._model, self._data)  # camera poses
        self._renderer.update_scene(self._data, camera=self._cam_id)
        metres = self._renderer.render()
        return np.where(metres < 0.999 * self._far_m, 1000.0 * metres, 0.0).astype(np.float32)

    def terms(self, observed_mm: np.ndarray, poses: np.ndarray, previous: np.ndarray | None) -> ErrorTerms:
        """``E, Ed, Es, Em`` of ``poses`` ``(N, D)`` against the full observed frame ``(H, W)`` mm."""
        cut = np.asarray(observed_mm, np.float32)[self.region.slices]
        poses = np.atleast_2d(np.asarray(poses, np.float64))
        parts = [matching_error(cut, self.render(p)[None], p[None], previous, self.weights) for p in poses]
        return ErrorTerms(*(np.concatenate([getattr(t, f) for t in parts]) for f in ("E", "Ed", "Es", "Em")))

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __enter__(self) -> NaiveEvaluator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
