"""Segmentation keeps the hand whole when a hole or a shadow cuts it, and says when a frame's hand shrinks.

Frames are the bundled hand drawn by the EGL renderer at 320 x 240 (depth in mm, 0 = background), cut by a
3-pixel hole across the base of the little finger and a 4-pixel shadow across the index fingertip, in front of
nothing or of a far wall, with and without the Kinect-like sensor noise.
"""

import logging

import cv2
import gymnasium as gym
import numpy as np
import pytest

from hand_fit_env import Camera, DepthSequence, HandModel
from hand_fit_env.noise import SensorNoise
from hand_fit_env.observation import Observations
from hand_fit_env.render import EGLDepthRenderer
from hand_fit_env.segmentation import JOIN_STEP_MM, segment_depth_band

QVGA = Camera().scaled(0.5)  # 320 x 240, fx = fy = 287.9
F = (QVGA.fx, QVGA.fy)
FAR_WALL_MM = 1400.0  # valid depth, far behind the band


def poses(model: HandModel) -> dict[str, np.ndarray]:
    """``rest``; ``spread`` (fingers apart, thumb out towards the camera); ``tilted``: spread, thumb in, turned
    30 degrees about the vertical so that the little finger is the hand's nearest part."""
    dof = model.dof_names.index
    rest = model.rest_pose.copy()
    spread = rest.copy()
    for name, degrees in (("index_mcp_abd", 25), ("ring_mcp_abd", -15), ("little_mcp_abd", -30)):
        spread[dof(name)] = degrees
    tilted = spread.copy()
    tilted[dof("global_ry")] = -30
    spread[dof("thumb_tm_abd")] = 60
    return {"rest": rest, "spread": spread, "tilted": tilted}


@pytest.fixture(scope="module")
def scenes(hand) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Each pose's ``(D,)`` vector and its ``(240, 320)`` depth frame in mm (0 = background)."""
    chosen = poses(hand)
    with EGLDepthRenderer(hand, QVGA) as renderer:
        frames = renderer.render(np.stack(list(chosen.values())))
    return {name: (pose, frame) for (name, pose), frame in zip(chosen.items(), frames, strict=True)}


def cut_across(model: HandModel, frame: np.ndarray, pose: np.ndarray, joints: tuple[str, str], at: float,
               width_px: int, half_length_mm: float = 12.0) -> np.ndarray:
    """``frame`` with a strip ``width_px`` wide set to 0 (no data) across the bone between two keypoints, at the
    fraction ``at`` of the way from the first: the strip reaches ``half_length_mm`` either side of the bone."""
    names = model.keypoint_names
    points = model.keypoints(pose)[0][[names.index(joints[0]), names.index(joints[1])]]
    centre_3d = points[0] + at * (points[1] - points[0])
    (u0, u1), centre = QVGA.project(points), QVGA.project(centre_3d)
    along = (u1 - u0) / np.linalg.norm(u1 - u0)
    across = np.array([-along[1], along[0]]) * half_length_mm * QVGA.fx / centre_3d[2]
    strip = np.zeros(frame.shape, np.uint8)
    ends = [tuple(int(c) for c in np.round(centre + sign * across)) for sign in (-1, 1)]
    cv2.line(strip, ends[0], ends[1], 1, thickness=width_px)
    return np.where(strip > 0, 0.0, frame).astype(np.float32)


def cut(model: HandModel, frame: np.ndarray, pose: np.ndarray, how: str) -> np.ndarray:
    """``hole``: 3 px across the little finger's base; ``shadow``: 4 px across the index fingertip (leaving
    a tip of about 10 px); ``both``; ``three``: both and a second hole across the little finger's middle
    segment, so the little finger comes in two pieces."""
    if how in ("hole", "both", "three"):
        frame = cut_across(model, frame, pose, ("little_mcp", "little_pip"), 0.3, 3)
    if how in ("shadow", "both", "three"):
        frame = cut_across(model, frame, pose, ("index_dip", "index_tip"), 0.5, 4)
    if how == "three":
        frame = cut_across(model, frame, pose, ("little_pip", "little_dip"), 0.5, 3)
    return frame


def pieces(hand_mm: np.ndarray) -> list[int]:
    """The 8-connected pieces' pixel counts, largest first."""
    count, labels = cv2.connectedComponents((hand_mm > 0).astype(np.uint8), connectivity=8)
    return sorted(np.bincount(labels.ravel())[1:].tolist(), reverse=True)


CUTS = [("spread", "hole"), ("tilted", "hole"), ("rest", "shadow"), ("spread", "shadow"), ("tilted", "shadow"),
        ("spread", "both"), ("tilted", "both"), ("spread", "three"), ("tilted", "three")]


@pytest.mark.parametrize("noisy", [False, True])
@pytest.mark.parametrize("wall", [False, True])
@pytest.mark.parametrize(("pose", "how"), CUTS)
def test_a_hole_or_a_shadow_across_a_finger_keeps_the_hand_whole(hand, scenes, pose, how, wall, noisy):
    vector, frame = scenes[pose]
    hand_mm = cut(hand, frame, vector, how)
    assert len(pieces(hand_mm)) >= (4 if how == "three" else 2)  # the cut does split the hand
    if noisy:
        hand_mm = SensorNoise().apply(hand_mm, QVGA, np.random.default_rng(7))
    depth = np.where((frame == 0) & wall, FAR_WALL_MM, hand_mm).astype(np.float32)  # holes stay holes
    for focal in (F, None):
        kept = segment_depth_band(depth, focal_px=focal) > 0
        assert not (kept & (hand_mm == 0)).any()  # neither wall nor hole
        assert kept.sum() >= 0.95 * np.count_nonzero(hand_mm), (pose, how, focal)
        if not noisy:  # every piece, the fingertip of about 10 px beyond the shadow too
            np.testing.assert_array_equal(kept, hand_mm > 0)


def test_whichever_piece_is_nearest_the_whole_hand_is_kept(hand, scenes):
    """The tilted hand with a hole across the little finger's base: the cut-off finger (about 6 % of the hand)
    is the nearest piece, and the one the nearest-blob rule alone keeps; joining brings the rest back."""
    vector, frame = scenes["tilted"]
    hand_mm = cut(hand, frame, vector, "hole")
    count, labels = cv2.connectedComponents((hand_mm > 0).astype(np.uint8), connectivity=8)
    finger, rest = sorted(range(1, count), key=lambda k: np.count_nonzero(labels == k))
    assert np.count_nonzero(labels == finger) < 0.1 * np.count_nonzero(hand_mm)
    assert np.percentile(hand_mm[labels == finger], 5) < np.percentile(hand_mm[labels == rest], 5)
    np.testing.assert_array_equal(segment_depth_band(hand_mm, focal_px=F), hand_mm)
    np.testing.assert_array_equal(segment_depth_band(np.where(labels == finger, hand_mm, 0), focal_px=F) > 0,
                                  labels == finger)  # the finger alone is still taken for a hand


@pytest.mark.parametrize("wall_mm", [250.0, 900.0, 1800.0])
def test_a_wall_only_frame_has_no_hand_even_cut_in_pieces(wall_mm):
    wall = np.full(QVGA.shape, wall_mm, np.float32)
    wall[::7, ::11] = 0.0
    wall += np.linspace(0, 30, QVGA.width, dtype=np.float32) * (wall > 0)
    assert not segment_depth_band(wall, focal_px=F).any()
    assert not segment_depth_band(wall).any()
    if wall_mm > 250:  # a quarter of a 250 mm wall is hand-sized and on a quarter of the border: a hand
        wall[:, 159:162] = wall[119:122, :] = 0.0  # 3-pixel holes cut it into quarters
        assert len(pieces(wall)) == 4
        assert not segment_depth_band(wall, focal_px=F).any()


@pytest.mark.parametrize("wall_mm", [640.0, 700.0])
def test_a_wall_next_to_the_hand_within_the_band_is_not_joined(hand, scenes, wall_mm):
    """A wall filling the image left of the hand at 600 mm, 4 px from the little finger, within the band: at
    640 mm (a depth step the join allows) it is too large to be part of the hand; at 700 mm it is also too far
    behind. Without ``focal_px`` the Kinect's field of view stands in for the size test of what joins."""
    vector, frame = scenes["rest"]
    hand_mm = cut(hand, frame, vector, "both")
    left = int(np.flatnonzero((hand_mm > 0).any(axis=0))[0])
    depth = hand_mm.copy()
    depth[:, :left - 4] = wall_mm
    assert wall_mm < np.sort(hand_mm[hand_mm > 0])[19] + 150  # in the band behind the 20th nearest pixel
    assert (wall_mm - 600 <= JOIN_STEP_MM) == (wall_mm == 640)
    for focal in (F, None):
        kept = segment_depth_band(depth, focal_px=focal) > 0
        assert not kept[:, :left - 4].any()
        assert kept.sum() >= 0.95 * np.count_nonzero(hand_mm)


def test_an_object_behind_the_hand_is_not_joined(hand, scenes):
    """A hand-sized box 100 mm behind the hand, 3 px from its little finger: in the band, but a depth step
    over :data:`JOIN_STEP_MM`."""
    vector, frame = scenes["rest"]
    depth = frame.copy()
    left = int(np.flatnonzero((frame > 0).any(axis=0))[0])
    box = np.zeros(QVGA.shape, bool)
    box[60:140, left - 43:left - 3] = True
    assert not (box & (frame > 0)).any()
    depth[box] = 700.0
    assert 700 < np.sort(frame[frame > 0])[19] + 150 and 700 - 600 > JOIN_STEP_MM
    for focal in (F, None):
        np.testing.assert_array_equal(segment_depth_band(depth, focal_px=focal), frame)


def shrinking_sequence(hand, scenes) -> DepthSequence:
    """Five frames of the spread hand in front of a far wall, whole mm: frame 2 has only the fingers (the
    palm is lost below its knuckles: no data), frame 4 holds the wall alone (no hand)."""
    vector, frame = scenes["spread"]
    whole = np.where(frame > 0, np.round(frame), FAR_WALL_MM)
    shrunk = whole.copy()
    palm_top = int(np.round(QVGA.project(hand.keypoints(vector)[0][hand.keypoint_names.index("middle_mcp")])[1]))
    shrunk[palm_top + 5:] = np.where(frame[palm_top + 5:] > 0, 0.0, FAR_WALL_MM)
    frames = np.stack([whole, whole, shrunk, whole, np.full(QVGA.shape, 900.0)]).astype(np.float32)
    return DepthSequence(frames, QVGA, name="shrinking")


def warnings_of(caplog) -> list[str]:
    """The shrunk-hand warnings (a frame with no hand at all is reported apart, as "no hand seen")."""
    return [r.getMessage() for r in caplog.records if r.name == "hand_fit_env.observation"
            and r.levelno == logging.WARNING and "no hand seen" not in r.getMessage()]


def test_a_frame_whose_hand_shrinks_below_half_is_named_once(hand, scenes, caplog):
    sequence = shrinking_sequence(hand, scenes)
    caplog.set_level(logging.WARNING, logger="hand_fit_env.observation")
    observations = Observations(sequence, QVGA, 150.0, 2000.0)
    areas = [np.count_nonzero(observations.frame(t, None, None)) for t in range(5)]
    assert 0 < areas[2] < areas[1] / 2 and areas[3] == areas[0] and areas[4] == 0
    [message] = warnings_of(caplog)
    assert message.startswith("frame 2: the segmented hand covers ") and "of frame 1's area" in message
    assert f"({areas[2]} of {areas[1]} px" in message and "a hole or shadow may have cut it" in message
    assert observations.shrunk_frames == (2,)  # frame 4 has no hand: reported as such, not here
    no_hand = [r.getMessage()[:22] for r in caplog.records if "no hand seen" in r.getMessage()]
    assert no_hand == ["frame 4: no hand seen:"]
    observations.frame(2, None, None)
    assert len(warnings_of(caplog)) == 1  # asked again: not named again

    caplog.clear()
    out_of_order = Observations(sequence, QVGA, 150.0, 2000.0)
    for t in (3, 2, 0, 2):
        out_of_order.frame(t, None, None)
    assert len(warnings_of(caplog)) == 1 and out_of_order.shrunk_frames == (2,)


def test_whole_frames_and_unsegmented_ones_give_no_warning(hand, scenes, caplog):
    caplog.set_level(logging.WARNING, logger="hand_fit_env.observation")
    sequence = shrinking_sequence(hand, scenes)
    cut_hands = DepthSequence(np.stack([cut(hand, scenes["spread"][1], scenes["spread"][0], how)
                                        for how in ("hole", "shadow", "both", "three")]), QVGA, name="cut")
    observations = Observations(cut_hands, QVGA, 150.0, 2000.0)
    for t in range(4):
        observations.frame(t, None, None)
    unsegmented = Observations(sequence, QVGA, None, 2000.0)
    for t in range(5):
        unsegmented.frame(t, None, None)
    assert warnings_of(caplog) == [] and observations.shrunk_frames == unsegmented.shrunk_frames == ()


def test_the_env_names_the_shrunk_frame(hand, scenes, caplog):
    caplog.set_level(logging.WARNING, logger="hand_fit_env")
    env = gym.make("HandFit-v0", sequence=shrinking_sequence(hand, scenes), tessellation=(12, 6))
    try:
        env.reset(seed=0)
        env.unwrapped.observed_frame(2)
    finally:
        env.close()
    [message] = warnings_of(caplog)
    assert message.startswith("frame 2: ")
