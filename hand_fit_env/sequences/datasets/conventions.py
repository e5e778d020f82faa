"""The three public depth datasets' joints, cameras and axes, and how their joints map onto our 21 keypoints.

Sources (each detail below names the one it comes from):

- **NYU Hand Pose** (Tompson et al., "Real-time continuous pose recovery of human hands using convolutional
  networks", ACM TOG 2014): the dataset's own MATLAB example (``visualize_example.m``) lists the 36
  ``joint_names`` and its ``convert_uvd_to_xyz`` gives the camera (``xzFactor = 1.08836710``, ``yzFactor =
  0.817612648`` at 640 x 480, so fx = 640 / 1.08836710 = 588.04 px, fy = 480 / 0.817612648 = 587.08 px,
  principal point at the image centre) and the axes (``normalizedY = 0.5 - v / 480``: y points up). The 14
  joints the field evaluates are those of Tompson et al.'s evaluation, as the DeepPrior importers list them
  (``restrictedJointsEval = [0, 3, 6, 9, 12, 15, 18, 21, 24, 25, 27, 30, 31, 32]``, Oberweger et al. 2015).
- **ICVL** (Tang et al., "Latent regression forest", CVPR 2014): 320 x 240 depth PNGs in mm under
  ``Depth/``, one label line per frame (``<png path> u1 v1 d1 ... u16 v16 d16``: pixel coordinates and depth
  in mm, 16 joints: the palm, then root, middle and tip of thumb, index, middle, ring and little finger); the
  camera fx = fy = 241.42 px, centre (160, 120), as the DeepPrior ICVL importer uses it (after Qian et al.).
- **MSRA 2015** (Sun et al., "Cascaded hand pose regression", CVPR 2015): the dataset's readme gives the camera
  (320 x 240, principal point the image centre (160, 120), focal length 241.42 px) and the per-frame
  ``NNNNNN_depth.bin`` layout (six int32: image width, height, the crop box's left, top, right, bottom;
  then the box's float32 depth in mm, row by row, zero outside it); each gesture folder's ``joint.txt`` is
  the frame count, then per frame 21 joints x (x, y, z) in mm: the wrist, then MCP, PIP, DIP and tip of the
  index, middle, ring, little finger and thumb. Its y points up and its z away from the scene (negative
  depth): the DeepPrior MSRA importer negates z and projects with ``v = cy - y f / z``.

Our keypoints are in mm in the camera frame with x right, y down, z forward
(:mod:`hand_fit_env.keypoints`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hand_fit_env.camera import Camera

#: depth values at or above this are no data in all three datasets (the DeepPrior importers' ``getDepthMapNV``)
INVALID_DEPTH_MM = 32001.0


@dataclass(frozen=True)
class JointConvention:
    """One dataset's joints: their names in file order, the field's evaluation subset, our counterparts.

    ``ours`` maps a dataset joint to one of :data:`~hand_fit_env.keypoints.KEYPOINT_NAMES` where the two
    name the same anatomical point; joints without a counterpart (NYU's palm and wrist-side points, ICVL's
    palm centre) are left out of every keypoint score and named in :attr:`unmatched`.
    """

    dataset: str
    names: tuple[str, ...]
    evaluation: tuple[str, ...]
    ours: dict[str, str]
    camera: Camera
    #: the joint the field crops around (the hand's centre), and the crop cube's side in mm
    crop_joint: str
    crop_mm: float
    #: (sx, sy, sz): the dataset's axes times these are ours (x right, y down, z forward)
    axis_signs: tuple[float, float, float] = (1.0, 1.0, 1.0)
    source: str = ""
    _index: dict[str, int] = field(default_factory=dict, compare=False, repr=False)

    def __post_init__(self) -> None:
        self._index.update({name: i for i, name in enumerate(self.names)})
        unknown = [n for n in (*self.evaluation, *self.ours, self.crop_joint) if n not in self._index]
        if unknown:
            raise ValueError(f"{self.dataset}: joints {unknown} are not among its names")

    @property
    def unmatched(self) -> tuple[str, ...]:
        """The dataset's joints with no counterpart among our keypoints (left out of the scores)."""
        return tuple(n for n in self.names if n not in self.ours)

    def indices(self, names: tuple[str, ...] | list[str]) -> np.ndarray:
        """The file-order indices of ``names``."""
        return np.array([self._index[n] for n in names], dtype=np.int64)

    def to_camera_frame(self, joints: np.ndarray) -> np.ndarray:
        """``(..., 3)`` joints in the dataset's 3-D axes (mm) as ours: x right, y down, z forward."""
        return np.asarray(joints, dtype=np.float64) * np.asarray(self.axis_signs)

    def matched(self, joints: np.ndarray) -> tuple[np.ndarray, tuple[str, ...]]:
        """``(T, K, 3)`` of the joints that have our counterparts, from ``(T, J, 3)`` in file order (our
        frame already), and their ``K`` names as ours."""
        names = tuple(n for n in self.names if n in self.ours)
        return np.asarray(joints)[:, self.indices(names)], tuple(self.ours[n] for n in names)


def _nyu_names() -> tuple[str, ...]:
    fingers = [f"F{k}_KNU{s}_{e}" for k in range(1, 5) for s in (3, 2, 1) for e in ("A", "B")]
    thumb = [f"TH_KNU{s}_{e}" for s in (3, 2, 1) for e in ("A", "B")]
    return (*fingers, *thumb, *(f"PALM_{k}" for k in range(1, 7)))


#: NYU's fingers F1..F4 are the little, ring, middle and index finger. Matched are the joints of the field's
#: 14-joint subset that name a point of ours: each finger's tip (``KNU3_A``) and PIP (``KNU2_B``), the
#: thumb's tip (``TH_KNU3_A``), IP (``TH_KNU3_B``) and MCP (``TH_KNU2_B``); the three palm points of the
#: subset (``PALM_1``, ``PALM_2``: the wrist's two sides; ``PALM_3``: the palm's centre) have no counterpart.
#: The other 22 joints (``KNU3_B``, ``KNU2_A``, ``KNU1_*``, ``PALM_4..6``) are loaded but not matched: their
#: anatomy is not stated by the sources above.
_NYU_FINGERS = {"F1": "little", "F2": "ring", "F3": "middle", "F4": "index"}
NYU = JointConvention(
    dataset="nyu",
    names=_nyu_names(),
    evaluation=tuple(_nyu_names()[i] for i in (0, 3, 6, 9, 12, 15, 18, 21, 24, 25, 27, 30, 31, 32)),
    ours={**{f"{k}_KNU3_A": f"{f}_tip" for k, f in _NYU_FINGERS.items()},
          **{f"{k}_KNU2_B": f"{f}_pip" for k, f in _NYU_FINGERS.items()},
          "TH_KNU3_A": "thumb_tip", "TH_KNU3_B": "thumb_ip", "TH_KNU2_B": "thumb_mcp"},
    camera=Camera(fx=640 / 1.08836710, fy=480 / 0.817612648, cx=320.0, cy=240.0, width=640, height=480),
    crop_joint="PALM_3", crop_mm=300.0, axis_signs=(1.0, -1.0, 1.0),
    source="Tompson et al. 2014 (NYU's joint_data.mat, visualize_example.m); subset: Oberweger et al. 2015",
)

_ICVL_FINGERS = ("thumb", "index", "middle", "ring", "little")
ICVL = JointConvention(
    dataset="icvl",
    names=("palm", *(f"{f}_{p}" for f in _ICVL_FINGERS for p in ("root", "mid", "tip"))),
    evaluation=("palm", *(f"{f}_{p}" for f in _ICVL_FINGERS for p in ("root", "mid", "tip"))),
    ours={**{f"{f}_root": f"{f}_mcp" for f in _ICVL_FINGERS[1:]}, **{f"{f}_mid": f"{f}_pip" for f in _ICVL_FINGERS[1:]},
          **{f"{f}_tip": f"{f}_tip" for f in _ICVL_FINGERS},
          "thumb_root": "thumb_mcp", "thumb_mid": "thumb_ip"},
    camera=Camera(fx=241.42, fy=241.42, cx=160.0, cy=120.0, width=320, height=240),
    crop_joint="palm", crop_mm=250.0,
    source="Tang et al. 2014 (ICVL labels); camera as in the DeepPrior ICVL importer",
)

_MSRA_FINGERS = ("index", "middle", "ring", "little", "thumb")
_MSRA_OURS_JOINTS = {"thumb": ("tm", "mcp", "ip", "tip"),
                     **{f: ("mcp", "pip", "dip", "tip") for f in _MSRA_FINGERS[:4]}}
MSRA = JointConvention(
    dataset="msra",
    names=("wrist", *(f"{f}_{p}" for f in _MSRA_FINGERS for p in ("mcp", "pip", "dip", "tip"))),
    evaluation=("wrist", *(f"{f}_{p}" for f in _MSRA_FINGERS for p in ("mcp", "pip", "dip", "tip"))),
    ours={"wrist": "wrist", **{f"{f}_{p}": f"{f}_{q}" for f in _MSRA_FINGERS
                               for p, q in zip(("mcp", "pip", "dip", "tip"), _MSRA_OURS_JOINTS[f], strict=True)}},
    camera=Camera(fx=241.42, fy=241.42, cx=160.0, cy=120.0, width=320, height=240),
    crop_joint="middle_mcp", crop_mm=200.0, axis_signs=(1.0, -1.0, -1.0),
    source="Sun et al. 2015 (MSRA readme, joint.txt); axes as in the DeepPrior MSRA importer",
)

CONVENTIONS = {c.dataset: c for c in (NYU, ICVL, MSRA)}
