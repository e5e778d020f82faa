"""3-D keypoints of a posed hand in mm in the camera frame (x right, y down, z forward): the wrist, the
finger joints and the fingertips, the 21 points the field scores (NYU, MSRA, ICVL, HANDS2017 use this layout
or a subset), read off the compiled model.

- ``wrist``: the centre of the palm box's proximal face (its +y face, towards the forearm);
- ``<finger>_<joint>``: the joint's centre, the origin of the segment body it moves (thumb: ``tm``,
  ``mcp``, ``ip``; the other fingers: ``mcp``, ``pip``, ``dip``);
- ``<finger>_tip``: the far end of the distal capsule's surface, on its axis.
"""

from __future__ import annotations

import mujoco
import numpy as np

from hand_fit_env.shape import FINGERS, PALM_BOX, SEGMENTS

#: the joint each segment body's origin is, per finger (in the order of :data:`~hand_fit_env.shape.SEGMENTS`)
JOINTS = {"thumb": ("tm", "mcp", "ip"), **{f: ("mcp", "pip", "dip") for f in FINGERS[1:]}}

KEYPOINT_NAMES: tuple[str, ...] = ("wrist",) + tuple(
    name for f in FINGERS for name in (*(f"{f}_{j}" for j in JOINTS[f]), f"{f}_tip"))
#: the five fingertips, thumb first
TIP_NAMES: tuple[str, ...] = tuple(f"{f}_tip" for f in FINGERS)


class KeypointReader:
    """Reads :data:`KEYPOINT_NAMES` from an ``MjData`` after ``mj_kinematics``.

    Raises:
        ValueError: the model lacks a body or geom of the bundled hand's names (listed).
    """

    def __init__(self, mj_model: mujoco.MjModel) -> None:
        def find(kind: mujoco.mjtObj, name: str) -> int:
            index = mujoco.mj_name2id(mj_model, kind, name)
            if index < 0:
                raise ValueError(f"keypoints need the bundled hand's names; the model has no "
                                 f"{'body' if kind == mujoco.mjtObj.mjOBJ_BODY else 'geom'} {name!r}")
            return index

        self._box = find(mujoco.mjtObj.mjOBJ_GEOM, PALM_BOX)
        self._bodies = np.array([find(mujoco.mjtObj.mjOBJ_BODY, f"{f}_{s}") for f in FINGERS for s in SEGMENTS[f]])
        self._tips = np.array([find(mujoco.mjtObj.mjOBJ_GEOM, f"{f}_{SEGMENTS[f][-1]}") for f in FINGERS])
        self._box_half_y = float(mj_model.geom_size[self._box, 1])
        size = mj_model.geom_size[self._tips]
        # half-length + radius along the capsule's axis (m), signed so that it points away from the joint
        reach = size[:, 1] + size[:, 0]
        for i, g in enumerate(self._tips):
            axis = np.zeros(9)
            mujoco.mju_quat2Mat(axis, mj_model.geom_quat[g])
            if np.dot(axis.reshape(3, 3)[:, 2], mj_model.geom_pos[g]) < 0:
                reach[i] = -reach[i]
        self._tip_reach = reach

    def read(self, data: mujoco.MjData) -> np.ndarray:
        """``(K, 3)`` float64 keypoints in mm, in :data:`KEYPOINT_NAMES` order."""
        box = self._box
        wrist = data.geom_xpos[box] + data.geom_xmat[box].reshape(3, 3)[:, 1] * self._box_half_y
        joints = data.xpos[self._bodies].reshape(5, 3, 3)
        axes = data.geom_xmat[self._tips].reshape(5, 3, 3)[:, :, 2]
        tips = data.geom_xpos[self._tips] + axes * self._tip_reach[:, None]
        points = np.concatenate([joints, tips[:, None, :]], axis=1).reshape(20, 3)
        return 1000.0 * np.vstack([wrist[None, :], points])


def keypoint_indices(names: list[str] | tuple[str, ...]) -> np.ndarray:
    """Indices into :data:`KEYPOINT_NAMES` of ``names``; ``ValueError`` for an unknown one."""
    unknown = [n for n in names if n not in KEYPOINT_NAMES]
    if unknown:
        raise ValueError(f"unknown keypoint names {unknown}; known: {', '.join(KEYPOINT_NAMES)}")
    if len(set(names)) != len(names):
        raise ValueError(f"keypoint names repeat: {list(names)}")
    return np.array([KEYPOINT_NAMES.index(n) for n in names], dtype=np.int64)
