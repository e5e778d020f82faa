"""Depth sequences: the paper's synthetic protocol and in-memory recordings."""

from __future__ import annotations

from hand_fit_env.model import HandModel
from hand_fit_env.noise import SensorNoise
from hand_fit_env.sequences.base import DepthSequence, Sequence
from hand_fit_env.sequences.synthetic import (
    PAPER_FRAMES_PER_SEGMENT,
    SyntheticSequence,
    interpolate_key_poses,
    paper_key_poses,
)

NAMED_SEQUENCES = ("paper-synthetic", "paper-synthetic-noisy")


def make_sequence(name: str, model: HandModel) -> Sequence:
    """A named sequence for ``model``; see :data:`NAMED_SEQUENCES`.

    ``"paper-synthetic-noisy"`` is ``"paper-synthetic"`` with the default
    :class:`~hand_fit_env.noise.SensorNoise` (Kinect v1), seeded by the env's ``reset(seed=...)``.
    """
    if name == "paper-synthetic":
        return SyntheticSequence.paper(model)
    if name == "paper-synthetic-noisy":
        return SyntheticSequence.paper(model, noise=SensorNoise())
    raise ValueError(f"unknown sequence {name!r}; named sequences: {', '.join(NAMED_SEQUENCES)}")


__all__ = [
    "NAMED_SEQUENCES",
    "PAPER_FRAMES_PER_SEGMENT",
    "DepthSequence",
    "Sequence",
    "SyntheticSequence",
    "interpolate_key_poses",
    "make_sequence",
    "paper_key_poses",
]
