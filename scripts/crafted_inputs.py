"""Crafted and damaged recordings, each loaded as a user's ``--sequence`` would be, every frame read, and the
outcome counted: refused cleanly (a ``ValueError`` whose message names the file or folder), accepted, or
crashed (anything else, or a refusal that names no file): ``python scripts/crafted_inputs.py [--show]``.

Each case builds one input in a fresh folder; ``tests/test_crafted_inputs.py`` runs them all and requires
0 crashing. The cases are the ways a file can lie about itself: headers that claim more than the file
holds, values no depth camera gives, JSON of every wrong kind, arrays of the wrong shape or dtype, pickles,
files that are not files.
"""

from __future__ import annotations

import io
import json
import os
import signal
import sys
import zipfile
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np

H, W, T = 24, 32, 3
Build = Callable[[Path], str]
"""Writes one input under the folder it is given and returns the ``--sequence`` name to load."""


def _png_folder(root: Path, frames: int = T, value: int = 700) -> Path:
    folder = root / "rec"
    folder.mkdir(exist_ok=True)
    for t in range(frames):
        assert cv2.imwrite(str(folder / f"f{t}.png"), np.full((H, W), value + t, np.uint16))
    (folder / "intrinsics.json").write_text(json.dumps(
        {"fx": 30.0, "fy": 30.0, "cx": W / 2, "cy": H / 2, "width": W, "height": H}))
    return folder


def _with_png(change: Callable[[Path], None]) -> Build:
    def build(root: Path) -> str:
        folder = _png_folder(root)
        change(folder)
        return str(folder)
    return build


def _intrinsics(text: str | bytes) -> Build:
    def change(folder: Path) -> None:
        path = folder / "intrinsics.json"
        path.write_bytes(text if isinstance(text, bytes) else text.encode())
    return _with_png(change)


def _side_npy(name: str, array: object, allow_pickle: bool = False) -> Build:
    def change(folder: Path) -> None:
        np.save(folder / name, array, allow_pickle=allow_pickle)
    return _with_png(change)


def _claiming_npy(shape: tuple[int, ...]) -> bytes:
    """An ``.npy`` whose header claims ``shape`` and that holds 16 bytes of data."""
    buffer = io.BytesIO()
    np.lib.format.write_array(buffer, np.zeros(2, np.float64))
    text = buffer.getvalue()
    header = str(shape).encode()
    return text.replace(b"(2,)", header.ljust(4), 1)


def _png_bytes(image: np.ndarray) -> bytes:
    ok, data = cv2.imencode(".png", image)
    assert ok
    return data.tobytes()


def _crafted_ihdr(width: int, height: int, bits: int = 16, colour: int = 0) -> bytes:
    """A real 1 x 1 PNG with its IHDR's size and kind rewritten (its CRC left stale)."""
    data = bytearray(_png_bytes(np.full((1, 1), 700, np.uint16)))
    data[16:20], data[20:24] = width.to_bytes(4, "big"), height.to_bytes(4, "big")
    data[24], data[25] = bits, colour
    return bytes(data)


def _frame_file(data: bytes, name: str = "f1.png") -> Build:
    def change(folder: Path) -> None:
        (folder / name).write_bytes(data)
    return _with_png(change)


def _npy(array: object, allow_pickle: bool = False) -> Build:
    def build(root: Path) -> str:
        np.save(root / "depth.npy", array, allow_pickle=allow_pickle)
        return str(root / "depth.npy")
    return build


def _raw(name: str, data: bytes) -> Build:
    def build(root: Path) -> str:
        (root / name).write_bytes(data)
        return str(root / name)
    return build


def _npz(**arrays: object) -> Build:
    def build(root: Path) -> str:
        np.savez(root / "seq.npz", **arrays)
        return str(root / "seq.npz")
    return build


def _npz_members(members: dict[str, bytes]) -> Build:
    def build(root: Path) -> str:
        with zipfile.ZipFile(root / "seq.npz", "w") as archive:
            for name, data in members.items():
                archive.writestr(name, data)
        return str(root / "seq.npz")
    return build


def _npy_bytes(array: object, allow_pickle: bool = False) -> bytes:
    buffer = io.BytesIO()
    np.save(buffer, array, allow_pickle=allow_pickle)
    return buffer.getvalue()


def _special(kind: str) -> Build:
    def build(root: Path) -> str:
        folder = _png_folder(root)
        if kind == "fifo frame":
            os.mkfifo(folder / "f9.png")
        elif kind == "folder named like a frame":
            (folder / "f9.png").mkdir()
        elif kind == "symlink loop frame":
            os.symlink(folder / "f9.png", folder / "f9.png")
        elif kind == "dangling symlink frame":
            os.symlink(folder / "missing.png", folder / "f9.png")
        elif kind == "symlink loop intrinsics":
            (folder / "intrinsics.json").unlink()
            os.symlink(folder / "intrinsics.json", folder / "intrinsics.json")
        elif kind == "fifo intrinsics":
            (folder / "intrinsics.json").unlink()
            os.mkfifo(folder / "intrinsics.json")
        elif kind == "folder as poses":
            (folder / "poses.npy").mkdir()
        return str(folder)
    return build


DEPTH = np.full((T, H, W), 700, np.uint16)
GOOD_KEYPOINT_NAMES = {"names": ["wrist", "thumb_tip"]}

CASES: dict[str, Build] = {
    # PNG folders
    "empty folder": lambda root: str((root / "rec").mkdir() or root / "rec"),
    "a folder of text files": lambda root: ((root / "rec").mkdir(), (root / "rec" / "a.txt").write_text("x"),
                                            str(root / "rec"))[2],
    "zero-byte frame": _frame_file(b""),
    "PNG signature only": _frame_file(b"\x89PNG\r\n\x1a\n"),
    "truncated header": _frame_file(_png_bytes(np.full((H, W), 700, np.uint16))[:20]),
    "data cut after the header (a later frame)": _frame_file(_png_bytes(np.full((H, W), 700, np.uint16))[:60]),
    "data cut after the header (the first frame)": _frame_file(_png_bytes(np.full((H, W), 700, np.uint16))[:60],
                                                               "f0.png"),
    "a JPEG named .png": _frame_file(cv2.imencode(".jpg", np.full((H, W), 70, np.uint8))[1].tobytes()),
    "8-bit grey frame": _frame_file(_png_bytes(np.full((H, W), 70, np.uint8))),
    "8-bit colour frame": _frame_file(_png_bytes(np.full((H, W, 3), 70, np.uint8))),
    "16-bit colour frame": _frame_file(_png_bytes(np.full((H, W, 3), 700, np.uint16))),
    "16-bit grey + alpha frame": _frame_file(_png_bytes(np.full((H, W, 4), 700, np.uint16))),
    "frame of another size": _frame_file(_png_bytes(np.full((H + 1, W), 700, np.uint16))),
    "header claims 0 x 0": _frame_file(_crafted_ihdr(0, 0)),
    "header claims 100000 x 100000": _frame_file(_crafted_ihdr(100_000, 100_000)),
    "header claims 30000 x 30000": _frame_file(_crafted_ihdr(30_000, 30_000)),
    "header claims the right size over 1 pixel of data": _frame_file(_crafted_ihdr(W, H)),
    "header claims an unknown colour type": _frame_file(_crafted_ihdr(W, H, 16, 7)),
    "all frames zero (no data)": lambda root: str(_png_folder(root, value=0) and root / "rec"),
    "frames at 65535 mm": lambda root: str(_png_folder(root, value=65530) and root / "rec"),
    "fifo frame": _special("fifo frame"),
    "folder named like a frame": _special("folder named like a frame"),
    "symlink loop frame": _special("symlink loop frame"),
    "dangling symlink frame": _special("dangling symlink frame"),
    # intrinsics.json
    "intrinsics not JSON": _intrinsics("{fx: 1"),
    "intrinsics not UTF-8": _intrinsics(b'{"fx": "\xff\xfe"}'),
    "intrinsics a list": _intrinsics("[1, 2, 3]"),
    "intrinsics a number": _intrinsics("5"),
    "intrinsics nested 100000 deep": _intrinsics("[" * 100_000 + "]" * 100_000),
    "intrinsics with a 5000-digit number": _intrinsics('{"fx": ' + "9" * 5000 + "}"),
    "intrinsics NaN": _intrinsics(json.dumps({"fx": float("nan"), "fy": 30, "cx": 16, "cy": 12, "width": W,
                                              "height": H})),
    "intrinsics negative fx": _intrinsics(json.dumps({"fx": -30, "fy": 30, "cx": 16, "cy": 12, "width": W,
                                                      "height": H})),
    "intrinsics half the keys": _intrinsics(json.dumps({"fx": 30, "fy": 30})),
    "intrinsics of another size": _intrinsics(json.dumps({"fx": 30, "fy": 30, "cx": 16, "cy": 12, "width": 64,
                                                          "height": 48})),
    "intrinsics with distortion": _intrinsics(json.dumps({"fx": 30, "fy": 30, "cx": 16, "cy": 12, "width": W,
                                                          "height": H, "distortion": [0.1, 0, 0, 0]})),
    "intrinsics as booleans": _intrinsics(json.dumps({"fx": True, "fy": 30, "cx": 16, "cy": 12, "width": W,
                                                      "height": H})),
    "unknown encoding": _intrinsics(json.dumps({"encoding": "rgbd"})),
    "depth_scale 0": _intrinsics(json.dumps({"depth_scale": 0})),
    "depth_scale -1": _intrinsics(json.dumps({"depth_scale": -1})),
    "depth_scale 1e-300": _intrinsics(json.dumps({"depth_scale": 1e-300})),
    "depth_scale 1e300": _intrinsics(json.dumps({"depth_scale": 1e300})),
    "depth_scale a string": _intrinsics(json.dumps({"depth_scale": "abc"})),
    "symlink loop intrinsics": _special("symlink loop intrinsics"),
    "fifo intrinsics": _special("fifo intrinsics"),
    # ground truth and keypoints beside a folder
    "zero-byte poses": _frame_file(b"", "poses.npy"),
    "poses of the wrong length": _side_npy("poses.npy", np.zeros((T + 1, 26))),
    "poses 1-D": _side_npy("poses.npy", np.zeros(26)),
    "poses with 20 DOF": _side_npy("poses.npy", np.zeros((T, 20))),
    "poses pickled objects": _side_npy("poses.npy", np.array([{"a": 1}] * T, dtype=object), allow_pickle=True),
    "poses complex": _side_npy("poses.npy", np.zeros((T, 26), complex)),
    "poses strings": _side_npy("poses.npy", np.full((T, 26), "x")),
    "poses NaN": _side_npy("poses.npy", np.full((T, 26), np.nan)),
    "poses header claims 5e9 values": _frame_file(_claiming_npy((5_000_000_000,)), "poses.npy"),
    "folder as poses": _special("folder as poses"),
    "keypoints without names": _side_npy("keypoints.npy", np.zeros((T, 2, 3))),
    "keypoint names without keypoints": _frame_file(json.dumps(GOOD_KEYPOINT_NAMES).encode(), "keypoints.json"),
    "keypoints of the wrong shape": lambda root: (_side_npy("keypoints.npy", np.zeros((T, 3, 3)))(root),
                                                  (root / "rec" / "keypoints.json").write_text(
                                                      json.dumps(GOOD_KEYPOINT_NAMES)))[0],
    "unknown keypoint names": lambda root: (_side_npy("keypoints.npy", np.zeros((T, 2, 3)))(root),
                                            (root / "rec" / "keypoints.json").write_text(
                                                json.dumps({"names": ["wrist", "sixth_finger"]})))[0],
    "keypoint names twice": lambda root: (_side_npy("keypoints.npy", np.zeros((T, 2, 3)))(root),
                                          (root / "rec" / "keypoints.json").write_text(
                                              json.dumps({"names": ["wrist", "wrist"]})))[0],
    "keypoints NaN": lambda root: (_side_npy("keypoints.npy", np.full((T, 2, 3), np.nan))(root),
                                   (root / "rec" / "keypoints.json").write_text(json.dumps(GOOD_KEYPOINT_NAMES)))[0],
    # .npy stacks
    "zero-byte .npy": _raw("depth.npy", b""),
    "not an .npy": _raw("depth.npy", b"hello"),
    ".npy header claims 5e9 values": _raw("depth.npy", _claiming_npy((5_000_000_000,))),
    ".npy header claims a negative size": _raw("depth.npy", _claiming_npy((-5,))),
    ".npy of pickled objects": _npy(np.array([None, 1], dtype=object), allow_pickle=True),
    ".npy 2-D": _npy(np.zeros((H, W))),
    ".npy 4-D": _npy(np.zeros((T, H, W, 1))),
    ".npy of 0 frames": _npy(np.zeros((0, H, W))),
    ".npy complex": _npy(np.zeros((T, H, W), complex)),
    ".npy booleans": _npy(np.ones((T, H, W), bool)),
    ".npy strings": _npy(np.full((T, H, W), "x")),
    ".npy structured": _npy(np.zeros((T, H, W), [("a", "f4"), ("b", "f4")])),
    ".npy negative depth": _npy(np.full((T, H, W), -5.0)),
    ".npy NaN": _npy(np.full((T, H, W), np.nan)),
    ".npy inf": _npy(np.full((T, H, W), np.inf)),
    ".npy in metres": _npy(np.full((T, H, W), 0.7)),
    ".npy beyond float32": _npy(np.full((T, H, W), 1e300)),
    ".npy int64 huge": _npy(np.full((T, H, W), 2**62, np.int64)),
    ".npy of another size than 4:3 without intrinsics": _npy(np.full((T, 25, 32), 700.0)),
    # .npz archives
    "zero-byte .npz": _raw("seq.npz", b""),
    "an .npz that is not a zip": _raw("seq.npz", b"PK\x03\x04garbage"),
    ".npz without depth": _npz(poses=np.zeros((T, 26))),
    ".npz with pickled depth": _npz_members({"depth.npy": _npy_bytes(np.array([None], object), True)}),
    ".npz depth header claims 5e9 values": _npz_members({"depth.npy": _claiming_npy((5_000_000_000,))}),
    ".npz intrinsics three numbers": _npz(depth=DEPTH, intrinsics=np.array([30.0, 30.0, 16.0])),
    ".npz intrinsics strings": _npz(depth=DEPTH, intrinsics=np.array(["a", "b", "c", "d"])),
    ".npz intrinsics NaN": _npz(depth=DEPTH, intrinsics=np.array([np.nan, 30.0, 16.0, 12.0])),
    ".npz masks of another shape": _npz(depth=DEPTH, masks=np.ones((T, H, W + 1), bool)),
    ".npz masks of floats": _npz(depth=DEPTH, masks=np.ones((T, H, W))),
    ".npz keypoints without names": _npz(depth=DEPTH, keypoints=np.zeros((T, 2, 3))),
    ".npz keypoint names as numbers": _npz(depth=DEPTH, keypoints=np.zeros((T, 2, 3)), keypoint_names=np.arange(2)),
    ".npz poses of the wrong length": _npz(depth=DEPTH, poses=np.zeros((T + 2, 26))),
    ".npz member in a folder": _npz_members({"x/depth.npy": _npy_bytes(DEPTH)}),
    ".npz member not an .npy": _npz_members({"depth.npy": b"hello"}),
    # a good recording of each kind, as the control
    "good PNG folder": lambda root: str(_png_folder(root)),
    "good .npz": _npz(depth=DEPTH, intrinsics=np.array([30.0, 30.0, 16.0, 12.0])),
}


def outcome(name: str, root: Path) -> tuple[str, str]:
    """``(kind, message)`` for case ``name`` built under ``root``: kind ``"refused"`` (a ``ValueError`` naming
    the input's file or folder), ``"accepted"`` (every frame read) or ``"crashed"``."""
    from hand_fit_env.model import HandModel
    from hand_fit_env.sequences import make_sequence

    target = CASES[name](root)
    signal.signal(signal.SIGALRM, _hung)
    signal.alarm(HANG_S)
    try:
        sequence = make_sequence(target, HandModel())
        for t in range(len(sequence)):
            sequence.observed_depth(t, None)
    except ValueError as exc:
        message = str(exc)
        named = str(root) in message
        return ("refused" if named and "\n" not in message else "crashed"), message
    except Exception as exc:  # noqa: BLE001  (the point: anything else is a crash)
        return "crashed", f"{type(exc).__name__}: {exc}"
    finally:
        signal.alarm(0)
    return "accepted", f"{len(sequence)} frames"


#: seconds a case may take before it counts as hung (a blocking read)
HANG_S = 20


class Hung(Exception):
    """A case that did not finish within :data:`HANG_S`."""


def _hung(signum: int, frame: object) -> None:
    raise Hung(f"no answer within {HANG_S} s")


def main(argv: list[str]) -> int:
    import logging
    import tempfile

    logging.basicConfig(level=logging.ERROR)  # the camera-assumed warnings are not outcomes

    counts = {"refused": 0, "accepted": 0, "crashed": 0}
    for name in CASES:
        with tempfile.TemporaryDirectory() as folder:
            kind, message = outcome(name, Path(folder))
        counts[kind] += 1
        if "--show" in argv or kind == "crashed":
            print(f"{kind:8s} {name}: {message.replace(folder, '<dir>')[:160]}")
    print(f"{len(CASES)} crafted inputs: {counts['refused']} refused cleanly, {counts['accepted']} accepted, "
          f"{counts['crashed']} crashing")
    return 1 if counts["crashed"] else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
