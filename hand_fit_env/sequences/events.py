"""Events in a suite motion that a tracker must survive: a jump, and the hand leaving the view and coming back.

``+jump``: from the middle frame ``T // 2`` on, the hand is 100 mm further across (towards the image's centre
line) and turned 60 degrees about the camera's axis (``global_tx``, ``global_rz``), as when a run of frames is
dropped. ``+leave``: from frame ``T // 3``, for :data:`LEAVE_FRAMES` frames, the hand (and its forearm) is
600 mm to the side, out of the view; then it is back on its motion. The frames out of view keep their ground
truth (poses beyond the search bounds): their errors say nothing of the tracker and are left out of the
re-initialisation figures (:attr:`Event.absent`). These two are ours, not the paper's; they test the
re-initialisation of :class:`~optimizers.tracking.LossTest`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

JUMP_PART, LEAVE_PART = "+jump", "+leave"
EVENT_PARTS = (JUMP_PART, LEAVE_PART)
#: ``+jump``: the hand's move across (mm) and turn about the camera's axis (deg)
JUMP_SHIFT_MM, JUMP_TURN_DEG = 100.0, 60.0
#: ``+leave``: how far to the side the hand is (mm, well beyond the view's edge at 600 mm) and for how many frames
LEAVE_SHIFT_MM, LEAVE_FRAMES = 600.0, 8


@dataclass(frozen=True)
class Event:
    """A motion with an event: ``poses`` ``(T, D)`` (mm, deg), ``jumps`` the frames the hand arrives at without
    a motion in between, ``absent`` the frames it is out of view."""

    poses: np.ndarray
    jumps: tuple[int, ...]
    absent: tuple[int, ...] = ()


def apply_event(part: str, poses: np.ndarray, dof_names: tuple[str, ...] | list[str]) -> Event:
    """``poses`` ``(T, D)`` with the event ``part`` (:data:`JUMP_PART` or :data:`LEAVE_PART`; module docstring);
    ``ValueError`` for another part, a motion too short for it, or DOF names without ``global_tx``/``global_rz``."""
    poses = np.array(poses, dtype=np.float64)
    frames = poses.shape[0]
    names = list(dof_names)
    if "global_tx" not in names or "global_rz" not in names:
        raise ValueError(f"{part}: the motion needs the DOF global_tx and global_rz")
    tx, rz = names.index("global_tx"), names.index("global_rz")
    if part == JUMP_PART:
        start = frames // 2
        if frames < 8:
            raise ValueError(f"{part} needs a motion of at least 8 frames, got {frames}")
        towards_centre = -1.0 if poses[start, tx] >= 0.0 else 1.0
        poses[start:, tx] += towards_centre * JUMP_SHIFT_MM
        poses[start:, rz] += JUMP_TURN_DEG
        return Event(poses, (start,))
    if part == LEAVE_PART:
        start = frames // 3
        back = start + LEAVE_FRAMES
        if back + 3 > frames:
            raise ValueError(f"{part} needs a motion of at least {3 * (LEAVE_FRAMES + 3)} frames, got {frames}")
        poses[start:back, tx] += LEAVE_SHIFT_MM
        return Event(poses, (start, back), tuple(range(start, back)))
    raise ValueError(f"unknown event {part!r}; expected one of {', '.join(EVENT_PARTS)}")
