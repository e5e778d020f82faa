"""Depth sequences: the paper's synthetic protocol and in-memory recordings."""

from __future__ import annotations

from pathlib import Path

from hand_fit_env.model import HandModel
from hand_fit_env.sequences.base import DepthSequence, FrameSequence
from hand_fit_env.sequences.recorded import (
    NYU_CAMERA,
    SequenceFileError,
    load_sequence,
    save_npz,
    save_nyu_folder,
    save_png_folder,
)
from hand_fit_env.sequences.suite import SUITE, SUITE_ENTRIES, largest_steps, suite_sequence
from hand_fit_env.sequences.synthetic import (
    PAPER_FRAMES_PER_SEGMENT,
    SyntheticSequence,
    interpolate_key_poses,
    paper_key_poses,
)

#: the named synthetic sequences (the benchmark suite, :mod:`hand_fit_env.sequences.suite`)
NAMED_SEQUENCES = SUITE


def make_sequence(name: str, model: HandModel, *, depth_scale: float | None = None) -> FrameSequence:
    """A named sequence for ``model`` (see :data:`NAMED_SEQUENCES`), or a recording on disk.

    The named ones are the benchmark suite: ``"paper-synthetic"``, ``"fast-motion"``,
    ``"wrist-turn"`` and ``"crossing-fingers"``, each also with ``-noisy`` appended (the default
    :class:`~hand_fit_env.noise.SensorNoise`, Kinect v1, seeded by the env's ``reset(seed=...)``).
    Any other string is a path for :func:`~hand_fit_env.sequences.recorded.load_sequence`
    (a PNG folder or a ``.npy``/``.npz`` file); ``"nyu:<folder>"`` reads NYU-encoded PNGs.
    ``depth_scale`` (recordings only): millimetres per stored depth unit, e.g. 1000 for metres
    (default: the recording's ``intrinsics.json`` value, else 1).
    """
    named = suite_sequence(name, model)
    if named is not None:
        if depth_scale is not None:
            raise ValueError(f"depth_scale applies to recordings, not to the synthetic sequence {name!r}")
        return named
    encoding, _, path = name.partition(":") if name.startswith(("nyu:", "mm16:")) else (None, "", name)
    if encoding is None and not Path(path).exists():
        raise ValueError(f"unknown sequence {name!r}: not one of {', '.join(NAMED_SEQUENCES)} and no such file or "
                         "folder")
    return load_sequence(path, encoding=encoding, depth_scale=depth_scale)


__all__ = [
    "NAMED_SEQUENCES",
    "SUITE",
    "SUITE_ENTRIES",
    "largest_steps",
    "suite_sequence",
    "NYU_CAMERA",
    "SequenceFileError",
    "load_sequence",
    "save_npz",
    "save_nyu_folder",
    "save_png_folder",
    "PAPER_FRAMES_PER_SEGMENT",
    "DepthSequence",
    "FrameSequence",
    "SyntheticSequence",
    "interpolate_key_poses",
    "make_sequence",
    "paper_key_poses",
]
