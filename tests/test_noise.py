"""SensorNoise: each term does what the docstring says, seeded and bounded."""

import dataclasses

import gymnasium as gym
import numpy as np
import pytest
from helpers import SMALL

from hand_fit_env import Camera
from hand_fit_env.noise import SensorNoise

OFF = SensorNoise(axial_sigma_mm=0, axial_sigma_growth_mm_per_m2=0, disparity_step_px=0, edge_dropout=0,
                  holes_per_frame=0)


def hand_frame(depth_mm: float = 600.0) -> np.ndarray:
    frame = np.zeros((60, 80), np.float32)
    frame[10:50, 20:60] = depth_mm
    return frame


def test_all_terms_off_is_the_identity():
    frame = hand_frame()
    np.testing.assert_array_equal(OFF.apply(frame, SMALL, np.random.default_rng(0)), frame)


def test_axial_noise_grows_with_distance_as_the_kinect_model():
    rng = np.random.default_rng(0)
    only_axial = dataclasses.replace(OFF, axial_sigma_mm=1.2, axial_sigma_growth_mm_per_m2=1.9)
    for z, sigma in ((600.0, 1.2 + 1.9 * 0.2**2), (1500.0, 1.2 + 1.9 * 1.1**2)):
        frame = hand_frame(z)
        noisy = only_axial.apply(frame, SMALL, rng)
        residual = (noisy - frame)[frame > 0]
        assert residual.std() == pytest.approx(sigma, rel=0.05)
        assert abs(residual.mean()) < 4 * sigma / np.sqrt(residual.size)  # unbiased, within 4 standard errors
        assert np.all(noisy[frame == 0] == 0)  # no data stays no data


def test_quantisation_steps_follow_disparity():
    camera = Camera()  # fx = 575.8
    only_quant = dataclasses.replace(OFF, disparity_step_px=1 / 8)
    frame = np.linspace(590.0, 610.0, 4000, dtype=np.float32).reshape(40, 100)
    levels = np.unique(only_quant.apply(frame, camera, np.random.default_rng(0)))
    step = np.diff(levels).mean()
    assert step == pytest.approx(600.0**2 / (8 * 575.8 * 75.0), rel=0.05)  # about 1.04 mm at 600 mm
    local_half_step = 1.02 * frame**2 / (2 * 8 * 575.8 * 75.0)  # rounding moves depth by at most half a step
    assert np.all(np.abs(only_quant.apply(frame, camera, np.random.default_rng(0)) - frame) <= local_half_step)


def test_edges_drop_out_and_holes_appear_only_on_the_hand():
    frame = hand_frame()
    edges = dataclasses.replace(OFF, edge_dropout=1.0).apply(frame, SMALL, np.random.default_rng(0))
    assert np.all(edges[10, 20:60] == 0) and np.all(edges[11:49, 21:59] == 600.0)
    holes = dataclasses.replace(OFF, holes_per_frame=20.0, hole_radius_px=(2, 2)).apply(
        frame, SMALL, np.random.default_rng(1))
    lost = (frame > 0) & (holes == 0)
    assert 0 < lost.sum() < (frame > 0).sum() / 2
    assert np.all(holes[frame == 0] == 0)


def test_the_generator_fixes_the_noise():
    frame = hand_frame()
    noise = SensorNoise()
    a = noise.apply(frame, SMALL, np.random.default_rng(5))
    np.testing.assert_array_equal(a, noise.apply(frame, SMALL, np.random.default_rng(5)))
    assert not np.array_equal(a, noise.apply(frame, SMALL, np.random.default_rng(6)))


@pytest.mark.parametrize("bad", [{"edge_dropout": 1.5}, {"axial_sigma_mm": -1.0}, {"holes_per_frame": float("nan")},
                                 {"hole_radius_px": (3, 1)}])
def test_bad_parameters_are_rejected(bad):
    with pytest.raises(ValueError, match="SensorNoise"):
        SensorNoise(**bad)


def test_noisy_paper_sequence_is_seeded_by_reset():
    env = gym.make("HandFit-v0", sequence="paper-synthetic-noisy", camera=SMALL)
    try:
        hand = env.unwrapped
        obs0, _ = env.reset(seed=0)
        again, _ = env.reset(seed=0)
        other, _ = env.reset(seed=1)
        np.testing.assert_array_equal(obs0["depth"], again["depth"])
        assert not np.array_equal(obs0["depth"], other["depth"])
        clean = hand.render_pose(hand.sequence.ground_truth[0])
        assert 0.5 < np.abs(obs0["depth"] - clean)[(obs0["depth"] > 0) & (clean > 0)].mean() < 3.0
        assert ((clean > 0) & (obs0["depth"] == 0)).sum() > 0  # lost edges / holes
        np.testing.assert_array_equal(hand.observed_frame(0), other["depth"])  # the episode's own noise
    finally:
        env.close()


def test_switching_edge_dropout_off_leaves_the_holes_where_they_were():
    depth = np.zeros((60, 80), np.float32)
    depth[10:50, 20:60] = 600.0
    camera = Camera().scaled(0.125)
    holes_only = SensorNoise(axial_sigma_mm=0, axial_sigma_growth_mm_per_m2=0, disparity_step_px=0,
                             edge_dropout=0.0, holes_per_frame=3.0)
    with_dropout = SensorNoise(axial_sigma_mm=0, axial_sigma_growth_mm_per_m2=0, disparity_step_px=0,
                               edge_dropout=1.0, holes_per_frame=3.0)
    a = holes_only.apply(depth, camera, np.random.default_rng(4))
    b = with_dropout.apply(depth, camera, np.random.default_rng(4))
    inner = np.zeros_like(depth, bool)
    inner[11:49, 21:59] = True  # away from the edge that dropout empties
    np.testing.assert_array_equal(a[inner] == 0, b[inner] == 0)
    assert (a[inner] == 0).any()  # there are holes to compare
