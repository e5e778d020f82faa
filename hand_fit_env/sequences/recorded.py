"""Recorded depth sequences on disk: read and write PNG folders, NumPy stacks and NYU-encoded PNGs.

Depth units: the environment works in **millimetres** (0 = no data). Stored values are
multiplied by ``depth_scale``, the millimetres per stored unit: 1 (default) for mm, the
usual 16-bit Kinect / RealSense / OpenNI dump; 1000 for metres; 0.1 for 1/10 mm; 0.125
for 1/8 mm. It comes from :func:`load_recording`'s ``depth_scale`` argument, else from
``intrinsics.json``'s ``"depth_scale"``, else 1. Floating-point depth (``.npy`` /
``.npz``) that, after scaling, has most valid (> 0) values below :data:`MIN_PLAUSIBLE_MM`
(10 mm, closer than any depth camera measures) is refused as metres-like with a message
naming the fix (``depth_scale=1000``): read as millimetres it would put the whole scene
within 1 cm of the camera. Integer formats (PNG) cannot hold metres usefully and are not
checked.

Formats:

- **PNG folder**: 16-bit single-channel PNGs, the usual Kinect / RealSense / OpenNI dump,
  in natural file-name order (``frame2.png`` before ``frame10.png``). Read on demand
  (:class:`PngFrames`): loading checks every file's PNG header (size, bit depth, channels) and
  decodes the first frame; each other frame is decoded when it is observed, so memory does not
  grow with the recording's length, and a frame whose data is damaged is named when it is read.
- **NYU hand pose dataset**: RGB PNGs with depth in mm stored as ``(G << 8) | B``; the
  camera is the dataset's 640 x 480 Kinect (:data:`NYU_CAMERA`).
- **NumPy** (held in memory): a ``.npy`` stack ``(T, H, W)``, or an ``.npz`` with ``depth (T, H, W)`` and
  optionally ``intrinsics`` (``[fx, fy, cx, cy]``), ``poses (T, D)`` and ``masks (T, H, W)``.

Beside the frames (in the folder, or next to the ``.npy``/``.npz`` file):

- ``intrinsics.json``: ``{"fx", "fy", "cx", "cy", "width", "height"}`` (all or none) and optional
  ``"depth_scale"`` (mm per stored unit) and ``"encoding"`` (``"mm16"`` or ``"nyu"``); the intrinsics
  must be plausible (:meth:`~hand_fit_env.camera.Camera.check_plausible`). Without them: the format's
  camera (NYU), else the Kinect v1 intrinsics scaled to the
  frame size (640 x 480, 320 x 240, ...; other sizes need the file).
- ``poses.npy``: optional ground truth ``(T, D)`` in mm and degrees.
- ``keypoints.npy`` and ``keypoints.json`` (in a PNG folder): optional ground-truth keypoints ``(T, K, 3)``
  in mm in the camera frame (x right, y down, z forward) and ``{"names": [...]}``, their ``K`` names, any
  subset of :data:`~hand_fit_env.keypoints.KEYPOINT_NAMES`; an ``.npz`` holds them itself, as
  ``keypoints`` and ``keypoint_names`` (several ``.npz`` files may share a folder).

Every problem with the files is a :class:`SequenceFileError` (a ``ValueError``) that names the
file; a bad ``depth_scale`` argument is a plain ``ValueError``.
"""

from __future__ import annotations

import json
import logging
import os
import re
import zipfile
import zlib
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from hand_fit_env.camera import Camera
from hand_fit_env.files import read_json, read_npy
from hand_fit_env.keypoints import keypoint_indices
from hand_fit_env.sequences.base import DepthSequence

logger = logging.getLogger(__name__)

#: the NYU hand pose dataset's depth camera (Tompson et al. 2014), 640 x 480
NYU_CAMERA = Camera(fx=588.036865, fy=587.075073, cx=320.0, cy=240.0, width=640, height=480)
ENCODINGS = ("mm16", "nyu")
#: the keys of ``intrinsics.json`` that give the camera (all of them or none)
CAMERA_KEYS = ("fx", "fy", "cx", "cy", "width", "height")
#: every key ``intrinsics.json`` may hold
INTRINSICS_KEYS = (*CAMERA_KEYS, "depth_scale", "encoding")
#: the ``depth_scale`` values accepted (mm per stored unit): from nanometres (1e-6) to kilometres (1e6)
DEPTH_SCALE_RANGE = (1e-6, 1e6)
#: float depth (after ``depth_scale``) with most valid values below this many mm is refused as metres-like
MIN_PLAUSIBLE_MM = 10.0


class SequenceFileError(ValueError):
    """A recorded sequence could not be read; the message names the file and the problem."""


def natural_key(path: Path) -> tuple[list[Any], str]:
    """Sort key: digit runs compare as numbers (``f2`` < ``f10``); names that tie so (``f1``, ``f01``) in the
    order of their full names, never the directory's."""
    return [int(part) if part.isdigit() else part.lower() for part in re.split(r"(\d+)", path.name)], path.name


def load_recording(path: str | Path, encoding: str | None = None, camera: Camera | None = None,
                  name: str | None = None, *, depth_scale: float | None = None) -> DepthSequence:
    """Read a PNG folder (``encoding`` ``"mm16"`` or ``"nyu"``) or a ``.npy``/``.npz`` stack.

    ``encoding`` (folders only) defaults to ``intrinsics.json``'s ``"encoding"``, else
    ``"mm16"``. ``camera`` overrides the intrinsics found on disk (it must match the frames).

    Depth is returned in millimetres: stored values times ``depth_scale``, the millimetres per
    stored unit (> 0; 1000 for metres, 0.1 for 1/10 mm). ``None`` (default) takes
    ``intrinsics.json``'s ``"depth_scale"``, else 1; a number here overrides the file. Float
    depth that is still metres-like after scaling (most valid values below
    :data:`MIN_PLAUSIBLE_MM`) is refused with a :class:`SequenceFileError` that suggests
    ``depth_scale=1000``. A bad ``depth_scale`` argument is a ``ValueError``.
    """
    if depth_scale is not None:
        depth_scale = check_depth_scale(depth_scale, "load_recording")
    path = Path(path)
    if not path.exists():
        raise SequenceFileError(f"{path}: no such file or folder")
    if path.is_dir():
        return _load_folder(path, encoding, camera, name, depth_scale)
    if path.suffix in (".npy", ".npz"):
        if encoding not in (None, "mm16"):
            raise SequenceFileError(f"{path}: encoding {encoding!r} applies to PNG folders only")
        return _load_numpy(path, camera, name, depth_scale)
    raise SequenceFileError(f"{path}: expected a folder of PNG frames or a .npy / .npz file")


def _read_intrinsics(folder: Path) -> dict[str, Any] | None:
    path = folder / "intrinsics.json"
    if not os.path.lexists(path):  # a broken symlink is a damaged file, not a missing one
        return None
    try:
        data = read_json(path)
    except (OSError, ValueError) as exc:
        raise SequenceFileError(f"{path}: not readable JSON ({exc})") from None
    if not isinstance(data, dict):
        raise SequenceFileError(f"{path}: expected a JSON object with fx, fy, cx, cy, width, height")
    unknown = sorted(set(data) - set(INTRINSICS_KEYS))
    if unknown:
        raise SequenceFileError(f"{path}: unknown keys {unknown}; the keys are {', '.join(INTRINSICS_KEYS)} (the "
                                "camera model is a pinhole without distortion: undistort the frames first)")
    return data


def _json_number(value: Any) -> Any:
    """A number written as a string in ``intrinsics.json`` (``"575.8"``) as the number; anything else as it is
    (the camera then refuses what is not a number)."""
    if isinstance(value, str):
        try:
            return float(value)
        except ValueError:
            return value
    return value


def _camera_from(intrinsics: dict[str, Any] | None, source: Path, shape: tuple[int, int], default: Camera | None,
                 override: Camera | None) -> Camera:
    height, width = shape
    if override is not None:
        camera = override
        origin = "the camera passed in"
    elif intrinsics is not None and any(k in intrinsics for k in CAMERA_KEYS):
        missing = [k for k in CAMERA_KEYS if k not in intrinsics]
        if missing:
            raise SequenceFileError(f"{source}: intrinsics miss {missing}; give all of {list(CAMERA_KEYS)} "
                                    "or none (then the default camera for the frames' size)")
        try:
            camera = Camera(**{k: _json_number(intrinsics[k]) for k in CAMERA_KEYS})
        except (TypeError, ValueError) as exc:
            raise SequenceFileError(f"{source}: bad intrinsics ({exc})") from None
        origin = str(source)
    elif default is not None:
        camera, origin = default, "the format's camera"
    else:
        factor = width / 640.0
        try:
            camera = Camera().scaled(factor)
        except ValueError:
            raise SequenceFileError(
                f"{source}: frames are {width} x {height} and no intrinsics.json is given; the default Kinect v1 "
                "camera only scales to 4:3 sizes. Add intrinsics.json (fx, fy, cx, cy, width, height)"
            ) from None
        origin = "the default Kinect v1 camera"
        logger.warning(f"{source}: no intrinsics.json; assuming the Kinect v1 camera scaled to {width} x {height} "
                       f"(fx = fy = {camera.fx:.1f}, cx = {camera.cx:.1f}, cy = {camera.cy:.1f}); a recording made "
                       "with another focal length needs its own intrinsics.json")
    if camera.shape != (height, width):
        raise SequenceFileError(
            f"{source}: frames are {width} x {height} but {origin} is {camera.width} x {camera.height}; "
            "give intrinsics.json (fx, fy, cx, cy, width, height) that match the frames"
        )
    if origin == str(source):
        try:
            camera.check_plausible()
        except ValueError as exc:
            raise SequenceFileError(f"{source}: bad intrinsics ({exc})") from None
    return camera


def check_depth_scale(scale: Any, where: str = "", error: type[ValueError] = ValueError) -> float:
    """``scale`` (mm per stored depth unit) as a float within :data:`DEPTH_SCALE_RANGE`, else ``error`` with
    ``where`` (a file, a function) before the message; the one rule for the argument, the setting and the
    ``intrinsics.json`` key."""
    prefix = f"{where}: " if where else ""
    try:
        value = float(scale)
    except (TypeError, ValueError):
        raise error(f"{prefix}depth_scale must be a number (mm per stored unit), got {scale!r}") from None
    if not np.isfinite(value) or value <= 0:
        raise error(f"{prefix}depth_scale must be > 0 (mm per stored unit: 1000 for metres), got {scale!r}")
    if not DEPTH_SCALE_RANGE[0] <= value <= DEPTH_SCALE_RANGE[1]:
        raise error(f"{prefix}depth_scale must be within {DEPTH_SCALE_RANGE[0]:g}..{DEPTH_SCALE_RANGE[1]:g} mm per "
                    f"stored unit (1 for mm, 1000 for metres; no depth format stores other units), got {scale!r}")
    return value


def _depth_scale(intrinsics: dict[str, Any] | None, source: Path, override: float | None = None) -> float:
    if override is not None:
        return override
    scale = 1.0 if intrinsics is None else intrinsics.get("depth_scale", 1.0)
    return check_depth_scale(scale, str(source), SequenceFileError)


def _check_millimetres(depth: np.ndarray, source: Path, scale: float) -> None:
    """Refuse float depth (already in mm after ``scale``) whose valid values are mostly below MIN_PLAUSIBLE_MM."""
    below = total = 0
    low, high = np.inf, 0.0
    for frame in depth:  # frame by frame: no stack-sized temporaries
        valid = frame[np.isfinite(frame) & (frame > 0)]
        if valid.size:
            below += int(np.count_nonzero(valid < MIN_PLAUSIBLE_MM))
            total += valid.size
            low, high = min(low, float(valid.min())), max(high, float(valid.max()))
    if total == 0 or below * 2 <= total:
        return
    raw = f" (stored values times depth_scale {scale:g})" if scale != 1.0 else ""
    raise SequenceFileError(
        f"{source}: depth looks like metres, not millimetres: {below / total:.0%} of the valid values are below "
        f"{MIN_PLAUSIBLE_MM:g} mm{raw}, range {low:.3g}..{high:.3g}, which no depth camera measures. Depth must "
        "be in mm: pass depth_scale=1000 (mm per stored unit; hand-fit track --depth-scale 1000) or put "
        '"depth_scale": 1000 in intrinsics.json, or convert the data to mm'
    )


def _read_png(path: Path, encoding: str) -> np.ndarray:
    """One frame as float32 mm before ``depth_scale``."""
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise SequenceFileError(f"{path}: not a readable image (truncated or not a PNG)")
    if encoding == "nyu":
        if image.ndim != 3 or image.shape[2] < 3 or image.dtype != np.uint8:
            raise SequenceFileError(
                f"{path}: NYU depth is an 8-bit RGB PNG with depth = (G << 8) | B; got {image.dtype} with shape "
                f"{image.shape}"
            )
        green, blue = image[..., 1].astype(np.uint16), image[..., 0].astype(np.uint16)  # OpenCV reads BGR
        return ((green << 8) | blue).astype(np.float32)
    if image.ndim != 2:
        raise SequenceFileError(
            f"{path}: expected a single-channel 16-bit depth PNG, got {image.shape[2]} channels (a colour image; "
            "NYU-encoded depth needs encoding='nyu')"
        )
    if image.dtype != np.uint16:
        raise SequenceFileError(
            f"{path}: expected 16-bit depth in mm, got {image.dtype} (an 8-bit image cannot hold depth in mm)"
        )
    return image.astype(np.float32)


def _load_ground_truth(path: Path, frames: int) -> np.ndarray | None:
    if not path.exists():
        return None
    try:
        poses = read_npy(path)
    except (OSError, ValueError) as exc:
        raise SequenceFileError(f"{path}: not a readable .npy file ({exc})") from None
    if poses.ndim != 2 or poses.shape[0] != frames:
        raise SequenceFileError(f"{path}: ground truth must be (T, D) with T = {frames} frames, got {poses.shape}")
    return poses


def _load_keypoints(folder: Path, frames: int) -> tuple[np.ndarray | None, tuple[str, ...] | None]:
    """A PNG folder's ``keypoints.npy`` and the names in its ``keypoints.json``, checked."""
    array_path, names_path = folder / "keypoints.npy", folder / "keypoints.json"
    if not array_path.exists():
        if names_path.exists():
            raise SequenceFileError(f"{names_path}: names without keypoints.npy beside them")
        return None, None
    try:
        points = read_npy(array_path)
    except (OSError, ValueError) as exc:
        raise SequenceFileError(f"{array_path}: not a readable .npy file ({exc})") from None
    try:
        names = read_json(names_path)["names"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise SequenceFileError(f"{names_path}: keypoints need their names, a JSON object {{\"names\": [...]}} "
                                f"({type(exc).__name__}: {exc})") from None
    _check_keypoints(points, names, frames, array_path, names_path)
    return np.asarray(points), tuple(names)


def _check_keypoints(points: np.ndarray, names: Any, frames: int, array_source: Path, names_source: Path) -> None:
    if not isinstance(names, (list, tuple, np.ndarray)) or not all(isinstance(n, (str, np.str_)) for n in names):
        raise SequenceFileError(f"{names_source}: keypoint names must be a list of strings, got {names!r}")
    if np.ndim(points) != 3 or np.shape(points)[0] != frames or np.shape(points)[1:] != (len(names), 3):
        raise SequenceFileError(f"{array_source}: keypoints must be (T, K, 3) mm with T = {frames} frames and "
                                f"K = {len(names)} names, got shape {np.shape(points)}")
    try:
        keypoint_indices([str(n) for n in names])
    except ValueError as exc:
        raise SequenceFileError(f"{names_source}: {exc}") from None


#: PNG's colour types (PNG specification, section 11.2.2 IHDR): 0 grey, 2 RGB, 4 grey + alpha, 6 RGBA
PNG_GREY, PNG_RGB, PNG_RGBA = 0, 2, 6
PNG_CHANNELS = {0: "1 channel", 2: "3 channels", 3: "a palette", 4: "2 channels", 6: "4 channels"}
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def png_header(path: Path) -> tuple[int, int, int, int]:
    """``(width, height, bit depth, colour type)`` from a PNG's IHDR chunk (its first 26 bytes), without
    decoding the image."""
    try:
        with open(path, "rb") as handle:
            head = handle.read(26)
    except OSError as exc:
        raise SequenceFileError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    if len(head) < 26 or head[:8] != PNG_SIGNATURE or head[12:16] != b"IHDR":
        raise SequenceFileError(f"{path}: not a PNG file (no PNG signature and IHDR header)")
    return int.from_bytes(head[16:20], "big"), int.from_bytes(head[20:24], "big"), head[24], head[25]


#: deflate's largest expansion: one compressed byte yields at most about 1032 bytes (RFC 1951's longest match,
#: 258 bytes, in at least 2 bits), so a PNG cannot hold more raw image bytes than this many times its size
DEFLATE_MAX_RATIO = 1033


def _check_png_kind(path: Path, header: tuple[int, int, int, int], encoding: str) -> None:
    """The depth formats: mm16 = 16-bit grey; NYU = 8-bit RGB(A) with depth = (G << 8) | B. A header that
    claims more pixels than the file's bytes can inflate to is damage (checked before anything is decoded)."""
    width, height, bits, colour = header
    if width == 0 or height == 0:
        raise SequenceFileError(f"{path}: PNG header gives an empty {width} x {height} image")
    channels = {0: 1, 2: 3, 3: 1, 4: 2, 6: 4}.get(colour, 4)
    raw = height * (1 + (width * channels * max(bits, 8) + 7) // 8)  # a filter byte starts each row
    if raw > DEFLATE_MAX_RATIO * path.stat().st_size:
        raise SequenceFileError(f"{path}: PNG header claims {width} x {height} pixels, more than the file's "
                                f"{path.stat().st_size} bytes can hold (truncated or damaged)")
    if encoding == "nyu":
        if bits != 8 or colour not in (PNG_RGB, PNG_RGBA):
            raise SequenceFileError(f"{path}: NYU depth is an 8-bit RGB PNG with depth = (G << 8) | B; got a "
                                    f"{bits}-bit PNG with {PNG_CHANNELS.get(colour, f'colour type {colour}')}")
    elif colour != PNG_GREY:
        raise SequenceFileError(f"{path}: expected a single-channel 16-bit depth PNG, got "
                                f"{PNG_CHANNELS.get(colour, f'colour type {colour}')} (a colour image; NYU-encoded "
                                "depth needs encoding='nyu')")
    elif bits != 16:
        raise SequenceFileError(f"{path}: expected 16-bit depth in mm, got a {bits}-bit PNG (an 8-bit image "
                                "cannot hold depth in mm)")


class PngFrames:
    """A PNG folder's frames, each decoded when it is read (a :class:`~hand_fit_env.sequences.base.FrameSource`).

    Every file's header (size, bit depth, colour type) is checked when the source is made; a frame
    whose data is damaged is a :class:`SequenceFileError` naming it when it is read.
    """

    def __init__(self, files: list[Path], encoding: str, scale: float) -> None:
        headers = [png_header(path) for path in files]
        for path, header in zip(files, headers, strict=True):
            _check_png_kind(path, header, encoding)
            if header[:2] != headers[0][:2]:
                raise SequenceFileError(
                    f"{path}: frame is {header[0]} x {header[1]} but {files[0].name} is {headers[0][0]} x "
                    f"{headers[0][1]}; all frames must have one size")
        self._paths = list(files)
        self.files = [str(path) for path in files]
        self.encoding = encoding
        self.scale = scale
        self.shape = (headers[0][1], headers[0][0])

    def __len__(self) -> int:
        return len(self._paths)

    def read(self, t: int) -> np.ndarray:
        """Frame ``t``, ``(H, W)`` float32 mm (stored values times ``depth_scale``)."""
        path = self._paths[t]
        frame = _read_png(path, self.encoding)
        if frame.shape != self.shape:
            raise SequenceFileError(f"{path}: decoded as {frame.shape[1]} x {frame.shape[0]}, but its header and the "
                                    f"other frames give {self.shape[1]} x {self.shape[0]}")
        return frame * np.float32(self.scale) if self.scale != 1.0 else frame


def _load_folder(folder: Path, encoding: str | None, camera: Camera | None, name: str | None,
                 depth_scale: float | None = None) -> DepthSequence:
    """A PNG folder as a sequence read on demand: headers checked now, frame 0 decoded now, every other
    frame when it is observed."""
    intrinsics = _read_intrinsics(folder)
    encoding = encoding or (intrinsics or {}).get("encoding", "mm16")
    if encoding not in ENCODINGS:
        raise SequenceFileError(f"{folder}: unknown encoding {encoding!r}; expected one of {ENCODINGS}")
    files = sorted((p for p in folder.iterdir() if p.suffix.lower() == ".png"), key=natural_key)
    if not files:
        raise SequenceFileError(f"{folder}: no .png frames in this folder")
    irregular = [p.name for p in files if not p.is_file()]  # a FIFO would block the read forever
    if irregular:
        raise SequenceFileError(f"{folder}: {irregular[:3]} are not regular files (a pipe, a device or a folder); "
                                "a recording's frames are PNG files")
    scale = _depth_scale(intrinsics, folder / "intrinsics.json", depth_scale)
    source_frames = PngFrames(files, encoding, scale)
    source = folder / "intrinsics.json" if intrinsics is not None else folder
    cam = _camera_from(intrinsics, source, source_frames.shape, NYU_CAMERA if encoding == "nyu" else None, camera)
    truth = _load_ground_truth(folder / "poses.npy", len(files))
    keypoints, names = _load_keypoints(folder, len(files))
    try:
        sequence = DepthSequence(source_frames, cam, ground_truth=truth, name=name or folder.name,
                                 keypoints=keypoints, keypoint_names=names)
    except (TypeError, ValueError) as exc:  # values the side files hold (NaN poses, string keypoints)
        raise SequenceFileError(f"{folder}: {exc}") from None
    sequence.observed_depth(0)  # a first frame that cannot be decoded is refused now (and kept for the first read)
    return sequence


def _load_numpy(path: Path, camera: Camera | None, name: str | None,
                depth_scale: float | None = None) -> DepthSequence:
    try:
        if path.suffix == ".npy":
            data = {"depth": read_npy(path)}
        else:
            with zipfile.ZipFile(path) as archive:
                data = {name.removesuffix(".npy"): read_npy(path, archive, name) for name in archive.namelist()}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, zlib.error) as exc:
        raise SequenceFileError(f"{path}: not a readable NumPy file, truncated or damaged? ({type(exc).__name__}: "
                                f"{exc}); write it again (np.savez, or hand_fit_env.sequences.save_npz)") from None
    if "depth" not in data:
        raise SequenceFileError(f"{path}: an .npz sequence needs a 'depth' array (T, H, W); found {sorted(data)}")
    depth = data["depth"]
    if depth.ndim != 3 or depth.shape[0] == 0:
        raise SequenceFileError(f"{path}: depth must be a non-empty (T, H, W) stack, got shape {depth.shape}")
    intrinsics = _read_intrinsics(path.parent)
    if "intrinsics" in data:
        try:
            values = np.asarray(data["intrinsics"], dtype=np.float64).ravel()
        except (TypeError, ValueError) as exc:
            raise SequenceFileError(f"{path}: intrinsics must be four numbers [fx, fy, cx, cy] ({exc})") from None
        if values.shape != (4,):
            raise SequenceFileError(f"{path}: intrinsics must be [fx, fy, cx, cy], got {values.tolist()}")
        intrinsics = {"fx": values[0], "fy": values[1], "cx": values[2], "cy": values[3],
                      "width": depth.shape[2], "height": depth.shape[1],
                      "depth_scale": (intrinsics or {}).get("depth_scale", 1.0)}
    cam = _camera_from(intrinsics, path, depth.shape[1:], None, camera)
    scale = _depth_scale(intrinsics, path, depth_scale)
    if not (np.issubdtype(depth.dtype, np.floating) or np.issubdtype(depth.dtype, np.integer)) \
            or depth.dtype == bool:
        raise SequenceFileError(f"{path}: depth must hold real values in mm, got dtype {depth.dtype}")
    with np.errstate(over="ignore"):  # values beyond float32 become inf and are refused by DepthSequence
        frames = depth.astype(np.float32) * np.float32(scale)
    if np.issubdtype(depth.dtype, np.floating):
        _check_millimetres(frames, path, scale)
    truth = data.get("poses")
    if truth is None:
        truth = _load_ground_truth(path.parent / "poses.npy", depth.shape[0])
    masks = data.get("masks")
    keypoints, names = data.get("keypoints"), data.get("keypoint_names")
    if (keypoints is None) != (names is None):
        raise SequenceFileError(f"{path}: keypoints and keypoint_names come together; found only one")
    if keypoints is not None:
        _check_keypoints(keypoints, list(names), depth.shape[0], path, path)
        names = tuple(str(n) for n in names)
    try:
        return DepthSequence(frames, cam, ground_truth=truth, masks=masks, name=name or path.stem,
                             keypoints=keypoints, keypoint_names=names)
    except (TypeError, ValueError) as exc:
        raise SequenceFileError(f"{path}: {exc}") from None


# ----------------------------------------------------------------------------- writing
def _integer_mm(sequence: DepthSequence, limit: int) -> np.ndarray:
    frames = sequence.frames
    if not np.array_equal(frames, np.round(frames)) or frames.max(initial=0) > limit:
        raise ValueError(f"these formats store whole millimetres up to {limit}; round the frames first "
                         "(np.round) or save as .npz")
    return frames.astype(np.uint16)


def _write_side_files(folder: Path, sequence: DepthSequence, encoding: str) -> None:
    c = sequence.camera
    (folder / "intrinsics.json").write_text(json.dumps(
        {"fx": c.fx, "fy": c.fy, "cx": c.cx, "cy": c.cy, "width": c.width, "height": c.height, "depth_scale": 1.0,
         "encoding": encoding}, indent=1))
    if sequence.ground_truth is not None:
        np.save(folder / "poses.npy", sequence.ground_truth)
    if sequence.keypoints is not None:
        np.save(folder / "keypoints.npy", sequence.keypoints)
        (folder / "keypoints.json").write_text(json.dumps({"names": list(sequence.keypoint_names)}) + "\n")


def _write_png(path: Path, image: np.ndarray) -> None:
    if not cv2.imwrite(str(path), image):
        raise OSError(f"could not write {path}")


def save_png_folder(sequence: DepthSequence, folder: str | Path) -> Path:
    """Write 16-bit PNGs ``frame_00000.png`` ... (whole mm), ``intrinsics.json`` and ``poses.npy``."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    for t, frame in enumerate(_integer_mm(sequence, 65535)):
        _write_png(folder / f"frame_{t:05d}.png", frame)
    _write_side_files(folder, sequence, "mm16")
    return folder


def save_nyu_folder(sequence: DepthSequence, folder: str | Path) -> Path:
    """Write NYU-encoded RGB PNGs ``depth_1_0000001.png`` ... (R = 0, G = high byte, B = low byte)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    for t, frame in enumerate(_integer_mm(sequence, 65535)):
        bgr = np.zeros(frame.shape + (3,), np.uint8)
        bgr[..., 0] = frame & 0xFF
        bgr[..., 1] = frame >> 8
        _write_png(folder / f"depth_1_{t + 1:07d}.png", bgr)
    _write_side_files(folder, sequence, "nyu")
    return folder


def save_npz(sequence: DepthSequence, path: str | Path) -> Path:
    """Write ``depth``, ``intrinsics`` ``[fx, fy, cx, cy]`` and, where present, ``poses``, ``masks``,
    ``keypoints`` and ``keypoint_names``."""
    path = Path(path)
    c = sequence.camera
    arrays: dict[str, np.ndarray] = {"depth": sequence.frames, "intrinsics": np.array([c.fx, c.fy, c.cx, c.cy])}
    if sequence.ground_truth is not None:
        arrays["poses"] = sequence.ground_truth
    if sequence.masks is not None:
        arrays["masks"] = sequence.masks
    if sequence.keypoints is not None:
        arrays["keypoints"] = sequence.keypoints
        arrays["keypoint_names"] = np.array(sequence.keypoint_names)
    np.savez(path, **arrays)
    return path
