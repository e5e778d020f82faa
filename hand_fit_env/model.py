"""HandModel: an MJCF hand as named pose dimensions with bounds in pose units.

Pose vectors are what users see everywhere: translations in millimetres, angles in
degrees. MuJoCo works in metres and radians. :meth:`HandModel.pose_to_qpos` and
:meth:`HandModel.qpos_to_pose` are the one place where the two meet.
"""

from __future__ import annotations

import os
import re
import threading
from decimal import Decimal
from importlib import resources
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from hand_fit_env.keypoints import KEYPOINT_NAMES, KeypointReader
from hand_fit_env.scene import Scene, apply_scene
from hand_fit_env.shape import HandShape, apply_shape, resolve_shape
from optimizers.checks import real_array

BUNDLED_MODEL_NAME = "hand.xml"
#: what to do with a pose outside ``[lower, upper]`` (:meth:`HandModel.check_poses`)
OUT_OF_BOUNDS_POLICIES = ("reject", "clip")


def bundled_model_path() -> Path:
    """Path of the bundled ``assets/hand.xml``.

    Looks in the source checkout first (``<repo>/assets``), then in the installed
    wheel (``hand_fit_env/assets``), so both layouts work.
    """
    checkout = Path(__file__).resolve().parents[1] / "assets" / BUNDLED_MODEL_NAME
    if checkout.is_file():
        return checkout
    try:
        installed = resources.files("hand_fit_env.assets") / BUNDLED_MODEL_NAME
    except ModuleNotFoundError:
        installed = None
    if installed is not None and installed.is_file():
        return Path(str(installed))
    raise FileNotFoundError(
        f"the bundled hand model {BUNDLED_MODEL_NAME!r} was found neither at {checkout} "
        "nor inside the installed package (hand_fit_env/assets); reinstall hand-fit-env "
        "or pass model_path= explicitly"
    )


class HandModel:
    """An articulated hand loaded from MJCF, seen as a pose vector.

    Requirements on the MJCF (the bundled model satisfies them):

    - every joint is a limited ``hinge`` or ``slide`` (no free or ball joints), so
      ``nq == njnt`` and each joint is one pose dimension, in MJCF order;
    - the global DOF are the joints of the first jointed body (the palm); the finger
      DOF are all other joints.

    Pose units: slides in millimetres and measured as the absolute position of the
    jointed body along the slide axis (the body's MJCF position included), hinges
    in degrees.

    Attributes:
        path: the MJCF file.
        mj_model: the compiled ``mujoco.MjModel`` (owned by this object).
        dof_names: ``(D,)`` joint names, the pose order.
        lower, upper: ``(D,)`` float64 bounds in pose units (mm, degrees).
        finger_dofs: ``(F,)`` int indices of the finger DOF within the pose.
        global_dofs: ``(D - F,)`` int indices of the global (palm) DOF.
        rest_pose: ``(D,)`` float64, all joints at zero (open flat hand at the
            palm's MJCF position), clipped into the bounds.
    """

    def __init__(self, path: str | os.PathLike[str] | None = None, shape: HandShape | str | None = None,
                 scene: Scene | None = None) -> None:
        self.path = Path(path) if path is not None else bundled_model_path()
        if not self.path.is_file():
            raise FileNotFoundError(
                f"hand model file not found: {str(self.path)!r}; expected an MJCF .xml file "
                "(leave model_path unset to use the bundled hand)"
            )
        #: the shape applied (``None``: the model as drawn)
        self.shape = resolve_shape(shape)
        if scene is not None and not isinstance(scene, Scene):
            raise TypeError(f"scene must be a hand_fit_env.scene.Scene or None, got {scene!r}")
        #: the surroundings added (``None``: the hand alone; a drawing hand's, never the tracker's)
        self.scene = None if scene is None or scene.is_empty else scene
        try:
            spec = mujoco.MjSpec.from_file(str(self.path))
            written_ranges = _written_ranges(spec)
            if self.shape is None and self.scene is None:
                self.mj_model = mujoco.MjModel.from_xml_path(str(self.path))
            else:
                if self.shape is not None:
                    apply_shape(spec, self.shape)
                if self.scene is not None:
                    apply_scene(spec, self.scene)
                self.mj_model = spec.compile()
        except ValueError as exc:
            raise ValueError(f"could not load the MJCF hand {str(self.path)!r}: {exc}") from exc
        self._keypoints: KeypointReader | None = None
        # keypoints()' MjData per calling thread (making one costs about 0.8 ms, more than the kinematics)
        self._keypoint_data: dict[int, mujoco.MjData] = {}
        self._shaped: dict[tuple[HandShape | None, Scene | None], HandModel] = {}
        m = self.mj_model
        if m.njnt == 0:
            raise ValueError(f"{self.path}: the model has no joints; expected an articulated hand")
        allowed = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
        for j in range(m.njnt):
            if int(m.jnt_type[j]) not in allowed:
                raise ValueError(
                    f"{self.path}: joint {m.joint(j).name!r} is not a hinge or slide joint; "
                    "HandModel expects one scalar joint per pose dimension"
                )
            if not m.jnt_limited[j]:
                raise ValueError(
                    f"{self.path}: joint {m.joint(j).name!r} has no range; every pose "
                    "dimension needs anatomical limits (set range=\"lo hi\")"
                )
        if m.nq != m.njnt:
            raise ValueError(f"{self.path}: nq={m.nq} but njnt={m.njnt}; expected one qpos per joint")

        self.dof_names: tuple[str, ...] = tuple(m.joint(j).name for j in range(m.njnt))
        self._is_slide = np.asarray(m.jnt_type == int(mujoco.mjtJoint.mjJNT_SLIDE))
        # pose = scale * qpos + offset
        self._scale = np.where(self._is_slide, 1000.0, 180.0 / np.pi)
        offset = np.zeros(m.njnt)
        for j in np.flatnonzero(self._is_slide):
            body = m.jnt_bodyid[j]
            offset[j] = 1000.0 * float(np.dot(m.body_pos[body], m.jnt_axis[j]))
        self._offset = offset
        # the bounds as the MJCF writes them (degrees or mm, no radian round trip): rounding one step inside
        # the written value would make a wrapper's exact bound (RescaleAction's +-1) an out-of-bounds pose
        self.lower, self.upper = _pose_bounds(m, self.dof_names, written_ranges, self._scale, self._offset)
        self._tolerance: np.ndarray | None = None
        root_body = m.jnt_bodyid[0]
        is_global = np.asarray(m.jnt_bodyid == root_body)
        self.global_dofs = np.flatnonzero(is_global)
        self.finger_dofs = np.flatnonzero(~is_global)
        self.rest_pose = np.clip(self.qpos_to_pose(np.zeros(m.nq)), self.lower, self.upper)
        for arr in (self.lower, self.upper, self.rest_pose, self.global_dofs, self.finger_dofs):
            arr.setflags(write=False)

    @property
    def dim(self) -> int:
        """Number of pose dimensions D (26 for the bundled hand)."""
        return len(self.dof_names)

    @property
    def translation_dofs(self) -> np.ndarray:
        """Indices of the slide (translation, mm) DOF."""
        return np.flatnonzero(self._is_slide)

    def index(self, name: str) -> int:
        """Pose index of the DOF called ``name``."""
        try:
            return self.dof_names.index(name)
        except ValueError:
            raise KeyError(f"no DOF named {name!r}; known DOF: {', '.join(self.dof_names)}") from None

    def pose_to_qpos(self, poses: np.ndarray) -> np.ndarray:
        """Pose(s) in mm/degrees -> MuJoCo qpos in m/radians; shape ``(..., D)`` kept."""
        poses = np.asarray(poses, dtype=np.float64)
        return (poses - self._offset) / self._scale

    def qpos_to_pose(self, qpos: np.ndarray) -> np.ndarray:
        """MuJoCo qpos in m/radians -> pose(s) in mm/degrees; shape ``(..., D)`` kept."""
        qpos = np.asarray(qpos, dtype=np.float64)
        return qpos * self._scale + self._offset

    def validate_poses(self, poses: object, *, name: str = "poses") -> np.ndarray:
        """Check a batch of poses and return it as ``(N, D)`` float64.

        Accepts ``(D,)`` (one pose) or ``(N, D)`` real arrays. Raises ``TypeError``
        for non-numeric dtypes and ``ValueError`` for wrong shapes or non-finite
        values. Bounds are not checked here (see :meth:`out_of_bounds`).
        """
        arr = real_array(name, poses)
        if arr.ndim == 1:
            arr = arr[None, :]
        if arr.ndim != 2 or arr.shape[1] != self.dim:
            raise ValueError(
                f"{name} must have shape ({self.dim},) or (N, {self.dim}) in mm and degrees, "
                f"got shape {np.shape(poses)}"
            )
        arr = arr.astype(np.float64, copy=False)
        if not np.isfinite(arr).all():
            bad = sorted({int(i) for i in np.argwhere(~np.isfinite(arr))[:, 1]})
            names = ", ".join(self.dof_names[i] for i in bad[:5])
            raise ValueError(f"{name} contain NaN or infinite values (in DOF {names})")
        return arr

    @property
    def bound_tolerance(self) -> np.ndarray:
        """``(D,)`` float64: how far outside ``[lower, upper]`` a pose may lie and still count as on the bound
        (:meth:`check_poses` sets it to the bound): float32 rounding, 2 float32 epsilons of the DOF's
        largest of ``|lower|``, ``|upper|`` and ``upper - lower``, so a float32 copy of a bound and a
        float32 policy's rescaled action of +-1 are accepted."""
        if self._tolerance is None:  # computed once: every evaluate() checks its poses against it
            size = np.maximum(np.maximum(np.abs(self.lower), np.abs(self.upper)), self.upper - self.lower)
            self._tolerance = 2.0 * float(np.finfo(np.float32).eps) * size
            self._tolerance.flags.writeable = False
        return self._tolerance

    def out_of_bounds(self, poses: np.ndarray) -> np.ndarray:
        """``(N,)`` bool: which poses leave ``[lower, upper]`` in any DOF by more than
        :attr:`bound_tolerance`."""
        poses = np.atleast_2d(poses)
        tolerance = self.bound_tolerance
        return np.any((poses < self.lower - tolerance) | (poses > self.upper + tolerance), axis=1)

    def check_poses(self, poses: object, *, name: str = "poses", out_of_bounds: str = "reject") -> np.ndarray:
        """:meth:`validate_poses`, then the bounds policy: ``"reject"`` raises ``ValueError`` naming the
        first DOF outside ``[lower, upper]``, ``"clip"`` clips into them. A value within
        :attr:`bound_tolerance` of a bound is that bound's float rounding and is set to it under either
        policy. Returns ``(N, D)`` float64."""
        if out_of_bounds not in OUT_OF_BOUNDS_POLICIES:
            raise ValueError(f"out_of_bounds must be one of {OUT_OF_BOUNDS_POLICIES}, got {out_of_bounds!r}")
        batch = self.validate_poses(poses, name=name)
        if not ((batch < self.lower).any() or (batch > self.upper).any()):  # the usual case, at the least cost
            return batch
        outside = self.out_of_bounds(batch)
        if not outside.any() or out_of_bounds == "clip":  # some value past a bound: onto it
            return np.clip(batch, self.lower, self.upper)
        row = batch[int(np.argmax(outside))]
        tolerance = self.bound_tolerance
        bad = np.flatnonzero((row < self.lower - tolerance) | (row > self.upper + tolerance))
        detail = ", ".join(f"{self.dof_names[i]}={float(row[i])!r} not in [{float(self.lower[i])!r}, "
                           f"{float(self.upper[i])!r}]" for i in bad[:4])
        raise ValueError(f"{name}: {int(outside.sum())} pose(s) outside the joint limits ({detail}); "
                         "keep poses within action_space or create the env with out_of_bounds='clip'")

    def check_pose(self, pose: object, *, name: str = "pose", out_of_bounds: str = "reject") -> np.ndarray:
        """One pose ``(D,)`` through :meth:`check_poses`; a new float64 array."""
        if np.ndim(pose) != 1 or np.shape(pose)[0] != self.dim:
            raise ValueError(f"{name} must be one pose of shape ({self.dim},) in mm and degrees, got shape "
                             f"{np.shape(pose)}")
        return self.check_poses(pose, name=name, out_of_bounds=out_of_bounds)[0].copy()

    def pose_at_centroid(self, observed_mm: np.ndarray, camera: Any) -> np.ndarray:
        """The rest pose with its translation at the 3-D centroid of the observed hand (mm).

        The centroid is the mean of the hand pixels of ``observed_mm`` ``(H, W)`` back-projected by
        ``camera``; the result is clipped into the bounds. With no hand pixels, the rest pose itself.
        """
        pose = self.rest_pose.copy()
        v, u = np.nonzero(observed_mm > 0)
        if u.size:
            centroid = camera.backproject(u, v, observed_mm[v, u]).mean(axis=0)
            pose[self.translation_dofs[:3]] = centroid[: len(self.translation_dofs[:3])]
        return np.clip(pose, self.lower, self.upper)

    @property
    def keypoint_names(self) -> tuple[str, ...]:
        """The names of :meth:`keypoints`' points (:data:`~hand_fit_env.keypoints.KEYPOINT_NAMES`): ``wrist``,
        then per finger (thumb first) its three joints and its tip."""
        return KEYPOINT_NAMES

    def with_shape(self, shape: HandShape | str | None, scene: Scene | None = None) -> HandModel:
        """This hand at ``shape`` and with ``scene`` around it (itself where both are its own; models made here
        are kept)."""
        shape = resolve_shape(shape)
        scene = None if scene is None or scene.is_empty else scene
        if shape == self.shape and scene == self.scene:
            return self
        if (shape, scene) not in self._shaped:  # None: the model as drawn, the hand alone
            self._shaped[shape, scene] = HandModel(self.path, shape, scene)
        return self._shaped[shape, scene]

    def keypoints(self, poses: np.ndarray, shape: HandShape | str | None = None) -> np.ndarray:
        """``(N, K, 3)`` float64 keypoints (:attr:`keypoint_names`) in mm in the camera frame (x right, y
        down, z forward) of ``poses`` ``(N, D)`` or ``(D,)`` (mm, degrees), for this hand or at ``shape``
        (default: this model's own shape). A ``(D,)`` pose gives ``(1, K, 3)``."""
        model = self if shape is None else self.with_shape(shape)
        batch = model.validate_poses(poses)
        if model._keypoints is None:
            model._keypoints = KeypointReader(model.mj_model)
        data = model._keypoint_data.get(threading.get_ident())
        if data is None:
            data = model._keypoint_data[threading.get_ident()] = mujoco.MjData(model.mj_model)
        out = np.empty((batch.shape[0], len(KEYPOINT_NAMES), 3))
        for i, qpos in enumerate(model.pose_to_qpos(batch)):
            data.qpos[:] = qpos
            mujoco.mj_kinematics(model.mj_model, data)
            out[i] = model._keypoints.read(data)
        return out

    def joint_angle_error_deg(self, estimate: np.ndarray, truth: np.ndarray) -> np.ndarray:
        """Joint-angle error of the paper's Table 1 and Fig. 5b (Li & Zhou 2014, section 5).

        Mean absolute difference in degrees over the finger DOF. ``estimate`` and
        ``truth`` are ``(..., D)``; returns ``(...)``.
        """
        diff = np.asarray(estimate)[..., self.finger_dofs] - np.asarray(truth)[..., self.finger_dofs]
        return np.mean(np.abs(diff), axis=-1)

    def dof_groups(self) -> dict[str, np.ndarray]:
        """Joint groups for per-group error reports, by DOF name: an ordered ``dict`` name -> indices.

        The groups, in this order (each holds the DOF whose names match; ``<f>`` is one of
        ``index``, ``middle``, ``ring``, ``little``):

        - ``"dip"``: ``<f>_dip_flex`` (degrees);
        - ``"pip"``: ``<f>_pip_flex`` (degrees);
        - ``"mcp_flex"``: ``<f>_mcp_flex`` (degrees);
        - ``"mcp_abd"``: ``<f>_mcp_abd`` (degrees);
        - ``"thumb"``: every ``thumb_*`` DOF (degrees);
        - ``"global_translation"``: ``global_tx``, ``global_ty``, ``global_tz`` (mm);
        - ``"global_rotation"``: ``global_rx``, ``global_ry``, ``global_rz`` (degrees).

        The groups are built from :attr:`dof_names` alone, so they are disjoint; for the bundled
        hand they cover all 26 DOF (4 + 4 + 4 + 4 + 4 + 3 + 3). A model with other joint names
        simply has fewer groups: a group none of whose names exist is left out, and DOF whose
        names match no group belong to none. Each value is a read-only ``int64`` array of pose
        indices in pose order.
        """
        fingers = "(index|middle|ring|little)"
        patterns = {
            "dip": rf"{fingers}_dip_flex",
            "pip": rf"{fingers}_pip_flex",
            "mcp_flex": rf"{fingers}_mcp_flex",
            "mcp_abd": rf"{fingers}_mcp_abd",
            "thumb": r"thumb_.+",
            "global_translation": r"global_t[xyz]",
            "global_rotation": r"global_r[xyz]",
        }
        groups: dict[str, np.ndarray] = {}
        for name, pattern in patterns.items():
            indices = np.array([i for i, dof in enumerate(self.dof_names) if re.fullmatch(pattern, dof)],
                               dtype=np.int64)
            if indices.size:
                indices.setflags(write=False)
                groups[name] = indices
        return groups


def _written_ranges(spec: mujoco.MjSpec) -> dict[str, np.ndarray]:
    """Each named joint's ``(2,)`` range as the MJCF writes it, converted to pose units: degrees for hinges
    (from radians only where the compiler's angle is radian), ``1000 * metres`` for slides rounded once
    from the written decimal (so ``0.35`` gives exactly 350 mm)."""
    ranges = {}
    for joint in spec.joints:
        low, high = (float(v) for v in joint.range)
        if joint.type == mujoco.mjtJoint.mjJNT_SLIDE:
            ranges[joint.name] = np.array([float(Decimal(repr(v)) * 1000) for v in (low, high)])
        else:
            ranges[joint.name] = np.array([low, high]) if spec.compiler.degree else np.degrees([low, high])
    return ranges


def _pose_bounds(m: mujoco.MjModel, names: tuple[str, ...], written: dict[str, np.ndarray], scale: np.ndarray,
                 offset: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(lower, upper)`` ``(D,)`` in pose units: the written range of each joint (plus a slide's body offset)
    where it agrees with the compiled one to 1e-9, else the compiled range converted (a range that only a
    default class or autolimits gives)."""
    compiled = scale[:, None] * np.asarray(m.jnt_range, dtype=np.float64) + offset[:, None]
    bounds = compiled.copy()
    for j, name in enumerate(names):
        if name in written:
            exact = written[name] + offset[j]
            if np.allclose(exact, compiled[j], rtol=1e-9, atol=1e-9):
                bounds[j] = exact
    return bounds[:, 0].copy(), bounds[:, 1].copy()
