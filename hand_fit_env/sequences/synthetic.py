"""Synthetic sequences of the paper's protocol: key poses, linearly interpolated."""

from __future__ import annotations

import numpy as np

from hand_fit_env.model import HandModel
from hand_fit_env.noise import DepthNoise
from hand_fit_env.render.base import DepthRenderer
from hand_fit_env.scene import Scene
from hand_fit_env.sequences.base import DepthSequence, DrawPose
from hand_fit_env.shape import HandShape, resolve_shape

PAPER_FRAMES_PER_SEGMENT = 50


def interpolate_key_poses(key_poses: np.ndarray, frames_per_segment: int | list[int]) -> np.ndarray:
    """Linear interpolation between consecutive key poses.

    Segment ``s`` runs from key ``s`` to key ``s + 1`` *inclusive* in
    ``frames_per_segment[s]`` frames (``alpha = j / (n - 1)``), so a segment ends
    exactly on its key pose and the next segment starts on it again.

    Args:
        key_poses: ``(K, D)`` with ``K >= 2``, mm and degrees.
        frames_per_segment: one int for every segment, or ``K - 1`` ints, each >= 2.

    Returns:
        ``(sum(frames_per_segment), D)`` float64 poses.
    """
    keys = np.asarray(key_poses, dtype=np.float64)
    if keys.ndim != 2 or keys.shape[0] < 2:
        raise ValueError(f"key_poses must be (K, D) with at least 2 key poses, got shape {keys.shape}")
    if not np.all(np.isfinite(keys)):
        raise ValueError("key_poses contain NaN or infinite values")
    counts = [frames_per_segment] * (keys.shape[0] - 1) if np.isscalar(frames_per_segment) else list(frames_per_segment)
    if len(counts) != keys.shape[0] - 1:
        raise ValueError(f"{keys.shape[0]} key poses need {keys.shape[0] - 1} segment lengths, got {len(counts)}")
    if any(int(n) != n or n < 2 for n in counts):
        raise ValueError(f"every segment needs an integer >= 2 frames, got {counts}")
    parts = []
    for s, n in enumerate(counts):
        alpha = np.linspace(0.0, 1.0, int(n))[:, None]
        parts.append((1.0 - alpha) * keys[s] + alpha * keys[s + 1])
    return np.concatenate(parts, axis=0)


def paper_key_poses(model: HandModel) -> np.ndarray:
    """Four key poses of the bundled hand (``(4, D)``, mm and degrees).

    Open hand facing the camera; a grasp with global rotation; spread fingers with
    a rolled palm; a pointing hand moved sideways. Together they exercise finger
    flexion, abduction, thumb motion, global rotation and translation.
    """
    def pose(**values: float) -> np.ndarray:
        p = model.rest_pose.copy()
        for name, value in values.items():
            p[model.index(name)] = value
        return p

    open_hand = pose()
    grasp = pose(
        global_tx=15.0, global_rx=-10.0, global_ry=25.0,
        index_mcp_flex=45.0, index_pip_flex=55.0, index_dip_flex=30.0,
        middle_mcp_flex=50.0, middle_pip_flex=60.0, middle_dip_flex=35.0,
        ring_mcp_flex=55.0, ring_pip_flex=60.0, ring_dip_flex=35.0,
        little_mcp_flex=60.0, little_pip_flex=55.0, little_dip_flex=30.0,
        thumb_tm_flex=30.0, thumb_tm_abd=25.0, thumb_mcp_flex=25.0, thumb_ip_flex=30.0,
    )
    spread = pose(
        global_ty=-20.0, global_tz=620.0, global_rx=15.0, global_rz=-25.0,
        index_mcp_abd=18.0, middle_mcp_abd=5.0, ring_mcp_abd=-12.0, little_mcp_abd=-22.0,
        index_mcp_flex=10.0, middle_mcp_flex=5.0, ring_mcp_flex=15.0, little_mcp_flex=20.0,
        thumb_tm_flex=-10.0, thumb_tm_abd=10.0, thumb_mcp_flex=10.0,
    )
    point = pose(
        global_tx=-30.0, global_ty=10.0, global_ry=-20.0, global_rz=10.0,
        index_mcp_flex=5.0, index_mcp_abd=5.0, index_pip_flex=5.0,
        middle_mcp_flex=70.0, middle_pip_flex=80.0, middle_dip_flex=45.0,
        ring_mcp_flex=70.0, ring_pip_flex=80.0, ring_dip_flex=45.0, ring_mcp_abd=-5.0,
        little_mcp_flex=70.0, little_pip_flex=75.0, little_dip_flex=40.0, little_mcp_abd=-10.0,
        thumb_tm_flex=35.0, thumb_tm_abd=30.0, thumb_mcp_flex=35.0, thumb_ip_flex=40.0,
    )
    return np.stack([open_hand, grasp, spread, point])


class SyntheticSequence:
    """Depth frames drawn from ground-truth poses by the renderer the env uses.

    Args:
        poses: ``(T, D)`` ground truth, mm and degrees.
        name: shown in results.
        noise: a :class:`~hand_fit_env.noise.DepthNoise` (:class:`~hand_fit_env.noise.SensorNoise`, Kinect v1, or a
            model of :mod:`hand_fit_env.sensors`) the environment applies to
            each drawn frame, seeded by ``reset(seed=...)``; ``None`` for clean frames.
        shape: a :class:`~hand_fit_env.shape.HandShape` (or its file) the frames are drawn at, whatever the
            tracker's shape (a mismatch puts ``E = 0`` out of reach); ``None``: the environment's own hand.
            The suite's sequences are drawn by the bundled hand (``HandShape()``) or a population member.
        scene: a :class:`~hand_fit_env.scene.Scene` drawn around the hand (a forearm, a body behind, a table),
            or ``None``: the hand alone. The tracker's model stays the hand alone.
        jumps: the frames the hand arrives at without a motion in between (``+jump``, ``+leave``), in order.
        absent: the frames the hand is out of view (``+leave``); their errors say nothing of a tracker.

    Frames are rendered on demand with the environment's ``draw`` (one render per
    frame), so the observed depth comes from the same camera and renderer as the
    hypotheses, and from the same model unless ``shape`` says otherwise.
    """

    camera = None

    def __init__(self, poses: np.ndarray, name: str = "synthetic", noise: DepthNoise | None = None,
                 shape: HandShape | None = None, scene: Scene | None = None, jumps: tuple[int, ...] = (),
                 absent: tuple[int, ...] = ()) -> None:
        poses = np.asarray(poses, dtype=np.float64)
        if poses.ndim != 2 or poses.shape[0] == 0:
            raise ValueError(f"poses must be a non-empty (T, D) array, got shape {poses.shape}")
        if not np.all(np.isfinite(poses)):
            raise ValueError("poses contain NaN or infinite values")
        self.ground_truth = poses
        self.ground_truth.setflags(write=False)
        self.name = name
        if noise is not None and not isinstance(noise, DepthNoise):
            raise TypeError(f"noise must be a hand_fit_env.noise.DepthNoise (SensorNoise, or a model of "
                            f"hand_fit_env.sensors) or None, got {type(noise).__name__}")
        self.noise = noise
        #: the shape the frames are drawn at: ``HandShape()`` is the bundled hand as drawn, whatever shape the
        #: tracker has; ``None``: the environment's own hand, so ``E = 0`` is reachable
        self.shape = None if shape is None else (resolve_shape(shape) or HandShape())
        if scene is not None and not isinstance(scene, Scene):
            raise TypeError(f"scene must be a hand_fit_env.scene.Scene or None, got {type(scene).__name__}")
        #: what the frames show around the hand (a forearm, a body, a table), or ``None``: the hand alone
        self.scene = None if scene is None or scene.is_empty else scene
        frames = poses.shape[0]
        for label, values in (("jumps", jumps), ("absent", absent)):
            if any(not isinstance(v, (int, np.integer)) or not 0 <= v < frames for v in values):
                raise ValueError(f"{label} must be frame indices in 0..{frames - 1}, got {values!r}")
        #: frames the hand arrives at without a motion in between; frames it is out of view
        self.jumps, self.absent = tuple(int(v) for v in jumps), tuple(int(v) for v in absent)

    @classmethod
    def from_key_poses(
        cls, key_poses: np.ndarray, frames_per_segment: int | list[int], name: str = "synthetic"
    ) -> SyntheticSequence:
        """A sequence interpolating ``key_poses`` (see :func:`interpolate_key_poses`)."""
        return cls(interpolate_key_poses(key_poses, frames_per_segment), name=name)

    @classmethod
    def paper(cls, model: HandModel, frames_per_segment: int = PAPER_FRAMES_PER_SEGMENT,
              noise: DepthNoise | None = None) -> SyntheticSequence:
        """``"paper-synthetic"``: 3 segments of 50 frames between :func:`paper_key_poses`;
        with ``noise``, ``"paper-synthetic-noisy"``."""
        poses = interpolate_key_poses(paper_key_poses(model), frames_per_segment)
        return cls(poses, name="paper-synthetic" if noise is None else "paper-synthetic-noisy", noise=noise)

    def __len__(self) -> int:
        return self.ground_truth.shape[0]

    def observed_depth(self, t: int, draw: DrawPose) -> np.ndarray:
        return draw(self.ground_truth[t])

    def render(self, renderer: DepthRenderer) -> DepthSequence:
        """All frames rendered at full frame as an in-memory :class:`DepthSequence` ``(T, H, W)``, with the
        ground truth's keypoints on the renderer's hand (clean: the noise, if any, is the environment's to
        apply per seed). ``renderer`` draws this sequence's ``shape`` and ``scene`` if it has them."""
        model = renderer.model
        if self.shape is not None and model.shape != resolve_shape(self.shape):
            raise ValueError(f"sequence {self.name!r} is drawn at its own shape; render it with a renderer of "
                             "HandModel(shape=sequence.shape)")
        if self.scene is not None and model.scene != self.scene:
            raise ValueError(f"sequence {self.name!r} is drawn with its scene; render it with a renderer of "
                             "HandModel(shape=sequence.shape, scene=sequence.scene)")
        try:
            names, keypoints = model.keypoint_names, model.keypoints(self.ground_truth)
        except ValueError:  # a hand without the bundled hand's names has no keypoints
            names, keypoints = None, None
        return DepthSequence(renderer.render(self.ground_truth), renderer.camera, self.ground_truth, self.name,
                             keypoints=keypoints, keypoint_names=names)
