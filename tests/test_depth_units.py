"""Depth units on loading: mm by default, depth_scale (mm per stored unit), metres-like float depth refused."""

import json

import cv2
import numpy as np
import pytest

from hand_fit_env import Camera
from hand_fit_env.sequences import SequenceFileError, load_recording
from hand_fit_env.sequences.recorded import MIN_PLAUSIBLE_MM

CAM = Camera().scaled(0.25)  # 160 x 120


def scene_m(frames: int = 2) -> np.ndarray:
    """A hand at 0.6 m before a wall at 1.5 m, in metres, with no-data holes."""
    depth = np.full((frames, 120, 160), 1.5)
    depth[:, 40:80, 60:90] = 0.6
    depth[:, ::9, ::13] = 0.0
    return depth


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_float_npy_in_metres_is_refused_with_the_unit_and_the_fix(tmp_path, dtype):
    path = tmp_path / "metres.npy"
    np.save(path, scene_m().astype(dtype))
    with pytest.raises(SequenceFileError) as exc:
        load_recording(path)
    message = str(exc.value)
    assert str(path) in message and "metres" in message and "depth_scale=1000" in message
    assert "100% of the valid values are below 10 mm" in message and "0.6..1.5" in message


def test_depth_scale_reads_metres_as_millimetres(tmp_path):
    np.save(tmp_path / "metres.npy", scene_m())
    sequence = load_recording(tmp_path / "metres.npy", depth_scale=1000)
    np.testing.assert_allclose(sequence.frames, scene_m() * 1000)
    assert sequence.frames[0, 50, 70] == 600.0 and sequence.frames.dtype == np.float32


def test_metres_in_an_npz_or_by_intrinsics_json(tmp_path):
    np.savez(tmp_path / "m.npz", depth=scene_m(), intrinsics=np.array([CAM.fx, CAM.fy, CAM.cx, CAM.cy]))
    with pytest.raises(SequenceFileError, match="m.npz: depth looks like metres"):
        load_recording(tmp_path / "m.npz")
    assert load_recording(tmp_path / "m.npz", depth_scale=1000.0).frames.max() == 1500.0
    (tmp_path / "intrinsics.json").write_text(json.dumps({"depth_scale": 1000}))  # fx... come from the npz
    assert load_recording(tmp_path / "m.npz").frames.max() == 1500.0


def test_the_argument_overrides_intrinsics_json(tmp_path):
    np.save(tmp_path / "tenth.npy", scene_m() * 10000)  # 1/10 mm
    (tmp_path / "intrinsics.json").write_text(json.dumps(
        {"fx": CAM.fx, "fy": CAM.fy, "cx": CAM.cx, "cy": CAM.cy, "width": 160, "height": 120, "depth_scale": 1.0}))
    assert load_recording(tmp_path / "tenth.npy").frames.max() == 15000.0  # as the file says
    np.testing.assert_allclose(load_recording(tmp_path / "tenth.npy", depth_scale=0.1).frames.max(), 1500.0)
    with pytest.raises(SequenceFileError, match=r"tenth.npy: depth looks like metres.*times depth_scale 0.0001"):
        load_recording(tmp_path / "tenth.npy", depth_scale=1e-4)  # the check is made after scaling


def test_png_folders_take_depth_scale_too(tmp_path):
    for t in range(2):
        assert cv2.imwrite(str(tmp_path / f"f{t}.png"), np.full((120, 160), 6000, np.uint16))  # 1/10 mm
    assert np.all(load_recording(tmp_path).frames == 6000.0)
    np.testing.assert_allclose(load_recording(tmp_path, depth_scale=0.1).frames, 600.0)
    small = tmp_path / "small"
    small.mkdir()
    assert cv2.imwrite(str(small / "f0.png"), np.full((120, 160), 3, np.uint16))
    assert np.all(load_recording(small).frames == 3.0)  # integers are never metres-like: read as they are


@pytest.mark.parametrize("bad", [0, -1000.0, np.nan, np.inf, "metres", None])
def test_bad_depth_scale_arguments(tmp_path, bad):
    np.save(tmp_path / "mm.npy", scene_m() * 1000)
    if bad is None:
        assert load_recording(tmp_path / "mm.npy", depth_scale=bad).frames.max() == 1500.0  # None: from the files
        return
    with pytest.raises(ValueError, match="depth_scale"):
        load_recording(tmp_path / "mm.npy", depth_scale=bad)


def test_plausible_millimetres_pass(tmp_path):
    mm = scene_m() * 1000
    mm[:, :3, :3] = 4.0  # a few flying pixels closer than 10 mm do not make it metres
    np.save(tmp_path / "mm.npy", mm.astype(np.float32))
    assert load_recording(tmp_path / "mm.npy").frames[0, 0, 0] == 4.0
    np.save(tmp_path / "empty.npy", np.zeros((2, 120, 160)))  # no valid pixel: nothing to judge
    assert not load_recording(tmp_path / "empty.npy").frames.any()
    edge = np.full((1, 120, 160), MIN_PLAUSIBLE_MM, np.float32)  # at the limit: still mm
    np.save(tmp_path / "edge.npy", edge)
    assert load_recording(tmp_path / "edge.npy").frames.min() == MIN_PLAUSIBLE_MM


def test_non_numeric_npy_is_refused(tmp_path):
    np.save(tmp_path / "bool.npy", np.ones((2, 120, 160), bool))
    with pytest.raises(SequenceFileError, match="bool.npy: depth must hold real values in mm"):
        load_recording(tmp_path / "bool.npy")
