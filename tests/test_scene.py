"""The scene around the hand: scene sequences (a forearm, a body behind, a table), the forearm cut, and the plane
removal before the depth band. Small images (160 x 120 unless said), the ray caster on one thread."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from helpers import SMALL

import hand_fit_env
import optimizers
from hand_fit_env import HandModel
from hand_fit_env import planes as planes_module
from hand_fit_env.evaluation import frame_evaluator
from hand_fit_env.forearm import MAX_CUT_FRACTION, beyond_plane, cut_at_hand_length, cut_forearm, wrist_plane
from hand_fit_env.planes import find_plane, remove_planes
from hand_fit_env.scene import Scene
from hand_fit_env.sequences import SCENE_SUITE, is_suite_name, make_sequence
from hand_fit_env.settings import EnvSettings
from hand_fit_env.tracking import _loss_test

FAST = {"backend": "raycast", "threads": 1, "camera": SMALL}


@pytest.fixture(scope="module")
def model():
    return HandModel()


def env_of(name: str, **settings):
    return gym.make("HandFit-v0", sequence=name, **(FAST | settings))


def hand_alone_mask(env, t: int) -> np.ndarray:
    """Frame ``t``'s pixels of the drawing hand without its scene (bool ``(H, W)``)."""
    base = env.unwrapped
    alone = base.config.draw_model.with_shape(base.config.draw_model.shape)
    drawer = frame_evaluator(alone, base.camera, base.settings)
    try:
        return drawer.draw_observation(base.sequence.ground_truth[t]) > 0
    finally:
        drawer.close()


# ------------------------------------------------------------------------------------------------ names
def test_scene_names_are_one_grammar(model):
    for name in ("paper-synthetic+arm", "wrist-turn+arm+body", "fast-motion+arm+body150-noisy",
                 "crossing-fingers@shape2+arm+body-noisy", "paper-synthetic+table", "wrist-turn+body500"):
        assert is_suite_name(name), name
    for name in ("paper-synthetic+body+arm", "paper-synthetic+arm+table", "paper-synthetic+leg",
                 "paper-synthetic-noisy+arm", "paper-synthetic+arm@shape1"):
        assert not is_suite_name(name), name
    assert len(SCENE_SUITE) == 24 and len(set(SCENE_SUITE)) == 24 and all(is_suite_name(n) for n in SCENE_SUITE)
    with pytest.raises(ValueError, match=r"\+body<mm>.*150..500"):
        make_sequence("paper-synthetic+body100", model)
    sequence = make_sequence("wrist-turn@shape1+arm+body200-noisy", model)
    assert sequence.name == "wrist-turn@shape1+arm+body200-noisy" and sequence.noise is not None
    first_depth = sequence.ground_truth[0, model.index("global_tz")]
    assert sequence.scene == Scene(forearm=True, body_depth_mm=first_depth + 200.0)


def test_the_table_touches_the_lowest_keypoint(model):
    sequence = make_sequence("paper-synthetic+table", model)
    lowest = model.keypoints(sequence.ground_truth)[..., 1].max()
    assert sequence.scene.table_height_mm == pytest.approx(lowest + 6.0) and not sequence.scene.forearm


def test_a_scene_is_checked():
    with pytest.raises(ValueError, match="wrist_radius_mm must be a finite number > 0"):
        Scene(forearm=True, wrist_radius_mm=0.0)
    with pytest.raises(TypeError, match="scene must be"):
        HandModel(scene="arm")
    assert Scene().is_empty and HandModel().with_shape(None, Scene()) is not None


# ------------------------------------------------------------------------------------------------ drawing
def test_the_forearm_leaves_the_image_and_the_tracker_stays_the_hand_alone():
    with env_of("paper-synthetic+arm", segment_band_mm=None, forearm_cut_mm=None) as env:
        obs, _ = env.reset(seed=0)
        base = env.unwrapped
        assert base.model.scene is None and base.config.draw_model.scene.forearm
        hand = hand_alone_mask(env, 0)
        depth = obs["depth"]
        assert np.all(depth[hand] > 0) and np.count_nonzero(depth > 0) > 1.5 * np.count_nonzero(hand)
        assert np.count_nonzero(depth[-1] > 0) >= 5  # the arm reaches the lower edge


def test_egl_draws_the_scene_as_the_ray_caster_does(model):
    """EGL is the reference: the ray caster's frame of a forearm, a body and a table agrees with it."""
    scene = Scene(forearm=True, body_depth_mm=900.0, table_height_mm=80.0)
    drawing = model.with_shape(None, scene)
    frames = []
    for backend in ("egl", "raycast"):
        settings = EnvSettings(backend=backend, threads=1 if backend == "raycast" else None)
        evaluator = frame_evaluator(drawing, SMALL, settings)
        try:
            frames.append(evaluator.draw_observation(model.rest_pose))
        finally:
            evaluator.close()
    egl, ray = frames
    assert np.mean((egl > 0) == (ray > 0)) > 0.995
    both = (egl > 0) & (ray > 0)
    assert np.median(np.abs(egl[both] - ray[both])) < 0.5 and np.any(np.isclose(egl, 900.0, atol=1.0))


# ------------------------------------------------------------------------------------------------ the cut
def test_the_forearm_cut_keeps_the_hand_and_drops_the_arm():
    with env_of("paper-synthetic+arm") as env:
        obs, _ = env.reset(seed=0)
        assert env.unwrapped.config.forearm_cut_mm == 15.0 and env.unwrapped.segment_band_mm == 150.0
        hand = hand_alone_mask(env, 0)
        kept = obs["depth"] > 0
        assert np.mean(kept[hand]) > 0.99  # the hand is kept
        assert np.count_nonzero(kept & ~hand) < 0.05 * np.count_nonzero(hand)  # the arm is gone but its stub
        uncut = env.unwrapped.observed_frame(0) > 0
        assert np.count_nonzero(uncut & ~hand) > 0.5 * np.count_nonzero(hand)
        _, _, _, _, info = env.step(env.unwrapped.sequence.ground_truth[0])
        assert info["next_observed_pixels"] < np.count_nonzero(env.unwrapped.observed_frame(1))


def test_the_strip_before_the_cut_is_scored_one_sided():
    """Beyond the wrist plane moved 5 mm, up to the cut (15 mm), the observed pixels count only where a
    hypothesis draws on them: the forearm's pixels there, which the hand's model does not draw, are not
    charged as missed, and the frame the environment shows is the same."""
    with env_of("paper-synthetic+arm") as env, env_of("paper-synthetic+arm", forearm_one_sided_mm=None) as off:
        base = env.unwrapped
        assert base.config.forearm_one_sided_mm == 5.0 and off.unwrapped.config.forearm_one_sided_mm is None
        obs, _ = env.reset(seed=0)
        off.reset(seed=0)
        truth = base.sequence.ground_truth
        strip = base.one_sided_pixels(obs["depth"], truth[0])
        hand = obs["depth"] > 0
        assert strip is not None and np.all(hand[strip]) and 0 < strip.sum() < 0.2 * hand.sum()
        assert np.array_equal(obs["depth"], off.reset(seed=0)[0]["depth"])  # the observation is the same frame
        shorter = truth[0].copy()
        shorter[base.model.index("global_ty")] -= 8.0  # the hand moved 8 mm towards the fingers
        on_e, off_e = env.unwrapped.evaluate(np.stack([truth[0], shorter])), off.unwrapped.evaluate(
            np.stack([truth[0], shorter]))
        # the truth leaves the strip's forearm pixels uncovered: missed without one-sided scoring (E 1.30 at
        # 160 x 120), not with it (0.22: the forearm's pixels within 5 mm of the wrist are left)
        assert on_e[0] < 0.25 * off_e[0]
        assert on_e[1] < off_e[1]
    with env_of("paper-synthetic") as alone:
        alone.reset(seed=0)
        assert alone.unwrapped.config.forearm_one_sided_mm is None
    with pytest.raises(ValueError, match="forearm_one_sided_mm must be 'auto', None or a number"):
        env_of("paper-synthetic+arm", forearm_one_sided_mm="strip")


def test_the_hand_alone_is_neither_cut_nor_segmented():
    with env_of("paper-synthetic") as env:
        assert env.unwrapped.config.forearm_cut_mm is None and env.unwrapped.segment_band_mm is None
    with pytest.raises(ValueError, match="forearm_cut_mm must be 'auto', None or a number"):
        env_of("paper-synthetic", forearm_cut_mm="wrist")


# --------------------------------------------------------------------------------- the forearm in the model
def test_the_tracked_model_can_carry_the_forearm():
    """``model_forearm``: the tracker's model draws the drawn forearm, so the truth explains the uncut frame
    (its E is far below the hand alone's on the same frame), the auto cut is off, and the frames are the same."""
    with env_of("paper-synthetic+arm", model_forearm=True) as env, \
            env_of("paper-synthetic+arm", forearm_cut_mm=None) as alone:
        base = env.unwrapped
        assert base.model.scene == Scene(forearm=True) and base.config.forearm_cut_mm is None
        assert base.config.forearm_one_sided_mm is None and base.config.draw_model.scene == Scene(forearm=True)
        obs, _ = env.reset(seed=0)
        assert np.array_equal(obs["depth"], alone.reset(seed=0)[0]["depth"])  # the uncut frame
        truth = base.sequence.ground_truth[0][None]
        assert env.unwrapped.evaluate(truth)[0] < 0.2 * alone.unwrapped.evaluate(truth)[0]
    with env_of("paper-synthetic+arm", model_forearm=True, forearm_cut_mm=15.0) as cut:
        assert cut.unwrapped.config.forearm_cut_mm == 15.0  # a cut asked for is made


def test_a_hand_alone_stays_alone_with_the_model_s_forearm():
    """The option changes the tracker's model, not the frames: a hand-alone sequence is drawn without a forearm,
    its keypoints are the hand's, and worker processes score with the forearm as the environment does."""
    with env_of("paper-synthetic", model_forearm=True) as env, env_of("paper-synthetic") as alone, \
            env_of("paper-synthetic", model_forearm=True, eval_workers=2) as workers:
        obs, _ = env.reset(seed=0)
        assert env.unwrapped.config.draw_model.scene is None
        assert np.array_equal(obs["depth"], alone.reset(seed=0)[0]["depth"])
        workers.reset(seed=0)
        truth = env.unwrapped.sequence.ground_truth[0]
        poses = np.stack([truth, truth + np.r_[10.0, np.zeros(25)]])
        with_arm, without, parallel = (e.unwrapped.evaluate(poses) for e in (env, alone, workers))
        assert np.all(with_arm > without)  # the model's forearm is drawn where the frame has none
        np.testing.assert_allclose(parallel, with_arm, rtol=1e-6)
        _, _, _, _, info = env.step(truth)
        assert info["keypoint_errors_mm"].max() < 1e-6
    with pytest.raises(TypeError, match="model_forearm must be True or False"):
        EnvSettings(model_forearm="yes")
    settings = EnvSettings(sequence="paper-synthetic+arm", model_forearm=True)
    assert EnvSettings.from_json(settings.to_json()) == settings and settings.identity()["model_forearm"] is True
    assert "model_forearm" not in EnvSettings(sequence="paper-synthetic+arm").identity()


def test_the_model_s_forearm_keeps_re_initialisation_and_draws_no_recording(tmp_path):
    """With the forearm in the model the auto cut is off but re-initialisation stays on (the frames may show more
    than a hand alone), and a recording, which nothing draws, gets no second renderer."""
    with env_of("paper-synthetic+arm", model_forearm=True) as env, env_of("paper-synthetic") as alone:
        assert env.unwrapped.config.forearm_cut_mm is None and _loss_test("auto", env) is not None
        assert _loss_test("auto", alone) is None
        np.save(tmp_path / "frames.npy", np.stack([alone.reset(seed=0)[0]["depth"]] * 2))
    with env_of(str(tmp_path / "frames.npy"), model_forearm=True, camera=None) as recorded:
        recorded.reset(seed=0)
        recorded.step(recorded.unwrapped.previous_estimate)
        assert recorded.unwrapped.config.draw_model is not recorded.unwrapped.model
        assert recorded.unwrapped._drawer is None


def test_the_cut_plane_is_the_wrist_s(model):
    keypoints = model.keypoints(model.rest_pose)[0]
    point, normal = wrist_plane(keypoints, model.keypoint_names)
    assert np.allclose(point, [0.0, 47.0, 600.0]) and np.allclose(normal, [0.0, 1.0, 0.0])
    depth = np.full(SMALL.shape, 600.0, np.float32)
    rows = np.arange(SMALL.height)
    beyond = beyond_plane(depth, SMALL, point, normal, 15.0)
    y = (rows - SMALL.cy) / SMALL.fy * 600.0  # each row's y on the plane z = 600
    assert np.array_equal(beyond[:, 0], y > 62.0) and np.array_equal(beyond.all(axis=1), beyond.any(axis=1))


def test_the_default_cut_keeps_every_pixel_of_the_estimates_own_hand():
    """At the pose the frame shows, nothing the hand covers lies beyond the cut (drawn without the forearm)."""
    with env_of("wrist-turn", segment_band_mm=None, forearm_cut_mm="auto") as alone, \
            env_of("wrist-turn+arm", segment_band_mm=None) as scene:
        for t in (0, 20, 40):
            hand = alone.unwrapped.observed_frame(t)  # the same hand, drawn without its forearm
            cut = scene.unwrapped.cut_forearm(hand, scene.unwrapped.sequence.ground_truth[t], t)
            assert np.count_nonzero(hand) > 300 and np.count_nonzero(cut) == np.count_nonzero(hand), t


def test_a_cut_that_would_take_most_of_the_hand_is_not_made(model, caplog):
    keypoints = model.keypoints(model.rest_pose)[0]
    depth = np.zeros(SMALL.shape, np.float32)
    depth[SMALL.height // 2 + 30:, :] = 600.0  # everything is beyond the wrist
    with caplog.at_level("WARNING", logger="hand_fit_env.forearm"):
        cut, removed = cut_forearm(depth, SMALL, keypoints, model.keypoint_names, 15.0, frame=7)
    assert removed == 0 and cut is depth and "frame 7" in caplog.text
    assert MAX_CUT_FRACTION == 0.75


def test_a_first_frame_without_a_pose_is_cut_one_hand_from_its_far_end():
    with env_of("paper-synthetic+arm", segment_band_mm=None, forearm_cut_mm=None) as env:
        obs, _ = env.reset(seed=0)
        hand = hand_alone_mask(env, 0)
    depth = obs["depth"]
    cut, removed = cut_at_hand_length(depth, SMALL, 185.0, 15.0)
    assert removed > 0 and np.mean(cut[hand] > 0) > 0.99
    assert np.count_nonzero((cut > 0) & ~hand) < 0.25 * np.count_nonzero(hand)
    alone = np.where(hand, depth, 0.0)  # no forearm leaves the image: nothing to cut
    assert cut_at_hand_length(alone, SMALL, 185.0, 15.0)[1] == 0


# ------------------------------------------------------------------------------------------------ planes
def test_a_table_the_hand_touches_is_removed_and_the_hand_kept():
    with env_of("paper-synthetic+table", segment_band_mm=None, forearm_cut_mm=None) as env:
        obs, _ = env.reset(seed=0)
        raw, hand = obs["depth"], hand_alone_mask(env, 0)
    without, planes = remove_planes(raw, SMALL)
    assert len(planes) == 1 and abs(planes[0].normal[1]) > 0.999  # the table's plane is horizontal
    assert np.mean(without[hand] > 0) > 0.9 and np.count_nonzero((without > 0) & ~hand) < 0.02 * hand.sum()
    with env_of("paper-synthetic+table") as env:  # the environment's own segmentation
        obs, _ = env.reset(seed=0)
        observed = obs["depth"] > 0
    assert np.mean(observed[hand]) > 0.9 and np.count_nonzero(observed & ~hand) <= 0.05 * observed.sum()


def _plane_one_at_a_time(depth: np.ndarray, camera) -> tuple[np.ndarray, float, float] | None:
    """The RANSAC search of ``hand_fit_env.planes`` written plainly, one plane scored at a time (the reference
    the batched search must match): ``(normal, offset, area)`` or ``None``."""
    depth = depth.astype(np.float64)
    valid = np.flatnonzero(depth > 0)
    points = planes_module.back_project(depth, camera).reshape(-1, 3)
    chosen = valid[np.linspace(0, valid.size - 1, min(planes_module.SAMPLE_POINTS, valid.size)).astype(np.int64)]
    sample, tolerance = points[chosen], planes_module._tolerance(depth.reshape(-1)[chosen])
    rng = np.random.default_rng(planes_module.SEED)
    best, best_count = None, 0
    for _ in range(planes_module.ITERATIONS):
        a, b, c = sample[rng.choice(sample.shape[0], 3, replace=False)]
        normal = np.cross(b - a, c - a)
        if np.linalg.norm(normal) < 1e-9:
            continue
        normal = normal / np.linalg.norm(normal)
        offset = float(normal @ a)
        normal, offset = (-normal, -offset) if offset > 0 else (normal, offset)
        count = np.count_nonzero(np.abs(sample @ normal - offset) <= tolerance)
        if count > best_count:
            best, best_count = (normal, offset), count
    if best is None:
        return None
    inliers = np.abs(sample @ best[0] - best[1]) <= tolerance
    normal, offset = planes_module._refit(sample[inliers])
    on_plane = np.abs(points[valid] @ normal - offset) <= planes_module._tolerance(depth.reshape(-1)[valid])
    z = depth.reshape(-1)[valid][on_plane] / 1000.0
    area = float(np.sum(z * z) / (camera.fx * camera.fy))
    return (normal, offset, area) if area > planes_module.MIN_PLANE_AREA_M2 else None


def test_the_planes_are_scored_together_as_one_at_a_time():
    """The RANSAC search scores all its planes in one batch and back-projects only the valid pixels: it keeps the
    plane a search scoring one plane at a time keeps (the first of the most inliers), refitted alike; and the
    removal does the same for a frame stored in either memory order."""
    for name in ("crossing-fingers+table-noisy", "wrist-turn+arm+body-noisy", "fast-motion+arm-noisy"):
        with env_of(name, segment_band_mm=None, forearm_cut_mm=None) as env:
            depth = env.reset(seed=0)[0]["depth"]
        plane, reference = find_plane(depth, SMALL), _plane_one_at_a_time(depth, SMALL)
        assert (plane is None) == (reference is None), name
        if plane is not None:
            np.testing.assert_allclose(plane.normal, reference[0], rtol=0, atol=1e-12)
            assert plane.offset == pytest.approx(reference[1], abs=1e-9)
            assert plane.area_m2 == pytest.approx(reference[2], rel=1e-12)
        removed, found = remove_planes(depth, SMALL)
        removed_f, found_f = remove_planes(np.asfortranarray(depth), SMALL)
        assert np.array_equal(removed, removed_f) and len(found) == len(found_f), name
    assert name == "fast-motion+arm-noisy" and plane is None  # the last frame has no plane: both say so
    line = np.array([[[0.0, 0.0, 500.0], [10.0, 0.0, 500.0], [20.0, 0.0, 500.0]]])
    assert not planes_module._planes_through(line)[2][0]  # three points in line span no plane


def test_a_hand_alone_has_no_plane():
    with env_of("crossing-fingers", segment_band_mm=None) as env:
        obs, _ = env.reset(seed=0)
    assert find_plane(obs["depth"], SMALL) is None
    assert np.array_equal(remove_planes(obs["depth"], SMALL)[0], obs["depth"])


@pytest.mark.slow
def test_a_body_behind_and_the_forearm_do_not_move_the_track():
    """psopf on 6 frames of +arm+body at 160 x 120: the fingertips within 1.25x of the same frames without."""
    errors = {}
    for name in ("paper-synthetic", "paper-synthetic+arm+body"):
        with env_of(name) as env:
            result = hand_fit_env.track(env, optimizers.make("psopf"), 300, seed=3, max_frames=6)
        errors[name] = result.summary()["tip_error_mm_mean"]
    assert errors["paper-synthetic+arm+body"] <= 1.25 * errors["paper-synthetic"] + 0.5, errors


# ------------------------------------------------------------------------------------------ lost tracks
def test_event_names_follow_the_scene_parts(model):
    from hand_fit_env.sequences import EVENT_SUITE

    for name in ("paper-synthetic+jump", "wrist-turn+arm+leave-noisy", "fast-motion@shape1+arm+body+jump"):
        assert is_suite_name(name), name
    for name in ("paper-synthetic+jump+arm", "paper-synthetic+table+jump", "paper-synthetic+jump+leave"):
        assert not is_suite_name(name), name
    assert len(EVENT_SUITE) == 16 and all(is_suite_name(n) for n in EVENT_SUITE)
    plain = make_sequence("fast-motion+arm", model).ground_truth
    jump = make_sequence("fast-motion+arm+jump", model)
    middle = len(plain) // 2
    assert jump.jumps == (middle,) and jump.absent == ()
    assert np.array_equal(jump.ground_truth[:middle], plain[:middle])
    moved = jump.ground_truth[middle:] - plain[middle:]
    assert np.allclose(np.abs(moved[:, model.index("global_tx")]), 100.0)
    assert np.allclose(moved[:, model.index("global_rz")], 60.0)
    leave = make_sequence("fast-motion+arm+leave", model)
    start = len(plain) // 3
    assert leave.jumps == (start, start + 8) and leave.absent == tuple(range(start, start + 8))
    assert np.array_equal(leave.ground_truth[start + 8:], plain[start + 8:])


def test_frames_out_of_view_hold_no_hand():
    with env_of("fast-motion+arm+leave") as env:
        env.reset(seed=0)
        base = env.unwrapped
        start = base.sequence.absent[0]
        assert np.count_nonzero(base.observed_frame(start)) == 0
        assert np.count_nonzero(base.observed_frame(start - 1)) > 100


@pytest.mark.slow
def test_a_jump_is_found_again_and_the_frames_say_so(tmp_path):
    """psopf-map at 160 x 120 over the frames around ``+jump``: the jump frame (25) is lost at its first batch
    and re-initialised, and the frames after it are nearer the truth than without re-initialisation (how near,
    at 320 x 240 and full budget: scripts/relocation.py)."""
    errors = {}
    for reinitialise in (True, False):
        with env_of("fast-motion+arm+jump") as env:
            result = hand_fit_env.track(env, optimizers.make("psopf-map"), 600, seed=3, max_frames=31,
                                        reinitialise=reinitialise)
        tips = [i for i, n in enumerate(result.keypoint_names) if n.endswith("_tip")]
        errors[reinitialise] = result.keypoint_errors_mm[:, tips].mean(axis=1)
        if reinitialise:
            assert result.relocated_frames.tolist()[:1] == [25] and np.all(result.evaluations <= 600 * 8)
            assert np.all(result.evaluations[1:] <= 600)
            again = hand_fit_env.TrackResult.load(result.save(tmp_path / "run.npz"))
            assert np.array_equal(again.relocated_frames, result.relocated_frames)
        else:
            assert result.relocated_frames is None
    # no false alarm before the jump (both runs the same there), a track held near the hand, lost without
    assert np.array_equal(errors[True][:25], errors[False][:25]) and errors[True][:25].mean() < 10.0, errors
    assert errors[False][25:31].min() > 30.0, errors
    assert errors[True][26:31].mean() < 0.5 * errors[False][26:31].mean(), errors


@pytest.mark.slow
def test_a_run_folder_names_the_re_initialised_frames(tmp_path):
    from hand_fit_env.cli import main

    out = tmp_path / "run"
    assert main(["track", "--sequence", "fast-motion+arm+jump", "--method", "psopf-map", "--evaluations-per-frame",
                 "300", "--frames", "28", "--scale", "0.25", "--backend", "raycast", "--threads", "1", "--no-video",
                 "--quiet", "--strip-frames", "25", "--out", str(out)]) == 0
    rows = (out / "errors.csv").read_text().splitlines()
    column = rows[0].split(",").index("relocated")
    flags = [row.split(",")[column] for row in rows[1:]]
    assert flags[25] == "1" and flags.count("1") >= 1 and set(flags) <= {"0", "1"}
    assert hand_fit_env.TrackResult.load(out / "estimates.npz").relocated_frames.tolist()[0] == 25
    off = tmp_path / "off"
    assert main(["track", "--sequence", "fast-motion+arm", "--method", "pso", "--evaluations-per-frame", "60",
                 "--frames", "2", "--scale", "0.25", "--backend", "raycast", "--threads", "1", "--no-video",
                 "--quiet", "--reinitialise", "off", "--out", str(off)]) == 0
    assert {row.split(",")[-1] for row in (off / "errors.csv").read_text().splitlines()[1:]} == {""}
