import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import hand_fit_env  # noqa: F401
from hand_fit_env import Camera, DepthSequence, HandFitEnv, SyntheticSequence
from hand_fit_env.sequences import paper_key_poses

SMALL = Camera().scaled(0.25)


@pytest.fixture
def env():
    e = gym.make("HandFit-v0", camera=SMALL, render_mode="rgb_array")
    yield e
    e.close()


def short_sequence(hand, frames=4):
    return SyntheticSequence.from_key_poses(paper_key_poses(hand)[:2], frames, name="short")


def test_registered_under_both_ids():
    for env_id in ("HandFit-v0", "hand_fit_env:HandFit-v0"):
        e = gym.make(env_id, camera=SMALL)
        assert isinstance(e.unwrapped, HandFitEnv)
        e.close()


def test_check_env_passes():
    e = gym.make("HandFit-v0", camera=SMALL, render_mode="rgb_array")
    try:
        check_env(e.unwrapped, skip_render_check=False)
    finally:
        e.close()


def test_spaces(env):
    hand = env.unwrapped
    assert env.action_space.shape == (26,) and env.action_space.dtype == np.float64
    np.testing.assert_array_equal(env.action_space.low, hand.model.lower)
    depth_space = env.observation_space["depth"]
    assert depth_space.shape == (120, 160) and depth_space.dtype == np.float32
    assert env.metadata["render_fps"] == 30


def test_reset_gives_frame_zero_and_ground_truth_initial_pose(env):
    obs, info = env.reset(seed=3)
    hand = env.unwrapped
    np.testing.assert_array_equal(info["initial_pose"], hand.sequence.ground_truth[0])
    np.testing.assert_array_equal(obs["previous_estimate"], hand.sequence.ground_truth[0])
    assert obs["depth"].dtype == np.float32 and (obs["depth"] > 0).sum() > 100
    assert info["evaluations"] == {"frame": 0, "total": 0}


def test_exactness_ground_truth_scores_zero_and_a_bent_finger_scores_worse(env):
    env.reset(seed=0)
    hand = env.unwrapped
    for _ in range(20):  # move into the sequence, committing the truth
        env.step(hand.sequence.ground_truth[hand.frame_index])
    truth = hand.sequence.ground_truth[hand.frame_index]
    terms = hand.evaluate_terms(truth[None])
    assert terms.Ed[0] == 0.0 and terms.Es[0] == 0.0
    wrong = truth.copy()
    wrong[hand.model.index("index_mcp_flex")] += 10.0
    e_true, e_wrong = hand.evaluate(np.stack([truth, wrong]))
    assert e_wrong > e_true + 0.2
    # reward == -evaluate([pose])[0] for the current frame
    expected = -hand.evaluate(wrong[None])[0]
    _, reward, _, _, info = env.step(wrong)
    assert reward == expected
    assert info["matching_error"] == -reward
    assert info["joint_angle_error_deg"] == pytest.approx(10.0 / 20)
    assert set(info) >= {"Ed", "Es", "Em", "frame", "evaluations"}


def test_evaluations_are_counted_per_frame_and_in_total(env):
    env.reset(seed=0)
    hand = env.unwrapped
    pose = hand.sequence.ground_truth[0]
    hand.evaluate(np.repeat(pose[None], 5, axis=0))
    hand.likelihood(np.repeat(pose[None], 3, axis=0))
    _, _, _, _, info = env.step(pose)
    assert info["evaluations"] == {"frame": 8, "total": 8}
    hand.evaluate(pose[None])
    _, _, _, _, info = env.step(pose)
    assert info["evaluations"] == {"frame": 1, "total": 9}
    assert hand.evaluations == {"frame": 0, "total": 9}


def test_evaluate_512_hypotheses_in_one_call(env, rng):
    env.reset(seed=0)
    hand = env.unwrapped
    poses = np.clip(hand.sequence.ground_truth[0] + rng.normal(0, 3, (512, 26)), hand.model.lower, hand.model.upper)
    errors = hand.evaluate(poses)
    assert errors.shape == (512,) and errors.dtype == np.float64 and np.all(np.isfinite(errors))
    assert hand.evaluations["frame"] == 512
    np.testing.assert_allclose(np.exp(-hand.weights.lambda_e * errors[:4]), hand.likelihood(poses[:4]))


def test_episode_runs_to_termination_then_refuses_steps(hand):
    e = HandFitEnv(short_sequence(hand), camera=SMALL)
    try:
        obs, _ = e.reset()
        terminated = False
        steps = 0
        while not terminated:
            obs, reward, terminated, truncated, info = e.step(e.sequence.ground_truth[e.frame_index])
            assert not truncated and info["frame"] == steps
            steps += 1
        assert steps == 4
        with pytest.raises(RuntimeError, match="episode is over"):
            e.step(e.sequence.ground_truth[0])
        with pytest.raises(RuntimeError, match="episode is over"):
            e.evaluate(e.sequence.ground_truth[:1])
        e.reset()
        e.step(e.sequence.ground_truth[0])
    finally:
        e.close()


def test_bad_actions_and_poses_are_rejected_with_clear_errors(env):
    env.reset(seed=0)
    hand = env.unwrapped
    good = hand.sequence.ground_truth[0]
    with pytest.raises(ValueError, match=r"shape \(26,\)"):
        hand.step(good[:25])
    with pytest.raises(ValueError, match=r"one pose of shape \(26,\)"):
        hand.step(np.stack([good, good]))
    with pytest.raises(ValueError, match="NaN or infinite"):
        hand.step(np.full(26, np.nan))
    with pytest.raises(ValueError, match="NaN or infinite"):
        hand.evaluate(np.stack([good, np.full(26, np.inf)]))
    with pytest.raises(TypeError, match="dtype"):
        hand.evaluate(np.array([["x"] * 26]))
    with pytest.raises(ValueError, match=r"\(N, 26\)"):
        hand.evaluate(np.zeros((2, 3, 26)))
    assert hand.evaluate(np.zeros((0, 26))).shape == (0,)


def test_step_with_a_pose_of_the_wrong_length_names_one_pose_of_shape_26():
    pytest.importorskip("numba", reason="the [raycast] extra (numba) is part of [dev]")
    env = gym.make("HandFit-v0", backend="raycast", camera=SMALL, threads=1)
    try:
        env.reset(seed=0)
        dim = env.unwrapped.model.dim
        assert dim == 26
        with pytest.raises(ValueError) as exc:
            env.step(np.zeros(dim - 1))
        message = str(exc.value)
        assert "one pose of shape (26,)" in message and "(25,)" in message
        assert "(N, 26)" not in message
    finally:
        env.close()


def test_out_of_bound_actions_are_rejected_by_default_and_clipped_on_request(hand):
    bent = hand.rest_pose.copy()
    bent[hand.index("index_pip_flex")] = 150.0  # limit is 110
    e = HandFitEnv(short_sequence(hand), camera=SMALL)
    try:
        e.reset()
        with pytest.raises(ValueError, match=r"index_pip_flex=150\.0 not in \[0\.0, 110\.0\].*out_of_bounds='clip'"):
            e.step(bent)
    finally:
        e.close()
    e = HandFitEnv(short_sequence(hand), camera=SMALL, out_of_bounds="clip")
    try:
        e.reset()
        clipped = bent.copy()
        clipped[hand.index("index_pip_flex")] = 110.0
        np.testing.assert_array_equal(e.evaluate(bent[None]), e.evaluate(clipped[None]))
        obs, _, _, _, _ = e.step(bent)
        assert obs["previous_estimate"][hand.index("index_pip_flex")] == 110.0
    finally:
        e.close()
    with pytest.raises(ValueError, match="out_of_bounds"):
        HandFitEnv(short_sequence(hand), camera=SMALL, out_of_bounds="wrap")


def test_missing_model_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="missing.xml"):
        gym.make("HandFit-v0", model_path=tmp_path / "missing.xml")


def test_render_rgb_array(env):
    from hand_fit_env import drawing

    env.reset(seed=0)
    image = env.render()
    # header above three panels zoomed to 240 px tall (hand_fit_env.drawing.draw_frame)
    assert image.shape == (drawing.HEADER_HEIGHT + 240, 3 * 320 + 2 * drawing.GAP_PX, 3) and image.dtype == np.uint8
    # estimate == truth at frame 0: the overlay has yellow (both) and no red-only hand pixels
    overlay = image[drawing.HEADER_HEIGHT:, 2 * (320 + drawing.GAP_PX):]
    assert ((overlay[..., 0] > 0) & (overlay[..., 1] > 0)).sum() > 100
    assert ((overlay[..., 0] > 0) & (overlay[..., 1] == 0)).sum() == 0


def test_close_twice_and_use_after_close(hand):
    e = HandFitEnv(short_sequence(hand), camera=SMALL)
    e.reset()
    e.close()
    e.close()
    with pytest.raises(RuntimeError, match="closed"):
        e.reset()
    with pytest.raises(RuntimeError, match="closed"):
        e.evaluate(hand.rest_pose[None])


def test_recorded_sequence_without_ground_truth_starts_at_the_centroid(hand, renderer):
    truth = hand.rest_pose.copy()
    truth[:3] = [30.0, -20.0, 650.0]
    frames = renderer.render(np.stack([truth, truth]))
    seq = DepthSequence(frames, SMALL, name="recorded")
    e = HandFitEnv(seq)
    try:
        _, info = e.reset()
        start = info["initial_pose"]
        np.testing.assert_array_equal(start[3:], hand.rest_pose[3:])
        # the centroid of the visible surface lies near the palm, a little towards the fingers
        assert abs(start[0] - 30.0) < 15 and abs(start[1] - (-20.0)) < 40 and abs(start[2] - 650.0) < 20
        _, _, _, _, info = e.step(start)
        assert "joint_angle_error_deg" not in info
    finally:
        e.close()
    with pytest.raises(ValueError, match="differs from the sequence's own camera"):
        HandFitEnv(seq, camera=Camera())


def test_initial_pose_option_and_unknown_options(env):
    hand = env.unwrapped
    start = hand.model.rest_pose.copy()
    _, info = env.reset(options={"initial_pose": start})
    np.testing.assert_array_equal(info["initial_pose"], start)
    with pytest.raises(ValueError, match="unknown reset options"):
        env.reset(options={"frame": 3})


def test_objective_constants_are_options(hand):
    e = HandFitEnv(short_sequence(hand), camera=SMALL, lambda_s=0.0, lambda_m=1.0)
    try:
        e.reset()
        pose = e.sequence.ground_truth[0].copy()
        pose[0] += 2.0
        terms = e.evaluate_terms(pose[None])
        assert terms.E[0] == pytest.approx(terms.Ed[0] + terms.Em[0])
        assert terms.Em[0] == pytest.approx(2.0)
    finally:
        e.close()


def test_observed_frame_and_render_pose_do_not_count_or_advance(env):
    env.reset(seed=0)
    hand = env.unwrapped
    np.testing.assert_array_equal(hand.observed_frame(0), env.reset(seed=0)[0]["depth"])
    depth = hand.render_pose(hand.sequence.ground_truth[5])
    assert depth.shape == (120, 160) and (depth > 0).any()
    assert hand.frame_index == 0 and hand.evaluations == {"frame": 0, "total": 0}
    with pytest.raises(IndexError, match="frame 150"):
        hand.observed_frame(150)


def test_bad_constructor_options_fail_fast(hand):
    with pytest.raises(ValueError, match="roi_margin_px"):
        HandFitEnv(short_sequence(hand), camera=SMALL, roi_margin_px=0)
    with pytest.raises(ValueError, match="lambda_s"):
        HandFitEnv(short_sequence(hand), camera=SMALL, lambda_s=-1.0)
    with pytest.raises(ValueError, match="render_mode"):
        HandFitEnv(short_sequence(hand), camera=SMALL, render_mode="human")
    with pytest.raises(ValueError, match="unknown sequence"):
        HandFitEnv("nyu", camera=SMALL)


def test_a_camera_that_is_not_a_camera_is_a_type_error_naming_camera():
    with pytest.raises(TypeError) as exc:
        gym.make("HandFit-v0", camera="kinect")
    assert "hand_fit_env.Camera" in str(exc.value) and "'kinect'" in str(exc.value)


@pytest.mark.parametrize("bad_options", [{"seed_offset": 1}, {"initial_pose": np.full(26, np.nan)}, ["initial_pose"]])
def test_a_reset_that_raises_leaves_the_env_as_it_was(bad_options):
    def env_at_frame_2():
        e = gym.make("HandFit-v0", sequence="paper-synthetic-noisy", camera=SMALL, backend="raycast", threads=1)
        e.reset(seed=5)
        for _ in range(2):
            e.step(e.unwrapped.sequence.ground_truth[e.unwrapped.frame_index])
        return e

    undisturbed, disturbed = env_at_frame_2(), env_at_frame_2()
    try:
        for e in (undisturbed, disturbed):
            e.unwrapped.evaluate(e.unwrapped.sequence.ground_truth[2][None])
        with pytest.raises((ValueError, TypeError)):
            disturbed.reset(seed=99, options=bad_options)
        pose = disturbed.unwrapped.sequence.ground_truth[2] + 1.0
        assert disturbed.unwrapped.frame_index == 2 and disturbed.unwrapped.evaluations["total"] == 1
        np.testing.assert_array_equal(disturbed.unwrapped.evaluate(pose[None]),
                                      undisturbed.unwrapped.evaluate(pose[None]))
        for _ in range(2):  # the frames after it: the same noise, the same frame for evaluate and step
            a, b = undisturbed.step(pose), disturbed.step(pose)
            np.testing.assert_array_equal(a[0]["depth"], b[0]["depth"])
            assert a[1] == b[1] and a[4]["frame"] == b[4]["frame"]
        assert disturbed.reset()[1]["frame"] == 0  # still resettable
    finally:
        undisturbed.close()
        disturbed.close()


def test_step_info_says_which_frame_each_key_is_about(env):
    obs, info = env.reset(seed=0)
    assert info["frame"] == 0 and info["observed_pixels"] == np.count_nonzero(obs["depth"])
    scored = obs["depth"]
    obs, _, _, _, info = env.step(env.unwrapped.sequence.ground_truth[0])
    assert info["frame"] == 0 and info["observed_pixels"] == np.count_nonzero(scored)
    assert info["next_frame"] == 1 and info["next_observed_pixels"] == np.count_nonzero(obs["depth"])


@pytest.mark.parametrize("seed", [None, 7])
def test_a_reset_that_fails_reading_its_first_frame_restores_the_generator(seed, monkeypatch):
    def make():
        e = gym.make("HandFit-v0", sequence="paper-synthetic-noisy", camera=SMALL, backend="raycast", threads=1)
        e.reset(seed=5)
        e.step(e.unwrapped.sequence.ground_truth[0])
        return e

    undisturbed, disturbed = make(), make()
    try:
        def unreadable(t):
            raise OSError("the recording went away")

        with monkeypatch.context() as patch:
            patch.setattr(disturbed.unwrapped, "_load_frame", unreadable)
            with pytest.raises(OSError, match="went away"):
                disturbed.reset(seed=seed)  # fails after the generator was drawn from
        assert disturbed.unwrapped.frame_index == 1
        np.testing.assert_array_equal(disturbed.unwrapped.evaluate(undisturbed.unwrapped.sequence.ground_truth[1][None]),
                                      undisturbed.unwrapped.evaluate(undisturbed.unwrapped.sequence.ground_truth[1][None]))
        a, b = undisturbed.reset(seed=None)[0], disturbed.reset(seed=None)[0]  # the same generator: the same noise
        np.testing.assert_array_equal(a["depth"], b["depth"])
    finally:
        undisturbed.close()
        disturbed.close()
