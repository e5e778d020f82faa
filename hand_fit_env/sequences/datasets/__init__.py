"""The field's public depth datasets as sequences: NYU Hand Pose, ICVL and MSRA 2015 (docs/datasets.md).

A dataset sequence is named ``<dataset>:<path>[<options>]``, as ``gym.make(sequence=...)`` and every
command's ``--sequence`` take it:

- ``nyu:NYU/test``: a folder holding ``joint_data.mat`` and ``depth_<kinect>_<frame>.png`` (a folder without
  ``joint_data.mat`` is read as NYU-encoded PNGs, as before);
- ``icvl:ICVL/Testing/test_seq_1.txt``: a label file with the ``Depth/`` folder beside it;
- ``msra:MSRA/P0/1``: one subject's gesture folder (``joint.txt``, ``000000_depth.bin`` ...).

Options, comma-separated in brackets after the path: ``a:b`` the frames ``a`` to ``b - 1`` (0-based, in the
annotations' order; either end may be left out), ``crop`` the field's crop around the annotated hand centre
(cube side the dataset's usual one, :attr:`~hand_fit_env.sequences.datasets.conventions.JointConvention.crop_mm`) or
``crop=<mm>``, and for NYU ``kinect=<1-3>`` (default 1, the frontal camera the field evaluates). Example:
``nyu:NYU/test[0:500,crop]``. The crop uses the ground truth to place the hand, as the field's
learned methods do; it is off by default, and a result made with it says so in its sequence name.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hand_fit_env.camera import Camera
from hand_fit_env.sequences.base import DepthSequence
from hand_fit_env.sequences.datasets.conventions import CONVENTIONS, ICVL, MSRA, NYU, JointConvention
from hand_fit_env.sequences.datasets.loaders import (
    MSRA_DEPTH,
    NYU_DEPTH,
    DatasetFrames,
    icvl_png_reader,
    nyu_png_reader,
    read_icvl_labels,
    read_msra_bin,
    read_msra_joints,
    read_nyu_annotations,
)
from hand_fit_env.sequences.recorded import SequenceFileError

DATASETS = tuple(CONVENTIONS)
#: per MSRA subject the crop cube's side in mm (the DeepPrior MSRA importer's defaults)
MSRA_SUBJECT_CROP_MM = {"P0": 200.0, "P1": 200.0, "P2": 200.0, "P3": 180.0, "P4": 180.0, "P5": 180.0,
                        "P6": 170.0, "P7": 160.0, "P8": 150.0}


@dataclass(frozen=True)
class DatasetName:
    """A parsed ``<dataset>:<path>[<options>]``."""

    dataset: str
    path: str
    start: int | None = None
    stop: int | None = None
    crop_mm: float | None = None
    crop: bool = False
    kinect: int = 1

    def spelled(self, path: str | None = None) -> str:
        """The name again (with another ``path`` where given): ``parse_dataset_name(n.spelled()) == n``."""
        options = []
        if self.start is not None or self.stop is not None:
            options.append(f"{'' if self.start is None else self.start}:{'' if self.stop is None else self.stop}")
        if self.crop:
            options.append("crop" if self.crop_mm is None else f"crop={self.crop_mm:g}")
        if self.kinect != 1:
            options.append(f"kinect={self.kinect}")
        return f"{self.dataset}:{self.path if path is None else path}" + (f"[{','.join(options)}]" if options else "")


_OPTIONS = re.compile(r"^(?P<path>.*)\[(?P<options>[^\[\]]*)\]$")


def parse_dataset_name(name: str) -> DatasetName | None:
    """``name`` as a :class:`DatasetName`, or ``None`` when it does not start with a dataset's prefix.

    Raises:
        ValueError: a dataset's prefix with options that are not ``a:b``, ``crop[=mm]`` or ``kinect=k``.
    """
    prefix, colon, rest = name.partition(":")
    if not colon or prefix not in DATASETS:
        return None
    match = _OPTIONS.match(rest)
    path, text = (match["path"], match["options"]) if match else (rest, "")
    start = stop = crop_mm = None
    crop, kinect = False, 1
    for option in (o.strip() for o in text.split(",") if o.strip()):
        try:
            if re.fullmatch(r"-?\d*:-?\d*", option):
                first, last = option.split(":")
                start, stop = (int(first) if first else None), (int(last) if last else None)
            elif option == "crop":
                crop = True
            elif option.startswith("crop="):
                crop, crop_mm = True, float(option[5:])
                if not np.isfinite(crop_mm) or crop_mm <= 0:
                    raise ValueError
            elif option.startswith("kinect=") and prefix == "nyu":
                kinect = int(option[7:])
                if kinect not in (1, 2, 3):
                    raise ValueError
            else:
                raise ValueError
        except ValueError:
            raise ValueError(f"{name}: unknown option {option!r}; the options are a:b (a frame range), crop or "
                             "crop=<mm> (the field's crop around the annotated hand)"
                             + (", kinect=<1-3>" if prefix == "nyu" else "")) from None
    if not path:
        raise ValueError(f"{name}: no path after {prefix}:")
    return DatasetName(prefix, path, start, stop, crop_mm, crop, kinect)


def is_nyu_dataset_folder(path: str | Path) -> bool:
    """Whether ``path`` is a folder of the NYU dataset (it holds ``joint_data.mat``)."""
    return (Path(path) / "joint_data.mat").is_file()


class DatasetSequence(DepthSequence):
    """A dataset's frames (read on demand), its camera and its annotations.

    Beyond :class:`~hand_fit_env.sequences.base.DepthSequence`: ``keypoints``/``keypoint_names`` are the
    dataset's joints that have counterparts among ours (scored as every recording's keypoints are);
    ``dataset_joints`` ``(T, J, 3)`` all of its joints in mm in our camera frame, named by
    ``convention.names``; ``evaluation_keypoints`` our names of the field's evaluation subset's matched
    joints (the subset's error beside ours).
    """

    def __init__(self, frames: DatasetFrames, convention: JointConvention, joints: np.ndarray, name: str,
                 camera: Camera) -> None:
        matched, names = convention.matched(joints)
        super().__init__(frames, camera, name=name, keypoints=matched, keypoint_names=names)
        self.convention = convention
        self.dataset_joints = joints
        self.evaluation_keypoints = tuple(convention.ours[n] for n in convention.evaluation if n in convention.ours)

    def with_masks(self, masks: np.ndarray) -> DepthSequence:
        sequence = super().with_masks(masks)
        sequence.evaluation_keypoints = self.evaluation_keypoints  # type: ignore[attr-defined]
        return sequence


def load_dataset(name: str | DatasetName) -> DatasetSequence:
    """The sequence ``name`` names (``nyu:``, ``icvl:``, ``msra:``; see the module's docstring).

    Raises:
        SequenceFileError: a missing or damaged file, named.
        ValueError: a name whose options cannot be read.
    """
    spec = parse_dataset_name(name) if isinstance(name, str) else name
    if spec is None:
        raise ValueError(f"{name}: not a dataset name ({', '.join(f'{d}:PATH' for d in DATASETS)})")
    path = Path(spec.path)
    if not path.exists():
        raise SequenceFileError(f"{path}: no such file or folder")
    if spec.dataset == "nyu":
        if not is_nyu_dataset_folder(path):
            raise SequenceFileError(f"{path}: not an NYU dataset folder (no joint_data.mat in it)")
        joints = read_nyu_annotations(path / "joint_data.mat", spec.kinect)
        files = [path / NYU_DEPTH.format(kinect=spec.kinect, frame=t + 1) for t in range(len(joints))]
        convention, reader = NYU, nyu_png_reader
    elif spec.dataset == "icvl":
        if not path.is_file():
            raise SequenceFileError(f"{path}: an ICVL sequence is its label file (e.g. Testing/test_seq_1.txt)")
        names, joints = read_icvl_labels(path)
        files = [path.parent / "Depth" / n for n in names]
        convention, reader = ICVL, icvl_png_reader
    else:
        if not path.is_dir():
            raise SequenceFileError(f"{path}: an MSRA sequence is a gesture folder (e.g. P0/1)")
        joints = read_msra_joints(path / "joint.txt")
        files = [path / MSRA_DEPTH.format(frame=t) for t in range(len(joints))]
        convention, reader = MSRA, read_msra_bin
    chosen = range(len(joints))[slice(spec.start, spec.stop)]
    if len(chosen) == 0:
        raise ValueError(f"{spec.spelled()}: the frame range holds none of the {len(joints)} frames")
    joints, files = joints[chosen.start:chosen.stop:chosen.step], [files[t] for t in chosen]
    crop = None
    if spec.crop:
        side = spec.crop_mm or (MSRA_SUBJECT_CROP_MM.get(path.parent.name, MSRA.crop_mm) if convention is MSRA
                                else convention.crop_mm)
        centre = joints[:, convention.indices([convention.crop_joint])[0]]
        crop = np.column_stack([centre, np.full(len(joints), side)])
    frames = DatasetFrames(files, reader, convention, crop)
    readable = f"{path.parent.name}/{path.name}" if convention is MSRA else path.name
    return DatasetSequence(frames, convention, joints, spec.spelled(readable), convention.camera)


__all__ = ["DATASETS", "DatasetName", "DatasetSequence", "is_nyu_dataset_folder", "load_dataset",
           "parse_dataset_name"]
