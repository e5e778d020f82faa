"""The hand's shape as parameters: :class:`HandShape`, applied to the bundled MJCF before it is compiled.

Real hands differ from the model in shape; trackers of the field fit the shape to each user (Taylor et al.,
SIGGRAPH 2016; Tkach et al., SIGGRAPH Asia 2017). A :class:`HandShape` scales the bundled hand's parts:

- ``lengths`` ``(5, 3)``: per finger (:data:`FINGERS`, thumb first) and segment (:data:`SEGMENTS`, from the
  base: the thumb's metacarpal, proximal and distal phalanx; the other fingers' proximal, middle and
  distal phalanx; their metacarpals lie inside the palm), the scale of the segment's length;
- ``widths`` ``(5,)``: per finger, the scale of its segments' radii;
- ``palm_length``, ``palm_width``, ``palm_thickness``: scales of the palm along the fingers (y), across
  them (x) and through the palm (z), which also move the finger bases;
- ``thumb_base_mm`` ``(3,)``: where the thumb's base sits relative to the scaled palm, an offset in mm in
  the palm's frame (x towards the thumb side, y towards the wrist, z towards the back of the hand).

The identity, ``HandShape()``, is the bundled hand as drawn. Scales lie within :data:`SCALE_BOUNDS`
(anatomical: 0.75-1.3 of the bundled adult hand), the thumb's offset within :data:`THUMB_BASE_BOUND_MM`.
:func:`apply_shape` edits an :class:`mujoco.MjSpec` of a hand with the bundled hand's body and geom names;
MuJoCo's compiler then derives everything else (geom frames, bounding volumes), so every backend that draws
the compiled model draws the shaped hand.

The JSON form (``--shape FILE``, ``run.json``, job files)::

    {"lengths": {"thumb": [1, 1, 1], "index": [1.05, 1, 1], "middle": [...], "ring": [...], "little": [...]},
     "widths": {"thumb": 1, "index": 1, "middle": 1, "ring": 1, "little": 1},
     "palm": {"length": 1, "width": 1, "thickness": 1},
     "thumb_base_mm": [0, 0, 0]}

Missing entries are the identity's; unknown keys are an error.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hand_fit_env.files import read_json, write_atomic
from optimizers.checks import float_array, number

FINGERS = ("thumb", "index", "middle", "ring", "little")
SEGMENTS = {"thumb": ("metacarpal", "proximal", "distal"), **{f: ("proximal", "middle", "distal")
                                                              for f in FINGERS[1:]}}
#: anatomical range of every scale (lengths, widths, palm)
SCALE_BOUNDS = (0.75, 1.3)
#: the thumb base's offset from its place on the scaled palm, per axis (mm)
THUMB_BASE_BOUND_MM = 15.0
#: the palm's geoms: the box and the heel capsule
PALM_BODY, PALM_BOX, PALM_HEEL = "palm", "palm", "palm_heel"


@dataclass(frozen=True, eq=False)
class HandShape:
    """Scales of the bundled hand's parts and the thumb base's offset (see the module docstring).

    Attributes:
        lengths: ``(5, 3)`` float64 segment-length scales, rows :data:`FINGERS`, columns from the base.
        widths: ``(5,)`` float64 radius scales per finger.
        palm_length, palm_width, palm_thickness: palm scales.
        thumb_base_mm: ``(3,)`` float64 offset of the thumb's base in the palm frame, mm.
    """

    lengths: np.ndarray = field(default_factory=lambda: np.ones((5, 3)))
    widths: np.ndarray = field(default_factory=lambda: np.ones(5))
    palm_length: float = 1.0
    palm_width: float = 1.0
    palm_thickness: float = 1.0
    thumb_base_mm: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        lengths = float_array("lengths", self.lengths, "(5, 3)")
        widths = float_array("widths", self.widths, "(5,)")
        thumb = float_array("thumb_base_mm", self.thumb_base_mm, "(3,)")
        if lengths.shape != (5, 3) or widths.shape != (5,) or thumb.shape != (3,):
            raise ValueError(f"HandShape needs lengths (5, 3), widths (5,) and thumb_base_mm (3,); got "
                             f"{lengths.shape}, {widths.shape}, {thumb.shape}")
        low, high = SCALE_BOUNDS
        scales = {"lengths": lengths, "widths": widths, "palm_length": self.palm_length,
                  "palm_width": self.palm_width, "palm_thickness": self.palm_thickness}
        for name, value in scales.items():
            value = float_array(name, value)
            if np.any(value < low) or np.any(value > high):
                raise ValueError(f"{name} must be scales within [{low}, {high}] of the bundled hand, got {value}")
        if np.any(np.abs(thumb) > THUMB_BASE_BOUND_MM):
            raise ValueError(f"thumb_base_mm must lie within +-{THUMB_BASE_BOUND_MM} mm per axis, got {thumb}")
        for name, value in (("lengths", lengths), ("widths", widths), ("thumb_base_mm", thumb)):
            value = value.copy()
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        for name in ("palm_length", "palm_width", "palm_thickness"):
            object.__setattr__(self, name, float(getattr(self, name)))

    # ------------------------------------------------------------------ as a vector (calibration)
    @staticmethod
    def parameter_names() -> tuple[str, ...]:
        """The names of :meth:`to_vector`'s 26 entries."""
        names = [f"{f}_{s}_length" for f in FINGERS for s in SEGMENTS[f]]
        names += [f"{f}_width" for f in FINGERS]
        names += ["palm_length", "palm_width", "palm_thickness", "thumb_base_x_mm", "thumb_base_y_mm",
                  "thumb_base_z_mm"]
        return tuple(names)

    def to_vector(self) -> np.ndarray:
        """``(26,)`` float64: the lengths row by row, the widths, the palm scales, the thumb offset (mm)."""
        return np.concatenate([self.lengths.ravel(), self.widths,
                               [self.palm_length, self.palm_width, self.palm_thickness], self.thumb_base_mm])

    @classmethod
    def from_vector(cls, vector: np.ndarray) -> HandShape:
        """The inverse of :meth:`to_vector`."""
        v = float_array("shape vector", vector, "(26,)")
        if v.shape != (26,):
            raise ValueError(f"a shape vector has 26 entries ({', '.join(cls.parameter_names())}), got {v.shape}")
        return cls(v[:15].reshape(5, 3), v[15:20], float(v[20]), float(v[21]), float(v[22]), v[23:26])

    @staticmethod
    def bounds() -> tuple[np.ndarray, np.ndarray]:
        """``(lower, upper)``, each ``(26,)``, of :meth:`to_vector`."""
        low, high = SCALE_BOUNDS
        lower = np.concatenate([np.full(23, low), np.full(3, -THUMB_BASE_BOUND_MM)])
        upper = np.concatenate([np.full(23, high), np.full(3, THUMB_BASE_BOUND_MM)])
        return lower, upper

    @property
    def is_identity(self) -> bool:
        """True for the bundled hand as drawn."""
        return bool(np.array_equal(self.to_vector(), HandShape().to_vector()))

    def __eq__(self, other: object) -> bool:
        return isinstance(other, HandShape) and bool(np.array_equal(self.to_vector(), other.to_vector()))

    def __hash__(self) -> int:
        return hash(self.to_vector().tobytes())

    def __repr__(self) -> str:
        if self.is_identity:
            return "HandShape()"
        return f"HandShape.from_json({self.to_json()!r})"

    # ------------------------------------------------------------------ JSON
    def to_json(self) -> dict[str, Any]:
        """The documented JSON form (module docstring)."""
        return {"lengths": {f: [float(v) for v in self.lengths[i]] for i, f in enumerate(FINGERS)},
                "widths": {f: float(self.widths[i]) for i, f in enumerate(FINGERS)},
                "palm": {"length": self.palm_length, "width": self.palm_width, "thickness": self.palm_thickness},
                "thumb_base_mm": [float(v) for v in self.thumb_base_mm]}

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> HandShape:
        """A shape from its JSON form; missing entries are the identity's, unknown keys a ``ValueError``."""
        if not isinstance(data, dict):
            raise ValueError(f"a hand shape is a JSON object (lengths, widths, palm, thumb_base_mm), got {data!r}")
        _known("hand shape", data, ("lengths", "widths", "palm", "thumb_base_mm"))
        lengths, widths = np.ones((5, 3)), np.ones(5)
        _known("lengths", data.get("lengths", {}), FINGERS)
        _known("widths", data.get("widths", {}), FINGERS)
        for i, finger in enumerate(FINGERS):
            if finger in data.get("lengths", {}):
                lengths[i] = _entries(f"lengths.{finger}", data["lengths"][finger], 3)
            if finger in data.get("widths", {}):
                widths[i] = number(f"widths.{finger}", data["widths"][finger])
        palm = data.get("palm", {})
        _known("palm", palm, ("length", "width", "thickness"))
        scales = [number(f"palm.{k}", palm[k]) if k in palm else 1.0 for k in ("length", "width", "thickness")]
        thumb = _entries("thumb_base_mm", data["thumb_base_mm"], 3) if "thumb_base_mm" in data else np.zeros(3)
        return cls(lengths, widths, *scales, thumb)

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> HandShape:
        """A shape from a JSON file; ``ValueError`` naming the file for anything unreadable."""
        path = Path(path)
        try:
            data = read_json(path)
        except (OSError, ValueError) as exc:
            raise ValueError(f"{path}: not a readable hand-shape JSON file ({exc})") from exc
        try:
            return cls.from_json(data)
        except (ValueError, TypeError) as exc:
            raise ValueError(f"{path}: {exc}") from exc

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the JSON form to ``path`` (atomically)."""
        return write_atomic(path, json.dumps(self.to_json(), indent=1) + "\n")


def _entries(name: str, value: Any, count: int) -> np.ndarray:
    """``value`` as ``count`` finite numbers (a JSON list); ``ValueError`` naming ``name`` otherwise."""
    if not isinstance(value, (list, tuple)) or len(value) != count:
        raise ValueError(f"{name} must be a list of {count} numbers, got {value!r}")
    return np.array([number(f"{name}[{k}]", v) for k, v in enumerate(value)])


def _known(what: str, data: Any, keys: tuple[str, ...]) -> None:
    if not isinstance(data, dict):
        raise ValueError(f"{what} must be a JSON object with keys {list(keys)}, got {data!r}")
    unknown = sorted(set(data) - set(keys))
    if unknown:
        raise ValueError(f"{what}: unknown keys {unknown}; expected {list(keys)}")


def resolve_shape(shape: HandShape | str | os.PathLike[str] | None) -> HandShape | None:
    """``shape`` as a :class:`HandShape`: a path is read (:meth:`HandShape.load`); the identity and
    ``None`` are ``None`` (the model as drawn)."""
    if shape is None:
        return None
    if isinstance(shape, (str, os.PathLike)):
        shape = HandShape.load(shape)
    if not isinstance(shape, HandShape):
        raise TypeError(f"shape must be a HandShape, a path to its JSON file, or None; got {shape!r}")
    return None if shape.is_identity else shape


def apply_shape(spec: Any, shape: HandShape) -> None:
    """Scale the parts of ``spec`` (a :class:`mujoco.MjSpec` of a hand with the bundled hand's body and geom
    names, before compiling) as ``shape`` says.

    Raises:
        ValueError: a body or geom the shape needs is missing (the message lists them).
    """
    bodies = {b.name: b for b in spec.bodies}
    geoms = {g.name: g for g in spec.geoms}
    needed = [PALM_BODY] + [f"{f}_{s}" for f in FINGERS for s in SEGMENTS[f]]
    missing = [n for n in needed if n not in bodies] + [n for n in (*needed[1:], PALM_BOX, PALM_HEEL)
                                                         if n not in geoms]
    if missing:
        raise ValueError(f"a HandShape applies to a hand with the bundled hand's bodies and geoms; missing: "
                         f"{', '.join(dict.fromkeys(missing))}")
    palm = np.array([shape.palm_width, shape.palm_length, shape.palm_thickness])
    box = geoms[PALM_BOX]
    box.size = np.asarray(box.size) * palm
    heel = geoms[PALM_HEEL]
    heel.fromto = np.asarray(heel.fromto) * np.tile(palm, 2)
    heel.size = np.asarray(heel.size) * np.array([shape.palm_thickness, 1.0, 1.0])
    for i, finger in enumerate(FINGERS):
        segments = SEGMENTS[finger]
        base = bodies[f"{finger}_{segments[0]}"]
        base.pos = np.asarray(base.pos) * palm + (shape.thumb_base_mm / 1000.0 if finger == "thumb" else 0.0)
        for k, segment in enumerate(segments):
            geom = geoms[f"{finger}_{segment}"]
            geom.fromto = np.asarray(geom.fromto) * shape.lengths[i, k]
            geom.size = np.asarray(geom.size) * np.array([shape.widths[i], 1.0, 1.0])
            if k + 1 < len(segments):
                child = bodies[f"{finger}_{segments[k + 1]}"]
                child.pos = np.asarray(child.pos) * shape.lengths[i, k]
