"""The benchmark suite: the paper's synthetic sequence and three harder ones, each also noisy.

The paper's sequence (Li & Zhou 2014, section 5) moves slowly, keeps the palm towards
the camera and never puts one finger in front of another. The suite adds one sequence
for each of those:

==================  ======  ===============================================================
name                frames  what it tests; its largest frame-to-frame change
==================  ======  ===============================================================
paper-synthetic     150     the paper's protocol; 1.63 deg, 0.6 mm
fast-motion         51      the same key poses in a third of the frames; 5.0 deg, 1.9 mm
wrist-turn          60      the palm turned 100 deg about the forearm, fingers occluding
                            one another edge-on; 3.4 deg, 1.0 mm
crossing-fingers    50      a fist closing with the thumb crossing in front of the fingers,
                            tilted so that curled fingers hide one another; 2.1 deg, 0.4 mm
==================  ======  ===============================================================

The largest change is the largest ``|pose[t+1] - pose[t]|`` over the angle DOF (degrees)
and over the translation DOF (millimetres). Each name with ``-noisy`` appended is the
same ground truth with the default :class:`~hand_fit_env.noise.SensorNoise` (Kinect v1),
seeded by the environment's ``reset(seed=...)``; with ``-tof`` or ``-stereo`` instead, with the
time-of-flight or active-stereo model of :mod:`hand_fit_env.sensors` (any suite name, scenes and shapes
included; the groups list the ``-noisy`` ones). All sequences are deterministic and
within the bundled hand's joint limits; they are written for the bundled hand's DOF names.

**Shape mismatch.** Every suite motion also exists drawn by another hand: ``<motion>@shape<k>`` (and
``<motion>@shape<k>-noisy``) is the motion drawn at :func:`population_shape` ``k`` of a seeded population
of hand shapes of the bundled hand (segment lengths and finger widths within +-15 %, the palm within
+-10 %, the thumb's base within +-5 mm), while the tracker keeps its own shape. There ``E = 0`` is out of
reach, as with a real hand. :data:`SHAPE_SUITE` (``--sequence shapes``) is one motion per member:
``k`` drives motion ``k mod 4`` of the suite, each clean and noisy.

**Scenes.** A depth camera never sees a hand alone. ``<motion>+arm`` is the motion drawn by a hand with a
forearm (:class:`~hand_fit_env.scene.Scene`: a tapered limb fixed to the palm that leaves the image through its
lower edge); ``+body`` adds a body or wall facing the camera :data:`DEFAULT_BODY_BEHIND_MM` behind the palm's
first-frame depth (``+body<mm>`` at another distance, 150 to 500 mm); ``+table`` a horizontal table whose top
touches the hand's lowest keypoint over the sequence (plus :data:`TABLE_CONTACT_MM`), without the forearm. The
parts follow ``@shape<k>`` and come before ``-noisy``: ``wrist-turn@shape2+arm+body-noisy``. The tracker's model
stays the hand alone, and the segmentation of a recording applies (the band of ``segment_band_mm="auto"``).
:data:`SCENE_SUITE` (``--sequence scenes``) is every motion with ``+arm``, ``+arm+body`` and ``+table``, each
clean and noisy.

**Events.** ``+jump`` (the hand jumps 100 mm and 60 degrees in the middle frame) and ``+leave`` (it is out of
view for 8 frames and comes back) come last among the parts (:mod:`~hand_fit_env.sequences.events`), not with
``+table``: ``paper-synthetic+arm+jump-noisy``. :data:`EVENT_SUITE` (``--sequence events``) is every motion with
``+arm+jump`` and ``+arm+leave``, clean and noisy.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from hand_fit_env.model import HandModel
from hand_fit_env.noise import DepthNoise
from hand_fit_env.scene import Scene
from hand_fit_env.sensors import NOISE_PRESETS
from hand_fit_env.sequences.events import EVENT_PARTS, apply_event
from hand_fit_env.sequences.foreign import FOREIGN_SEQUENCES
from hand_fit_env.sequences.synthetic import PAPER_FRAMES_PER_SEGMENT, SyntheticSequence, paper_key_poses
from hand_fit_env.shape import HandShape
from optimizers.checks import integer

NOISY_SUFFIX = "-noisy"
#: a suite name's last part names its sensor's noise (:data:`~hand_fit_env.sensors.NOISE_PRESETS`)
NOISE_SUFFIXES = {NOISY_SUFFIX: "kinect-v1", "-tof": "tof", "-stereo": "stereo"}
SHAPE_INFIX = "@shape"
#: the scene parts of a suite name, in the order they are written
ARM_PART, BODY_PART, TABLE_PART = "+arm", "+body", "+table"
#: ``+body`` without a number: the body's front this far (mm) behind the palm's first-frame depth
DEFAULT_BODY_BEHIND_MM = 300.0
#: ``+body<mm>`` takes distances in this range (mm)
BODY_BEHIND_RANGE_MM = (150.0, 500.0)
#: ``+table``: the table's top this far (mm) below the hand's lowest keypoint (the heel and the fingertips'
#: surface reach about that far past the keypoints), so that the hand rests on it
TABLE_CONTACT_MM = 6.0
#: members of the shape population in :data:`SHAPE_SUITE`, and its seed
POPULATION_SIZE = 5
POPULATION_SEED = 20261215


def _posed(model: HandModel, **values: float) -> np.ndarray:
    pose = model.rest_pose.copy()
    for name, value in values.items():
        pose[model.index(name)] = value
    return pose


def _fingers(mcp: float, pip: float, dip: float) -> dict[str, float]:
    """The same flexion (degrees) of the four fingers' MCP, PIP and DIP joints."""
    return {f"{finger}_{joint}_flex": angle for finger in ("index", "middle", "ring", "little")
            for joint, angle in (("mcp", mcp), ("pip", pip), ("dip", dip))}


def wrist_turn_key_poses(model: HandModel) -> np.ndarray:
    """``(3, D)``: a lightly curled open hand; turned 100 deg about the forearm (``global_ry``)
    and moved sideways, so that the palm is seen edge-on and the fingers hide one another;
    turned back to 40 deg and tilted 30 deg (``global_rx``) with the fingers half closed."""
    start = _posed(model, **_fingers(10.0, 15.0, 5.0), thumb_tm_abd=15.0)
    turned = _posed(model, global_tx=20.0, global_ry=100.0, global_rz=-10.0, **_fingers(25.0, 35.0, 15.0),
                    thumb_tm_abd=30.0, thumb_mcp_flex=15.0)
    tilted = _posed(model, global_tx=-10.0, global_ty=15.0, global_rx=-30.0, global_ry=40.0,
                    **_fingers(45.0, 60.0, 30.0), thumb_tm_flex=25.0, thumb_tm_abd=40.0, thumb_ip_flex=20.0)
    return np.stack([start, turned, tilted])


def crossing_fingers_key_poses(model: HandModel) -> np.ndarray:
    """``(3, D)``: an open hand; fingers half closed while the thumb sweeps across the palm;
    a fist with the thumb in front of the index and middle fingers, the hand tilted 35 deg
    (``global_rx``) and turned 20 deg (``global_ry``) so that the curled fingers overlap in depth."""
    open_hand = _posed(model)
    closing = _posed(model, global_rx=-15.0, **_fingers(40.0, 50.0, 25.0), index_mcp_abd=-8.0,
                     middle_mcp_abd=-8.0, ring_mcp_abd=5.0, thumb_tm_flex=30.0, thumb_tm_abd=45.0,
                     thumb_mcp_flex=20.0)
    fist = _posed(model, global_ty=10.0, global_rx=-35.0, global_ry=20.0, **_fingers(80.0, 95.0, 60.0),
                  index_mcp_abd=-14.0, middle_mcp_abd=-14.0, ring_mcp_abd=5.0, little_mcp_abd=5.0,
                  thumb_tm_flex=50.0, thumb_tm_abd=70.0, thumb_mcp_flex=40.0, thumb_ip_flex=30.0)
    return np.stack([open_hand, closing, fist])


@dataclass(frozen=True)
class SuiteEntry:
    """One clean sequence of the suite: its key poses, frames per segment, and what it tests."""

    name: str
    key_poses: Callable[[HandModel], np.ndarray]
    frames_per_segment: int
    description: str
    #: documented largest frame-to-frame change over the angle DOF (deg) and the translation DOF (mm)
    largest_step_deg: float
    largest_step_mm: float

    def sequence(self, model: HandModel, noise: DepthNoise | None = None, member: int | None = None,
                 scene_parts: tuple[str, ...] = (), event: str | None = None) -> SyntheticSequence:
        """The motion for ``model``'s DOF; with ``noise``, the noisy variant; with ``member``, drawn at
        :func:`population_shape` ``member``; with ``scene_parts`` (e.g. ``("+arm", "+body")``), drawn with that
        scene (:func:`scene_of`); with ``event`` (``"+jump"``, ``"+leave"``), with that event
        (:func:`~hand_fit_env.sequences.events.apply_event`)."""
        poses = SyntheticSequence.from_key_poses(self.key_poses(model), self.frames_per_segment).ground_truth
        name = self.name + ("" if member is None else f"{SHAPE_INFIX}{member}") + "".join(scene_parts)
        name += ("" if event is None else event) + _noise_suffix(noise)
        shape = HandShape() if member is None else population_shape(member)  # the data do not follow the tracker
        scene = scene_of(scene_parts, poses, model.with_shape(shape)) if scene_parts else None
        happened = None if event is None else apply_event(event, poses, model.dof_names)
        if happened is None:
            return SyntheticSequence(poses.copy(), name=name, noise=noise, shape=shape, scene=scene)
        return SyntheticSequence(happened.poses, name=name, noise=noise, shape=shape, scene=scene,
                                 jumps=happened.jumps, absent=happened.absent)


def scene_of(parts: tuple[str, ...], poses: np.ndarray, hand: HandModel) -> Scene:
    """The :class:`~hand_fit_env.scene.Scene` of a suite name's scene parts for ``poses`` ``(T, D)`` drawn by
    ``hand`` (module docstring): ``+body`` behind the palm's first-frame depth, ``+table`` under the lowest
    keypoint. ``ValueError`` for a part it does not know or a body distance out of range."""
    body = table = None
    for part in parts:
        if part.startswith(BODY_PART):
            behind = _body_distance(part)
            body = float(poses[0, hand.index("global_tz")]) + behind
        elif part == TABLE_PART:
            table = float(np.max(hand.keypoints(poses)[..., 1])) + TABLE_CONTACT_MM
        elif part != ARM_PART:
            raise ValueError(f"unknown scene part {part!r}; expected {ARM_PART}, {BODY_PART}[<mm>] or {TABLE_PART}")
    return Scene(forearm=ARM_PART in parts, body_depth_mm=body, table_height_mm=table)


def _body_distance(part: str) -> float:
    """The distance (mm) of a ``+body`` or ``+body<mm>`` part; ``ValueError`` outside the range."""
    digits = part[len(BODY_PART):]
    if not digits:
        return DEFAULT_BODY_BEHIND_MM
    low, high = BODY_BEHIND_RANGE_MM
    if not (digits.isdigit() and str(int(digits)) == digits and low <= int(digits) <= high):
        raise ValueError(f"{part!r}: a body's distance is {BODY_PART}<mm> with a whole number of mm in "
                         f"{low:g}..{high:g}, e.g. {BODY_PART}300")
    return float(digits)


SUITE_ENTRIES = (
    SuiteEntry("paper-synthetic", paper_key_poses, PAPER_FRAMES_PER_SEGMENT,
               "the paper's protocol (section 5)", 1.63, 0.6),
    SuiteEntry("fast-motion", paper_key_poses, 17, "the paper's key poses in a third of the frames", 5.0, 1.9),
    SuiteEntry("wrist-turn", wrist_turn_key_poses, 30,
               "the palm turned 100 deg about the forearm, fingers occluding one another edge-on", 3.4, 1.0),
    SuiteEntry("crossing-fingers", crossing_fingers_key_poses, 25,
               "a fist closing with the thumb crossing in front of the tilted, curled fingers", 2.1, 0.4),
)

#: the suite: each entry, then its noisy variant
SUITE = tuple(name for entry in SUITE_ENTRIES for name in (entry.name, entry.name + NOISY_SUFFIX))

#: the shape-mismatch suite: member k of the population drives motion k mod 4, clean then noisy
SHAPE_SUITE = tuple(name for k in range(POPULATION_SIZE)
                    for base in (f"{SUITE_ENTRIES[k % len(SUITE_ENTRIES)].name}{SHAPE_INFIX}{k}",)
                    for name in (base, base + NOISY_SUFFIX))

#: the scene suite: every motion with a forearm, with a forearm and a body behind, on a table; clean then noisy
SCENE_SUITE = tuple(f"{entry.name}{parts}{noisy}" for entry in SUITE_ENTRIES
                    for parts in (ARM_PART, ARM_PART + BODY_PART, TABLE_PART) for noisy in ("", NOISY_SUFFIX))

#: the event suite: every motion with a forearm and a jump, with a forearm leaving the view; clean then noisy
EVENT_SUITE = tuple(f"{entry.name}{ARM_PART}{event}{noisy}" for entry in SUITE_ENTRIES
                    for event in EVENT_PARTS for noisy in ("", NOISY_SUFFIX))

#: names that stand for several sequences (``hand-fit bench --sequence suite``)
SEQUENCE_GROUPS = {"suite": SUITE, "shapes": SHAPE_SUITE, "scenes": SCENE_SUITE, "events": EVENT_SUITE,
                   "foreign": FOREIGN_SEQUENCES}


def population_shape(member: int) -> HandShape:
    """Member ``member`` (an integer >= 0) of the seeded population of hand shapes: per hand a size
    ``U(0.92, 1.08)``; each segment's length that size times ``1 + N(0, 0.04)``, clipped to +-15 %; each
    finger's width ``U(0.85, 1.15)``; the palm's length, width and thickness ``U(0.9, 1.1)``; the thumb's
    base ``U(-5, 5)`` mm per axis. Deterministic: ``default_rng([POPULATION_SEED, member])``."""
    member = integer("member", member, minimum=0)
    rng = np.random.default_rng([POPULATION_SEED, member])
    size = rng.uniform(0.92, 1.08)
    lengths = np.clip(size * (1.0 + rng.normal(0.0, 0.04, (5, 3))), 0.85, 1.15)
    widths = rng.uniform(0.85, 1.15, 5)
    palm = rng.uniform(0.9, 1.1, 3)
    return HandShape(lengths, widths, palm[0], palm[1], palm[2], rng.uniform(-5.0, 5.0, 3))


def _scene_parts(base: str) -> tuple[str, tuple[str, ...], str | None] | None:
    """``(the name before its scene parts, the parts, the event or None)``, or ``None`` where they are not
    written as the module docstring says (``+arm``, then ``+body[<mm>]``, then ``+table``, then an event;
    ``+table`` without ``+arm`` or an event)."""
    head, *rest = base.split("+")
    parts = tuple(f"+{part}" for part in rest)
    event = parts[-1] if parts and parts[-1] in EVENT_PARTS else None
    parts = parts[:-1] if event is not None else parts
    kinds = [ARM_PART if p == ARM_PART else TABLE_PART if p == TABLE_PART else BODY_PART
             if p.startswith(BODY_PART) else None for p in parts]
    order = [k for k in (ARM_PART, BODY_PART, TABLE_PART) if k in kinds]
    if None in kinds or kinds != order or (TABLE_PART in kinds and (ARM_PART in kinds or event is not None)):
        return None
    return head, parts, event


def _parse(name: str) -> tuple[SuiteEntry, str | None, int | None, tuple[str, ...], str | None] | None:
    """``(entry, noise preset or None, member, scene parts, event)`` of a suite name, or ``None``."""
    suffix = next((s for s in NOISE_SUFFIXES if name.endswith(s)), None)
    noisy = None if suffix is None else NOISE_SUFFIXES[suffix]
    base = name if suffix is None else name[: -len(suffix)]
    split = _scene_parts(base)
    if split is None:
        return None
    base, parts, event = split
    motion, infix, member = base.partition(SHAPE_INFIX)
    if infix and not (member.isdigit() and str(int(member)) == member):
        return None
    entry = next((e for e in SUITE_ENTRIES if e.name == motion), None)
    return None if entry is None else (entry, noisy, int(member) if infix else None, parts, event)


def _noise_suffix(noise: DepthNoise | None) -> str:
    """The name's suffix for ``noise``: ``""`` clean, a preset's (:data:`NOISE_SUFFIXES`), ``-noisy`` for any
    other model."""
    if noise is None:
        return ""
    return next((s for s, preset in NOISE_SUFFIXES.items() if NOISE_PRESETS[preset] == noise), NOISY_SUFFIX)


def is_suite_name(name: str) -> bool:
    """True for a name of :data:`SUITE`, ``<motion>@shape<k>`` or either with scene parts (with or without
    ``-noisy``)."""
    return _parse(name) is not None


def suite_sequence(name: str, model: HandModel) -> SyntheticSequence | None:
    """The suite's sequence ``name`` for ``model`` (:data:`SUITE`, or any ``<motion>@shape<k>`` with or
    without ``-noisy``), or ``None`` if ``name`` is none of them."""
    parsed = _parse(name)
    if parsed is None:
        return None
    entry, preset, member, parts, event = parsed
    return entry.sequence(model, None if preset is None else NOISE_PRESETS[preset], member, parts, event)


def largest_steps(poses: np.ndarray, model: HandModel) -> tuple[float, float]:
    """The largest ``|pose[t+1] - pose[t]|`` of ``(T, D)`` poses over the angle DOF (deg) and over
    the translation DOF (mm); 0 for a single frame."""
    poses = np.asarray(poses, dtype=np.float64)
    if poses.shape[0] < 2:
        return 0.0, 0.0
    steps = np.abs(np.diff(poses, axis=0)).max(axis=0)
    translations = np.asarray(model.translation_dofs)
    angles = np.setdiff1d(np.arange(poses.shape[1]), translations)
    return float(steps[angles].max(initial=0.0)), float(steps[translations].max(initial=0.0))
