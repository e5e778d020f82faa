"""Depth sequences: the paper's synthetic protocol and in-memory recordings."""

from __future__ import annotations

from pathlib import Path

from hand_fit_env.model import HandModel
from hand_fit_env.noise import SensorNoise
from hand_fit_env.sequences.base import DepthSequence, Sequence
from hand_fit_env.sequences.recorded import (
    NYU_CAMERA,
    SequenceFileError,
    load_sequence,
    save_npz,
    save_nyu_folder,
    save_png_folder,
)
from hand_fit_env.sequences.synthetic import (
    PAPER_FRAMES_PER_SEGMENT,
    SyntheticSequence,
    interpolate_key_poses,
    paper_key_poses,
)

NAMED_SEQUENCES = ("paper-synthetic", "paper-synthetic-noisy")


def make_sequence(name: str, model: HandModel) -> Sequence:
    """A named sequence for ``model`` (see :data:`NAMED_SEQUENCES`), or a recording on disk.

    ``"paper-synthetic-noisy"`` is ``"paper-synthetic"`` with the default
    :class:`~hand_fit_env.noise.SensorNoise` (Kinect v1), seeded by the env's ``reset(seed=...)``.
    Any other string is a path for :func:`~hand_fit_env.sequences.recorded.load_sequence`
    (a PNG folder or a ``.npy``/``.npz`` file); ``"nyu:<folder>"`` reads NYU-encoded PNGs.
    """
    if name == "paper-synthetic":
        return SyntheticSequence.paper(model)
    if name == "paper-synthetic-noisy":
        return SyntheticSequence.paper(model, noise=SensorNoise())
    encoding, _, path = name.partition(":") if name.startswith(("nyu:", "mm16:")) else (None, "", name)
    if encoding is None and not Path(path).exists():
        raise ValueError(f"unknown sequence {name!r}: not one of {', '.join(NAMED_SEQUENCES)} and no such file or "
                         "folder")
    return load_sequence(path, encoding=encoding)


__all__ = [
    "NAMED_SEQUENCES",
    "NYU_CAMERA",
    "SequenceFileError",
    "load_sequence",
    "save_npz",
    "save_nyu_folder",
    "save_png_folder",
    "PAPER_FRAMES_PER_SEGMENT",
    "DepthSequence",
    "Sequence",
    "SyntheticSequence",
    "interpolate_key_poses",
    "make_sequence",
    "paper_key_poses",
]
