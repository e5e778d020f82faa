"""The depth sensors' noise models (hand_fit_env.sensors): each term measured on frames whose answer is known
(a plane facing the camera, a tilted plane, a square in front of a wall, a groove), and the preset names."""

from __future__ import annotations

import numpy as np
import pytest

from hand_fit_env import Camera, HandModel
from hand_fit_env.noise import SensorNoise
from hand_fit_env.sensors import NOISE_PRESETS, ActiveStereoNoise, TimeOfFlightNoise
from hand_fit_env.sequences import is_suite_name, make_sequence

CAMERA = Camera()  # the Kinect v1 at 640 x 480: the models' pixel sizes are given at it
H, W = CAMERA.height, CAMERA.width


def plane(z_mm: float = 600.0) -> np.ndarray:
    return np.full((H, W), z_mm)


def square_before_wall(near: float = 600.0, far: float | None = 900.0, size: int = 80) -> np.ndarray:
    depth = np.zeros((H, W)) if far is None else np.full((H, W), far)
    depth[200:200 + size, 300:300 + size] = near
    return depth


def quiet(model, **changes):
    """``model`` with every term but those in ``changes`` left as it is (a dataclass replace)."""
    from dataclasses import replace

    return replace(model, **changes)


def rng():
    return np.random.default_rng(7)


@pytest.mark.parametrize("name", sorted(NOISE_PRESETS))
def test_a_model_is_a_function_of_its_generator(name):
    model, depth = NOISE_PRESETS[name], square_before_wall()
    before = depth.copy()
    first, second = model.apply(depth, CAMERA, rng()), model.apply(depth, CAMERA, rng())
    assert first.dtype == np.float32 and first.shape == (H, W) and np.array_equal(first, second)
    assert np.array_equal(depth, before) and not np.array_equal(first, model.apply(depth, CAMERA,
                                                                                   np.random.default_rng(8)))
    with pytest.raises(ValueError, match=r"one \(H, W\) frame"):
        model.apply(np.zeros((2, H, W)), CAMERA, rng())


def test_the_kinect_preset_is_the_suite_s_noise():
    assert NOISE_PRESETS["kinect-v1"] == SensorNoise()


def test_time_of_flight_noise_grows_with_distance_and_incidence():
    model = quiet(TimeOfFlightNoise(), flying_probability=0.0, multipath_gain=0.0)
    facing = model.apply(plane(600.0), CAMERA, rng()) - 600.0
    assert abs(facing.std() - 1.5 * 0.6) < 0.05 and abs(facing.mean()) < 0.02
    far = model.apply(plane(1200.0), CAMERA, rng()) - 1200.0
    assert abs(far.std() - 1.5 * 1.2) < 0.08
    u = np.arange(W, dtype=np.float64)[None, :].repeat(H, 0)
    z = 600.0 + (u - W / 2) * 600.0 / CAMERA.fx * np.tan(np.radians(60.0))  # turned 60 deg: cos 0.5
    tilted = model.apply(z, CAMERA, rng()) - z
    middle = tilted[:, W // 2 - 40:W // 2 + 40]
    assert abs(middle.std() - 1.5 * 0.6 / np.sqrt(0.5)) < 0.1


def test_time_of_flight_mixes_both_sides_of_an_edge_and_trails_behind_a_silhouette():
    model = quiet(TimeOfFlightNoise(), sigma_1m_mm=0.0, multipath_gain=0.0)
    depth = square_before_wall()
    out = model.apply(depth, CAMERA, rng())
    between = (out > 601.0) & (out < 899.0)
    edge = np.zeros((H, W), bool)
    edge[199:281, 299:381] = True
    edge[201:279, 301:379] = False  # the rings either side of the square's border
    assert not between[~edge].any() and 0.3 < between[edge].mean() < 0.6  # half of them, mixed
    alone = model.apply(square_before_wall(far=None), CAMERA, rng())
    behind = (alone > 600.5) & (alone <= 900.0)
    assert behind.any() and not (alone[~edge & (alone > 0)] != 600.0).any()  # a trail up to 300 mm back


def test_time_of_flight_pushes_a_concave_corner_back():
    model = quiet(TimeOfFlightNoise(), sigma_1m_mm=0.0, flying_probability=0.0)
    u = np.arange(W, dtype=np.float64)[None, :].repeat(H, 0)
    groove = 630.0 - 0.5 * np.abs(u - W / 2)  # deepest in the middle: a corner open towards the camera
    out = model.apply(groove, CAMERA, rng()) - groove
    assert out[:, W // 2].mean() > 0.5 and out.max() <= 15.0 + 1e-4
    assert np.abs(out[:, 100:200]).max() < 1e-3  # flat away from the corner
    wall = model.apply(square_before_wall(), CAMERA, rng()) - square_before_wall()
    assert np.abs(wall).max() < 1e-3  # a background beside a silhouette is an edge, not a corner


def test_stereo_noise_is_the_disparity_rms_formula():
    model = quiet(ActiveStereoNoise(), holes_per_frame=0.0)
    out = model.apply(plane(600.0), CAMERA, rng()) - 600.0
    expected = 600.0 ** 2 * 0.08 / (CAMERA.fx * 50.0)
    assert abs(out.std() - expected) < 0.05


def test_stereo_leaves_the_occluded_strip_left_of_a_foreground_edge_empty():
    model = quiet(ActiveStereoNoise(), holes_per_frame=0.0, subpixel_px=0.0, window_px=1)
    out = model.apply(square_before_wall(), CAMERA, rng())
    row = out[240]
    band = np.nonzero(row[:300] == 0)[0]
    width = CAMERA.fx * 50.0 * (1 / 600.0 - 1 / 900.0)  # 16 px
    assert band.size and abs(band.size - width) <= 1 and band.max() == 299
    assert np.all(out[out > 0] > 0) and not (out[:, 381:] == 0).any()  # nothing missing right of it


def test_stereo_fattens_a_silhouette_by_half_its_window():
    model = quiet(ActiveStereoNoise(), holes_per_frame=0.0, subpixel_px=0.0)
    out = model.apply(square_before_wall(far=None), CAMERA, rng())
    assert np.count_nonzero(out[240]) == 80 + 2 * 3
    half = model.apply(square_before_wall(far=None)[::2, ::2], CAMERA.scaled(0.5), rng())
    assert np.count_nonzero(half[120]) == 40 + 2 * 2  # 1.5 px at 320 x 240, rounded


def test_parameters_are_checked():
    with pytest.raises(ValueError, match="TimeOfFlightNoise.sigma_1m_mm"):
        TimeOfFlightNoise(sigma_1m_mm=-1.0)
    with pytest.raises(ValueError, match="flying_probability"):
        TimeOfFlightNoise(flying_probability=2.0)
    with pytest.raises(ValueError, match="window_px"):
        ActiveStereoNoise(window_px=0)


def test_every_suite_name_takes_a_sensor_suffix():
    model = HandModel()
    for name, kind in (("paper-synthetic-tof", TimeOfFlightNoise), ("wrist-turn@shape1+arm+body-stereo",
                                                                   ActiveStereoNoise)):
        assert is_suite_name(name)
        sequence = make_sequence(name, model)
        assert isinstance(sequence.noise, kind) and sequence.name == name
    assert not is_suite_name("paper-synthetic-tof-noisy")


def test_time_of_flight_drops_half_of_a_grazing_surface():
    model = quiet(TimeOfFlightNoise(), sigma_1m_mm=0.0, flying_probability=0.0, multipath_gain=0.0)
    u = np.arange(W, dtype=np.float64)[None, :].repeat(H, 0)
    z = 600.0 + (u - W / 2) * 600.0 / CAMERA.fx * np.tan(np.radians(85.0))  # cos 0.087 < cos_min 0.15
    z = np.where((z > 400.0) & (z < 900.0), z, 0.0)  # steps below the 20 mm edge jump
    out = model.apply(z, CAMERA, rng())
    assert abs(np.mean(out[z > 0] == 0) - 0.5) < 0.02
