"""Readers for the NYU, ICVL and MSRA 2015 layouts (:mod:`hand_fit_env.sequences.datasets.conventions` cites each
detail): annotations read when a sequence is loaded, depth frames one at a time when observed.

Every problem names its file: a :class:`~hand_fit_env.sequences.SequenceFileError`.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from hand_fit_env.files import check_regular_file, read_text
from hand_fit_env.sequences.datasets.conventions import ICVL, INVALID_DEPTH_MM, MSRA, NYU, JointConvention
from hand_fit_env.sequences.recorded import PngFrames, SequenceFileError

#: the NYU depth file of kinect ``k`` (1-3) and frame ``t`` (from 1)
NYU_DEPTH = "depth_{kinect}_{frame:07d}.png"
#: the MSRA depth file of frame ``t`` (from 0) in a gesture folder
MSRA_DEPTH = "{frame:06d}_depth.bin"
MSRA_HEADER_BYTES = 24


class DatasetFrames:
    """Frames of one of the datasets, each read when it is observed: a
    :class:`~hand_fit_env.sequences.base.FrameSource` over ``read_file`` (one file -> ``(H, W)`` float32
    mm), with depth at or above :data:`INVALID_DEPTH_MM` set to no data and, where ``crop`` is given, the
    field's crop: only pixels inside the cube of side ``crop[t][3]`` mm around the point ``crop[t][:3]``
    (our camera frame, mm)."""

    def __init__(self, files: list[Path], read_file: Callable[[Path], np.ndarray], convention: JointConvention,
                 crop: np.ndarray | None = None) -> None:
        missing = [str(p) for p in files if not p.is_file()]
        if missing:
            raise SequenceFileError(f"{missing[0]}: no such depth file ({len(missing)} of {len(files)} frames "
                                    "missing; a frame range such as [0:100] reads part of a sequence)")
        self._paths = files
        self.files = [str(p) for p in files]
        self._read_file = read_file
        self._camera = convention.camera
        self._crop = crop
        self.shape = convention.camera.shape

    def __len__(self) -> int:
        return len(self._paths)

    def read(self, t: int) -> np.ndarray:
        frame = self._read_file(self._paths[t])
        if frame.shape != self.shape:
            raise SequenceFileError(f"{self._paths[t]}: depth is {frame.shape[1]} x {frame.shape[0]}, the dataset's "
                                    f"camera {self.shape[1]} x {self.shape[0]}")
        frame = np.where(frame >= INVALID_DEPTH_MM, np.float32(0), frame).astype(np.float32)
        if self._crop is not None:
            frame = np.where(cube_mask(frame, self._camera, self._crop[t, :3], self._crop[t, 3]), frame,
                             np.float32(0))
        return frame


def cube_mask(depth_mm: np.ndarray, camera, centre_mm: np.ndarray, side_mm: float) -> np.ndarray:
    """``(H, W)`` bool: pixels whose depth lies within ``side_mm / 2`` of the centre's and whose image position
    lies in the square of side ``side_mm`` around the centre projected at its depth (the field's crop)."""
    x, y, z = (float(v) for v in centre_mm)
    half = side_mm / 2.0
    height, width = depth_mm.shape
    (u0, v0), (u1, v1) = camera.project(np.array([[x - half, y - half, z], [x + half, y + half, z]]))
    columns, rows = np.arange(width), np.arange(height)
    inside = ((rows[:, None] >= v0) & (rows[:, None] <= v1)) & ((columns[None, :] >= u0) & (columns[None, :] <= u1))
    return inside & (np.abs(depth_mm - z) <= half) & (depth_mm > 0)


def read_nyu_annotations(path: Path, kinect: int) -> np.ndarray:
    """``(T, 36, 3)`` joints in our camera frame (mm) of NYU's ``joint_data.mat`` (``joint_xyz`` of ``kinect``,
    1-3)."""
    try:
        import scipy.io
    except ImportError:
        raise SequenceFileError(f"{path}: reading NYU's .mat annotations needs scipy (pip install "
                                "'hand-fit-env[datasets]')") from None
    try:
        check_regular_file(path)
        mat = scipy.io.loadmat(str(path), variable_names=["joint_xyz"])
    except Exception as exc:  # noqa: BLE001  (whatever a damaged .mat raises is damage)
        raise SequenceFileError(f"{path}: not a readable MATLAB file ({type(exc).__name__}: {exc})") from None
    xyz = mat.get("joint_xyz")
    if not isinstance(xyz, np.ndarray) or xyz.ndim != 4 or xyz.shape[2:] != (len(NYU.names), 3) \
            or xyz.dtype.kind not in "fiu":
        shape = getattr(xyz, "shape", None)
        raise SequenceFileError(f"{path}: joint_xyz must be (kinects, T, 36, 3) numbers in mm, got "
                                f"{shape if xyz is not None else 'no joint_xyz'}")
    if not 1 <= kinect <= xyz.shape[0]:
        raise SequenceFileError(f"{path}: kinect {kinect} asked for, the file has kinects 1-{xyz.shape[0]}")
    joints = NYU.to_camera_frame(xyz[kinect - 1])
    _check_finite(joints, path)
    return joints


def read_icvl_labels(path: Path) -> tuple[list[str], np.ndarray]:
    """The depth files named by an ICVL label file and ``(T, 16, 3)`` joints in our camera frame (mm)."""
    lines = _text_lines(path)
    files, joints = [], []
    width = 1 + 3 * len(ICVL.names)
    for number, line in enumerate(lines, 1):
        parts = line.split()
        if not parts:
            continue
        if len(parts) != width:
            raise SequenceFileError(f"{path}, line {number}: expected a depth file and {width - 1} numbers "
                                    f"(u, v, depth for {len(ICVL.names)} joints), got {len(parts)} fields")
        try:
            uvd = np.array(parts[1:], dtype=np.float64).reshape(-1, 3)
        except ValueError as exc:
            raise SequenceFileError(f"{path}, line {number}: {exc}") from None
        files.append(parts[0])
        joints.append(uvd)
    if not files:
        raise SequenceFileError(f"{path}: no label lines")
    uvd = np.stack(joints)
    _check_finite(uvd, path)
    if np.any(uvd[..., 2] <= 0):
        raise SequenceFileError(f"{path}: joint depths must be > 0 mm")
    return files, ICVL.camera.backproject(uvd[..., 0], uvd[..., 1], uvd[..., 2])


def read_msra_joints(path: Path) -> np.ndarray:
    """``(T, 21, 3)`` joints in our camera frame (mm) of an MSRA gesture's ``joint.txt``."""
    lines = [line for line in _text_lines(path) if line.strip()]
    try:
        count = int(lines[0]) if lines else -1
    except ValueError:
        count = -1
    if count < 1:
        raise SequenceFileError(f"{path}: the first line must be the frame count (an integer >= 1)")
    if len(lines) - 1 != count:
        raise SequenceFileError(f"{path}: says {count} frames and holds {len(lines) - 1} joint lines")
    try:
        joints = np.array([line.split() for line in lines[1:]], dtype=np.float64)
    except ValueError as exc:
        raise SequenceFileError(f"{path}: joint lines must hold 63 numbers each ({exc})") from None
    if joints.shape != (count, 3 * len(MSRA.names)):
        raise SequenceFileError(f"{path}: joint lines must hold 63 numbers (21 joints x, y, z) each")
    joints = MSRA.to_camera_frame(joints.reshape(count, len(MSRA.names), 3))
    _check_finite(joints, path)
    return joints


def read_msra_bin(path: Path) -> np.ndarray:
    """One MSRA ``.bin`` frame as ``(240, 320)`` float32 mm: its crop box's depth, zero outside it."""
    try:
        size = path.stat().st_size
        with open(path, "rb") as handle:
            header = np.frombuffer(handle.read(MSRA_HEADER_BYTES), dtype="<i4")
            if header.size != 6:
                raise SequenceFileError(f"{path}: shorter than the 24-byte header (width, height, left, top, right, "
                                        "bottom)")
            width, height, left, top, right, bottom = (int(v) for v in header)
            if (width, height) != (MSRA.camera.width, MSRA.camera.height) or not (
                    0 <= left < right <= width and 0 <= top < bottom <= height):
                raise SequenceFileError(f"{path}: header gives a {width} x {height} image and crop box ({left}, "
                                        f"{top})-({right}, {bottom}); expected 320 x 240 and a box inside it")
            values = (bottom - top) * (right - left)
            if size != MSRA_HEADER_BYTES + 4 * values:
                raise SequenceFileError(f"{path}: the crop box holds {values} float32 values ({4 * values} bytes), "
                                        f"the file {size - MSRA_HEADER_BYTES} bytes after the header")
            patch = np.frombuffer(handle.read(4 * values), dtype="<f4").reshape(bottom - top, right - left)
    except OSError as exc:
        raise SequenceFileError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    if not np.all(np.isfinite(patch)) or np.any(patch < 0):
        raise SequenceFileError(f"{path}: depth must be finite values >= 0 mm")
    frame = np.zeros((height, width), np.float32)
    frame[top:bottom, left:right] = patch
    return frame


def nyu_png_reader(path: Path) -> np.ndarray:
    """One NYU depth PNG as float32 mm (``(G << 8) | B``)."""
    return PngFrames([path], "nyu", 1.0).read(0)


def icvl_png_reader(path: Path) -> np.ndarray:
    """One ICVL depth PNG (16-bit, mm) as float32 mm."""
    return PngFrames([path], "mm16", 1.0).read(0)


def _text_lines(path: Path) -> list[str]:
    try:
        return read_text(path).splitlines()
    except (OSError, ValueError) as exc:
        raise SequenceFileError(f"{path}: not a readable text file ({exc})") from None


def _check_finite(values: np.ndarray, path: Path) -> None:
    if not np.all(np.isfinite(values)):
        raise SequenceFileError(f"{path}: annotations hold NaN or infinite values")
