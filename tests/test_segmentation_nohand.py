"""Segmentation decides 'no hand' for frames whose blobs are not hand-like (a wall, a desk, a torso)."""

import gymnasium as gym
import numpy as np
import pytest
from helpers import SMALL

from hand_fit_env import Camera, DepthSequence, HandModel
from hand_fit_env.cli import main
from hand_fit_env.segmentation import (
    MAX_HAND_AREA_M2,
    MAX_HAND_BORDER_FRACTION,
    blob_area_m2,
    border_fraction,
    segment_depth_band,
)
from hand_fit_env.sequences import save_npz

QVGA = Camera().scaled(0.5)  # 320 x 240, fx = fy = 287.9
F = (QVGA.fx, QVGA.fy)


def hand_patch(depth_mm: float, width_mm: float = 90.0, height_mm: float = 190.0, cam: Camera = QVGA):
    """A flat hand-sized rectangle (palm and fingers) in the image centre at ``depth_mm``: (rows, cols) slices."""
    w, h = round(width_mm * cam.fx / depth_mm), round(height_mm * cam.fy / depth_mm)
    r0, c0 = cam.height // 2 - h // 2, cam.width // 2 - w // 2
    return slice(r0, r0 + h), slice(c0, c0 + w)


@pytest.mark.parametrize("focal", [None, F])
@pytest.mark.parametrize("wall_mm", [250.0, 900.0, 1800.0])
def test_a_frame_holding_only_a_wall_has_no_hand(focal, wall_mm):
    wall = np.full(QVGA.shape, wall_mm, np.float32)
    wall[::7, ::11] = 0.0  # sensor holes change nothing
    wall += np.linspace(0, 30, QVGA.width, dtype=np.float32) * (wall > 0)  # a slightly slanted wall
    assert not segment_depth_band(wall, focal_px=focal).any()


def test_a_full_frame_wall_at_250_mm_is_caught_by_the_border_not_the_size():
    wall = np.full(QVGA.shape, 250.0, np.float32)
    everything = np.ones(QVGA.shape, bool)
    assert blob_area_m2(wall, everything, F) < MAX_HAND_AREA_M2  # 0.058 m^2: a wall this close is small
    assert border_fraction(everything) == 1.0 > MAX_HAND_BORDER_FRACTION
    assert segment_depth_band(wall, focal_px=F, max_border_fraction=1.0).all()  # border test off: kept
    assert not segment_depth_band(wall, focal_px=F).any()


def test_a_large_object_mid_image_needs_the_focal_length_to_be_rejected():
    depth = np.zeros(QVGA.shape, np.float32)
    depth[40:200, 60:260] = 900.0  # a torso-sized box: 0.6 m x 0.5 m, 0.31 m^2, touching no border
    blob = depth > 0
    assert border_fraction(blob) == 0 and blob_area_m2(depth, blob, F) == pytest.approx(0.3125, rel=0.01)
    assert (segment_depth_band(depth) > 0).sum() == blob.sum()  # no focal length: the border test only
    assert not segment_depth_band(depth, focal_px=F).any()
    assert not segment_depth_band(depth, focal_px=QVGA.fx).any()  # one focal length for both axes
    assert segment_depth_band(depth, focal_px=F, max_area_m2=np.inf).any()  # size test off


def test_a_desk_along_the_bottom_of_the_image_is_not_the_hand():
    depth = np.zeros(QVGA.shape, np.float32)
    depth[80:, :] = np.linspace(700, 800, 160, dtype=np.float32)[:, None]  # lower two thirds: a desk top
    assert border_fraction(depth > 0) == pytest.approx(0.57, abs=0.01)
    assert not segment_depth_band(depth).any()
    assert not segment_depth_band(depth, focal_px=F).any()


@pytest.mark.parametrize("hand_mm", [250.0, 600.0, 1200.0])
@pytest.mark.parametrize("wall_mm", [None, 1500.0])
def test_a_hand_sized_blob_is_kept_alone_or_before_a_wall(hand_mm, wall_mm):
    depth = np.full(QVGA.shape, wall_mm or 0.0, np.float32)
    rows, cols = hand_patch(hand_mm)
    depth[rows, cols] = hand_mm
    hand = np.zeros(QVGA.shape, bool)
    hand[rows, cols] = True
    for focal in (None, F):
        out = segment_depth_band(depth, focal_px=focal)
        np.testing.assert_array_equal(out > 0, hand)
        assert np.all(out[hand] == hand_mm)


def test_a_hand_with_a_forearm_to_the_image_edge_is_kept():
    for hand_mm in (250.0, 600.0):
        depth = np.full(QVGA.shape, 2500.0, np.float32)  # background beyond max_depth_mm
        rows, cols = hand_patch(hand_mm)
        depth[rows, cols] = hand_mm
        half = round(35 * QVGA.fx / hand_mm)  # a 70 mm wide forearm from the palm down out of the image
        centre = QVGA.width // 2
        depth[rows.stop:, centre - half:centre + half] = np.linspace(
            hand_mm + 5, hand_mm + 60, QVGA.height - rows.stop, dtype=np.float32)[:, None]
        out = segment_depth_band(depth, focal_px=F)
        np.testing.assert_array_equal(out > 0, depth < 2000)


def test_the_nearest_blob_that_fails_is_skipped_for_a_hand_like_one_in_the_band():
    depth = np.zeros(QVGA.shape, np.float32)
    depth[:, :200] = 700.0  # a cupboard side filling the left of the image, on 57 % of the border
    rows, cols = hand_patch(720.0)
    depth[rows, slice(cols.start + 60, cols.stop + 60)] = 720.0  # the hand on the right, in the band
    out = segment_depth_band(depth, focal_px=F)
    assert not out[:, :150].any() and np.all(out[rows, cols.start + 60:cols.stop + 60] == 720.0)


def test_hand_like_limits_are_checked():
    depth = np.full((10, 10), 500.0, np.float32)
    for bad in (0, -3.0, np.nan, np.inf, (1.0, 2.0, 3.0), "wide"):
        with pytest.raises(ValueError, match="focal_px"):
            segment_depth_band(depth, focal_px=bad)
    for bad in (0, -1.0, np.nan):
        with pytest.raises(ValueError, match="max_area_m2"):
            segment_depth_band(depth, max_area_m2=bad)
    for bad in (-0.1, 1.5, np.nan):
        with pytest.raises(ValueError, match="max_border_fraction"):
            segment_depth_band(depth, max_border_fraction=bad)
    assert not segment_depth_band(depth).any()  # a tiny frame full of one blob: all of it is border
    assert segment_depth_band(depth, max_border_fraction=1.0).all()


def bundled_hand_frames(poses):
    pytest.importorskip("numba", reason="the [raycast] extra is part of [dev]")
    from hand_fit_env.render import make_renderer

    with make_renderer(HandModel(), QVGA, backend="raycast", threads=1) as renderer:
        return renderer.render(poses)


def test_the_bundled_hand_at_the_nearest_and_farthest_depths_is_kept():
    """The model at global_tz 250 mm (up to 29 % of a 320 x 240 image, up to 16 % of its border) and 1200 mm,
    facing the camera, turned, tilted, off-centre and part out of the image, with random finger poses."""
    model = HandModel()
    rng = np.random.default_rng(0)
    poses = []
    for tz in (250.0, 1200.0):
        offsets = [(0, 0), (0, 60), (80, 0), (-80, -60)] if tz == 250 else [(0, 0)]
        for rx, ry, rz in [(0, 0, 0), (0, 0, 45), (0, 0, 90), (60, 0, 0), (-60, 0, 0), (0, 60, 0), (0, 80, 0),
                           (30, 30, 30), (90, 0, 0), (180, 0, 0)]:
            for tx, ty in offsets:
                pose = model.rest_pose.copy()
                pose[:6] = [tx, ty, tz, rx, ry, rz]
                poses.append(pose)
        for _ in range(8):
            pose = model.lower + rng.random(model.dim) * (model.upper - model.lower)
            pose[:3] = [rng.uniform(-60, 60), rng.uniform(-50, 50), tz]
            poses.append(pose)
    frames = bundled_hand_frames(np.stack(poses))
    largest = max(blob_area_m2(f, f > 0, F) for f in frames)
    assert 0.01 < largest < MAX_HAND_AREA_M2 / 3  # an open flat hand: about 0.0155 m^2 at any depth
    assert max(border_fraction(f > 0) for f in frames) < MAX_HAND_BORDER_FRACTION / 2
    for pose, frame in zip(poses, frames, strict=True):
        assert frame.any(), pose[:6]
        before = segment_depth_band(frame, max_border_fraction=1.0)  # what the band alone keeps
        np.testing.assert_array_equal(segment_depth_band(frame, focal_px=F), before, err_msg=str(pose[:6]))
        assert before.any()


def with_a_wall_frame(hand_frames: np.ndarray, t: int, wall_mm: float = 900.0) -> np.ndarray:
    frames = np.round(hand_frames).astype(np.float32)
    frames[t] = wall_mm
    return frames


@pytest.fixture(scope="module")
def rec_gap(hand, renderer) -> DepthSequence:
    """Three recorded frames of the hand at 160 x 120; frame 1 holds only a wall at 900 mm."""
    truth = np.repeat(hand.rest_pose[None], 3, axis=0)
    truth[:, :3] = [[0, 0, 600], [5, 0, 600], [10, 0, 600]]
    return DepthSequence(with_a_wall_frame(renderer.render(truth), 1), SMALL, truth, name="rec_gap")


def test_the_env_shows_a_wall_frame_empty(rec_gap):
    env = gym.make("HandFit-v0", sequence=rec_gap, tessellation=(12, 6))
    try:
        _, info = env.reset(seed=0)
        assert info["observed_pixels"] > 0
        obs, _, _, _, info = env.step(rec_gap.ground_truth[0])
        assert info["frame"] == 0 and info["observed_pixels"] > 0 and not obs["depth"].any()  # frame 1: empty
        obs, reward, _, _, info = env.step(rec_gap.ground_truth[1])
        assert info["frame"] == 1 and info["observed_pixels"] == 0 and np.isfinite(reward)
        assert obs["depth"].any()  # frame 2 is the hand again
    finally:
        env.close()


def test_track_lists_the_wall_frame(rec_gap, tmp_path, capsys):
    path = save_npz(rec_gap, tmp_path / "rec_gap.npz")
    out = tmp_path / "run"
    assert main(["track", "--sequence", str(path), "--method", "pso", "--evaluations-per-frame", "60",
                 "--no-video", "--quiet", "--strip-frames", "0", "--out", str(out)]) == 0
    assert "frames [1]" in capsys.readouterr().err  # the warning that lists the frames without a hand
    rows = (out / "errors.csv").read_text().splitlines()
    column = rows[0].split(",").index("observed_pixels")
    pixels = [int(row.split(",")[column]) for row in rows[1:]]
    assert pixels[1] == 0 and pixels[0] > 0 and pixels[2] > 0


@pytest.mark.parametrize(("fill", "settings", "cause"), [
    (lambda d: d.fill(900.0), {}, "largest object within segment_band_mm = 150 behind the nearest depth (900 mm)"),
    (lambda d: d.__setitem__(hand_patch(2500.0), 2500.0), {}, "lie beyond max_depth_mm = 2000 (the nearest at 2500"),
    (lambda d: d.fill(60.0), {}, "depth is 60 mm in the median"),  # a wall at 600 mm written in centimetres
    (lambda d: None, {}, "the frame holds no depth data"),
    (lambda d: d.__setitem__(hand_patch(2500.0), 2500.0), {"segment_band_mm": None}, "beyond max_depth_mm = 2000"),
])
def test_a_frame_without_a_hand_is_logged_once_with_its_likely_cause(fill, settings, cause, caplog):
    depth = np.zeros((2, QVGA.height, QVGA.width), np.float32)
    depth[0][hand_patch(600.0)] = 600.0
    fill(depth[1])
    env = gym.make("HandFit-v0", sequence=DepthSequence(depth, QVGA, name="odd"), backend="raycast", threads=1,
                   **settings)
    try:
        with caplog.at_level("WARNING", logger="hand_fit_env"):
            env.reset(seed=0)
            env.unwrapped.step(env.unwrapped.previous_estimate)
            env.unwrapped.observed_frame(1)  # asked again: not said again
    finally:
        env.close()
    said = [r.getMessage() for r in caplog.records if "no hand seen" in r.getMessage()]
    assert len(said) == 1 and said[0].startswith("frame 1: no hand seen: ") and cause in said[0], said
