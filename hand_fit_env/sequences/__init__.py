"""Depth sequences: the paper's synthetic protocol and in-memory recordings."""

from __future__ import annotations

import difflib
from pathlib import Path

from hand_fit_env.model import HandModel
from hand_fit_env.sequences.base import DepthSequence, FrameSequence
from hand_fit_env.sequences.datasets import (
    DATASETS,
    DatasetSequence,
    is_nyu_dataset_folder,
    load_dataset,
    parse_dataset_name,
)
from hand_fit_env.sequences.foreign import FOREIGN_SEQUENCES, foreign_hand_sequence, is_foreign_name
from hand_fit_env.sequences.mask import MaskError, apply_mask
from hand_fit_env.sequences.recorded import (
    ENCODINGS,
    NYU_CAMERA,
    SequenceFileError,
    load_recording,
    save_npz,
    save_nyu_folder,
    save_png_folder,
)
from hand_fit_env.sequences.suite import (
    EVENT_SUITE,
    SCENE_SUITE,
    SEQUENCE_GROUPS,
    SHAPE_SUITE,
    SUITE,
    SUITE_ENTRIES,
    is_suite_name,
    largest_steps,
    population_shape,
    suite_sequence,
)
from hand_fit_env.sequences.synthetic import (
    PAPER_FRAMES_PER_SEGMENT,
    SyntheticSequence,
    interpolate_key_poses,
    paper_key_poses,
)


def split_encoding(name: str) -> tuple[str | None, str]:
    """A recording's name as ``(encoding, path)``: ``"nyu:data/seq"`` -> ``("nyu", "data/seq")``, a plain
    path -> ``(None, path)``; the prefixes are :data:`~hand_fit_env.sequences.recorded.ENCODINGS`."""
    prefix, colon, path = name.partition(":")
    return (prefix, path) if colon and prefix in ENCODINGS else (None, name)


def absolute_sequence_name(name: str) -> str:
    """``name`` as :func:`make_sequence` reads it from any folder: a suite name unchanged, a recording's
    path made absolute (keeping an ``nyu:``/``mm16:`` prefix); a name that is neither (a typo) unchanged,
    so that the error shows it as it was typed."""
    if is_suite_name(name) or is_foreign_name(name):
        return name
    dataset = parse_dataset_name(name)
    if dataset is not None:
        return dataset.spelled(str(Path(dataset.path).resolve())) if Path(dataset.path).exists() else name
    encoding, path = split_encoding(name)
    if not Path(path).exists():
        return name
    return f"{encoding}:{Path(path).resolve()}" if encoding else str(Path(path).resolve())


def make_sequence(name: str, model: HandModel, *, depth_scale: float | None = None) -> FrameSequence:
    """A named sequence for ``model`` (see :data:`~hand_fit_env.sequences.suite.SUITE`), or a recording on disk.

    The named ones are the benchmark suite: ``"paper-synthetic"``, ``"fast-motion"``,
    ``"wrist-turn"`` and ``"crossing-fingers"``, each also with ``-noisy`` appended (the default
    :class:`~hand_fit_env.noise.SensorNoise`, Kinect v1, seeded by the env's ``reset(seed=...)``).
    Any other string is a path for :func:`~hand_fit_env.sequences.recorded.load_recording`
    (a PNG folder or a ``.npy``/``.npz`` file); ``"nyu:<folder>"`` reads NYU-encoded PNGs, or the NYU
    dataset where the folder holds ``joint_data.mat``; ``"icvl:<label file>"`` and ``"msra:<gesture folder>"``
    the other datasets (:mod:`hand_fit_env.sequences.datasets`, with options such as ``[0:100,crop]``).
    ``depth_scale`` (recordings only): millimetres per stored depth unit, e.g. 1000 for metres
    (default: the recording's ``intrinsics.json`` value, else 1).
    """
    named = suite_sequence(name, model)
    if named is None and is_foreign_name(name):  # another project's hand (hand_fit_env.sequences.foreign)
        named = foreign_hand_sequence(name)
    if named is not None:
        if depth_scale is not None:
            raise ValueError(f"depth_scale applies to recordings, not to the synthetic sequence {name!r}")
        return named
    dataset = parse_dataset_name(name)  # a ValueError for options it cannot read
    if dataset is not None and (dataset.dataset != "nyu" or dataset.path != name.partition(":")[2]
                                or is_nyu_dataset_folder(dataset.path)):
        if depth_scale is not None:
            raise ValueError(f"depth_scale applies to recordings, not to the dataset sequence {name!r} (in mm)")
        return load_dataset(dataset)
    encoding, path = split_encoding(name)
    if encoding is None and not Path(path).exists():
        close = difflib.get_close_matches(Path(name).name, SUITE + FOREIGN_SEQUENCES, n=1, cutoff=0.75)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise ValueError(f"unknown sequence {name!r}: not one of {', '.join(SUITE + FOREIGN_SEQUENCES)} (or "
                         f"<name>@shape<k>, scene parts +arm, +body[<mm>], +table, events +jump, +leave, sensors "
                         f"-noisy, -tof, -stereo: docs/scenes.md) and no such file or folder{hint}")
    return load_recording(path, encoding=encoding, depth_scale=depth_scale)


__all__ = [
    "DATASETS",
    "DatasetSequence",
    "load_dataset",
    "parse_dataset_name",
    "ENCODINGS",
    "FOREIGN_SEQUENCES",
    "MaskError",
    "apply_mask",
    "foreign_hand_sequence",
    "absolute_sequence_name",
    "split_encoding",
    "SEQUENCE_GROUPS",
    "EVENT_SUITE",
    "SCENE_SUITE",
    "SHAPE_SUITE",
    "SUITE",
    "is_suite_name",
    "population_shape",
    "SUITE_ENTRIES",
    "largest_steps",
    "suite_sequence",
    "NYU_CAMERA",
    "SequenceFileError",
    "load_recording",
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
