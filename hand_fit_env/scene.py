"""What a depth camera sees around a hand: the forearm joined to it, a body or wall behind it, a table under it.

A :class:`Scene` is added to the MjSpec of the hand that *draws* a synthetic sequence (:func:`apply_scene`);
the tracker's model stays the hand alone. Its parts, in the camera frame (x right, y down, z forward, mm):

- **forearm**: a tapered limb fixed to the palm body (it follows the global pose, not the finger joints),
  from the palm's proximal face along the palm's +y axis (away from the fingers), as
  :data:`FOREARM_PIECES` capsules whose radii go from ``wrist_radius_mm`` to ``elbow_radius_mm`` over
  ``forearm_length_mm``; long enough to leave the image through its lower edge at the suite's depths;
- **body**: a wall-like slab facing the camera whose front face is at depth ``body_depth_mm``;
- **table**: a horizontal slab whose top face is at height ``table_height_mm`` (camera y; the hand rests on it
  where its lowest point reaches that height).

Each part is a box or capsule, which all three backends draw; they are in geom group 1 like the hand's.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from hand_fit_env.shape import PALM_BODY, PALM_BOX
from optimizers.checks import number

#: capsules that make up the tapered forearm
FOREARM_PIECES = 3
#: half-extent (mm) of the body and table slabs across the view, and their thickness
SLAB_HALF_MM = 3000.0
SLAB_THICKNESS_MM = 20.0
#: the table slab runs from this depth (mm) out to ``SLAB_HALF_MM`` farther
TABLE_NEAR_MM = 300.0
#: the colour of the scene's parts (the depth backends ignore it; pictures show it)
SCENE_RGBA = (0.75, 0.7, 0.65, 1.0)


@dataclass(frozen=True)
class Scene:
    """The surroundings a synthetic sequence is drawn with (module docstring); all lengths in mm.

    Attributes:
        forearm: whether the drawing hand has a forearm.
        forearm_length_mm: its length from the wrist (> 0).
        wrist_radius_mm, elbow_radius_mm: its radius at the wrist and at its far end (> 0).
        body_depth_mm: the depth of a body or wall facing the camera (its front face), or ``None``.
        table_height_mm: the camera-frame height (y, down) of a table's top face, or ``None``.
    """

    forearm: bool = False
    forearm_length_mm: float = 300.0
    wrist_radius_mm: float = 24.0
    elbow_radius_mm: float = 36.0
    body_depth_mm: float | None = None
    table_height_mm: float | None = None

    def __post_init__(self) -> None:
        for name in ("forearm_length_mm", "wrist_radius_mm", "elbow_radius_mm"):
            number(name, getattr(self, name), 0.0, exclusive_minimum=True)
        if self.body_depth_mm is not None:
            number("body_depth_mm", self.body_depth_mm, 0.0, exclusive_minimum=True)
        if self.table_height_mm is not None:
            number("table_height_mm", self.table_height_mm)

    @property
    def is_empty(self) -> bool:
        """Whether nothing is added to the hand."""
        return not self.forearm and self.body_depth_mm is None and self.table_height_mm is None

    def to_json(self) -> dict[str, Any]:
        """A JSON-friendly dict (every field)."""
        return {"forearm": self.forearm, "forearm_length_mm": self.forearm_length_mm,
                "wrist_radius_mm": self.wrist_radius_mm, "elbow_radius_mm": self.elbow_radius_mm,
                "body_depth_mm": self.body_depth_mm, "table_height_mm": self.table_height_mm}


def apply_scene(spec: Any, scene: Scene) -> None:
    """Add ``scene``'s parts to ``spec`` (a :class:`mujoco.MjSpec` of a hand with the bundled hand's palm body
    and box, before compiling; a shape already applied). ``ValueError`` where the palm is missing."""
    bodies = {b.name: b for b in spec.bodies}
    geoms = {g.name: g for g in spec.geoms}
    if PALM_BODY not in bodies or PALM_BOX not in geoms:
        raise ValueError(f"a Scene attaches to a hand with the bundled hand's {PALM_BODY!r} body and {PALM_BOX!r} "
                         "geom")
    if scene.forearm:
        box = geoms[PALM_BOX]
        wrist_y = float(np.asarray(box.pos)[1] + np.asarray(box.size)[1])  # the box's proximal face, metres
        _add_forearm(bodies[PALM_BODY], wrist_y, scene)
    world = spec.worldbody
    half, thick = SLAB_HALF_MM / 1000.0, SLAB_THICKNESS_MM / 2000.0
    if scene.body_depth_mm is not None:
        world.add_geom(name="scene_body", type=mujoco.mjtGeom.mjGEOM_BOX, size=[half, half, thick],
                       pos=[0.0, 0.0, scene.body_depth_mm / 1000.0 + thick], rgba=SCENE_RGBA, group=1,
                       contype=0, conaffinity=0)
    if scene.table_height_mm is not None:
        near = TABLE_NEAR_MM / 1000.0
        world.add_geom(name="scene_table", type=mujoco.mjtGeom.mjGEOM_BOX, size=[half, thick, half / 2.0],
                       pos=[0.0, scene.table_height_mm / 1000.0 + thick, near + half / 2.0], rgba=SCENE_RGBA,
                       group=1, contype=0, conaffinity=0)


def _add_forearm(palm: Any, wrist_y: float, scene: Scene) -> None:
    """:data:`FOREARM_PIECES` capsules on ``palm`` from ``wrist_y`` (metres, palm frame) along +y, each starting
    where the last ends, with radii stepping from the wrist's to the elbow's."""
    length = scene.forearm_length_mm / 1000.0
    radii = np.linspace(scene.wrist_radius_mm, scene.elbow_radius_mm, FOREARM_PIECES) / 1000.0
    for k, radius in enumerate(radii):
        start = wrist_y + length * k / FOREARM_PIECES + (radius / 2.0 if k == 0 else 0.0)  # a neck at the wrist
        end = wrist_y + length * (k + 1) / FOREARM_PIECES
        palm.add_geom(name=f"scene_forearm_{k}", type=mujoco.mjtGeom.mjGEOM_CAPSULE, size=[radius, 0.0, 0.0],
                      fromto=[0.0, start, 0.0, 0.0, end, 0.0], rgba=SCENE_RGBA, group=1, contype=0, conaffinity=0)
