"""MotionPrior (ours): what the wrapped method is told, the prior's centre, its checks, the prior: family."""

import numpy as np
import pytest
from helpers import DIM, AnalyticEnv, space_of

import optimizers
from hand_fit_env import track
from optimizers import ESRefinedPSOPF, MotionPrior, Optimizer, SearchSpace
from optimizers.common import default_sigma
from optimizers.motion_prior import coupled_joints


class Scripted(Optimizer):
    """Asks the poses it is given, one batch per frame, and remembers what it is told; the estimate is the
    batch's first pose."""

    def __init__(self, batches):
        self.batches, self.told, self.frame = batches, [], -1

    def start(self, space, initial_pose, budget, rng):
        self.started = (space, initial_pose.copy(), budget)

    def begin_frame(self):
        self.frame += 1

    def ask(self):
        return self.batches[self.frame].copy()

    def tell(self, errors):
        self.told.append(np.array(errors))

    def frame_done(self):
        return len(self.told) > self.frame

    def estimate(self):
        return self.batches[self.frame][0].copy()

    def params(self):
        return {"inner": 1}


def frames_of(prior, batches, errors):
    """Runs ``prior`` by hand over one batch per frame, telling it ``errors[k]``; returns what the inner heard."""
    env = AnalyticEnv(frames=len(batches))
    prior.start(space_of(env), np.zeros(DIM), 10, np.random.default_rng(0))
    for k, batch in enumerate(batches):
        prior.begin_frame()
        np.testing.assert_array_equal(prior.ask(), batch)
        prior.tell(errors[k])
        assert prior.frame_done()
    return prior.inner.told


def poses(*rows):
    return np.array([np.full(DIM, float(v)) if np.isscalar(v) else v for v in rows])


def test_the_first_frame_is_told_e_unchanged_and_later_frames_e_plus_the_cauchy_prior():
    sigma = default_sigma(DIM, np.arange(2, DIM))
    batches = [poses(1.0, 2.0), poses(4.0, 1.0, -3.0), poses(0.0)]
    errors = [np.array([0.5, 0.25]), np.array([1.0, 2.0, 3.0]), np.array([7.0])]
    told = frames_of(MotionPrior(Scripted(batches), weight=0.3, velocity=0), batches, errors)
    np.testing.assert_array_equal(told[0], errors[0])
    # frame 2 is centred on frame 1's estimate (all ones), frame 3 on frame 2's (all fours)
    for k, centre in ((1, 1.0), (2, 4.0)):
        expected = errors[k] + 0.3 * np.mean(np.log1p(((batches[k] - centre) / sigma) ** 2), axis=1)
        np.testing.assert_allclose(told[k], expected, rtol=1e-12)
    assert told[1][1] == errors[1][1]  # at the centre itself nothing is added


def test_velocity_centres_on_the_extrapolation_clipped_into_the_bounds_and_robust_false_is_gaussian():
    sigma = default_sigma(DIM, np.arange(2, DIM))
    batches = [poses(10.0), poses(40.0), poses(0.0, 49.0)]
    errors = [np.array([0.0]), np.array([0.0]), np.array([1.0, 1.0])]
    told = frames_of(MotionPrior(Scripted(batches), weight=2.0, velocity=True, robust=False), batches, errors)
    # frame 2: only one estimate yet, so the centre is it (10); frame 3: 2 * 40 - 10 = 70, clipped to 50
    np.testing.assert_allclose(told[1], 2.0 * np.mean(((batches[1] - 10.0) / sigma) ** 2, axis=1))
    np.testing.assert_allclose(told[2], 1.0 + 2.0 * np.mean(((batches[2] - 50.0) / sigma) ** 2, axis=1))


def test_a_fraction_of_the_velocity_damps_the_extrapolation():
    sigma = default_sigma(DIM, np.arange(2, DIM))
    batches = [poses(10.0), poses(20.0), poses(0.0, 30.0)]
    errors = [np.array([0.0]), np.array([0.0]), np.array([1.0, 1.0])]
    told = frames_of(MotionPrior(Scripted(batches), weight=2.0, velocity=0.5), batches, errors)
    # frame 3: 20 + 0.5 * (20 - 10) = 25
    np.testing.assert_allclose(told[2], 1.0 + 2.0 * np.mean(np.log1p(((batches[2] - 25.0) / sigma) ** 2), axis=1))
    for bad in (1.5, -0.1, "0.5"):
        with pytest.raises(ValueError, match=r"velocity must be a finite number in \[0, 1\]"):
            MotionPrior(Scripted([]), velocity=bad)


def test_smoothing_moves_the_centre_on_by_the_averaged_change():
    sigma = default_sigma(DIM, np.arange(2, DIM))
    batches = [poses(0.0), poses(10.0), poses(14.0), poses(0.0, 20.0)]
    errors = [np.array([0.0]), np.array([0.0]), np.array([0.0]), np.array([1.0, 1.0])]
    told = frames_of(MotionPrior(Scripted(batches), weight=2.0, velocity=0.5, smoothing=0.75), batches, errors)
    # changes 10 then 4: u = 10, then 0.75 * 10 + 0.25 * 4 = 8.5; frame 3 centre 10 + 0.5 * 10 = 15,
    # frame 4 centre 14 + 0.5 * 8.5 = 18.25 (the last change alone would give 16)
    for k, centre in ((2, 15.0), (3, 18.25)):
        expected = errors[k] + 2.0 * np.mean(np.log1p(((batches[k] - centre) / sigma) ** 2), axis=1)
        np.testing.assert_allclose(told[k], expected, rtol=1e-12)
    for bad in (1.0, 1.5, -0.1):
        with pytest.raises(ValueError, match=r"smoothing must be a finite number in \[0, 1\)"):
            MotionPrior(Scripted([]), smoothing=bad)


#: two coupled fingers (index, middle); the little finger's DIP has no PIP beside it, the thumb has neither
HAND_NAMES = ("global_tx", "global_rx", "index_pip_flex", "index_dip_flex", "middle_dip_flex", "middle_pip_flex",
              "thumb_ip_flex", "little_dip_flex")


def test_coupled_joints_pairs_each_fingers_dip_with_its_pip():
    dip, pip = coupled_joints(HAND_NAMES)
    np.testing.assert_array_equal(dip, [3, 4])
    np.testing.assert_array_equal(pip, [2, 5])
    assert coupled_joints(tuple(f"q{i}" for i in range(DIM)))[0].size == 0


def test_the_coupling_term_pulls_each_dip_towards_ratio_times_its_pip_from_the_first_frame_on():
    space = SearchSpace(np.full(DIM, -100.0), np.full(DIM, 100.0), HAND_NAMES, np.arange(2, DIM))
    batches = [np.array([[0, 0, 60, 40, 20, 30, 5, 50], [0, 0, 60, 10, 45, 30, 5, 0.0]]), np.zeros((1, DIM))]
    errors = [np.array([1.0, 2.0]), np.array([0.5])]
    prior = MotionPrior(Scripted(batches), weight=0.0, coupling=0.5, coupling_ratio=2 / 3, coupling_sigma=10.0)
    prior.start(space, np.zeros(DIM), 10, np.random.default_rng(0))
    for frame_errors in errors:
        prior.begin_frame()
        prior.ask()
        prior.tell(frame_errors)
    told = prior.inner.told
    # pose 1: index DIP 40 = 2/3 * 60 and middle DIP 20 = 2/3 * 30: nothing added (the little DIP is not coupled);
    # pose 2: offsets -30 and +25 deg, 3 and 2.5 sigma
    np.testing.assert_allclose(told[0], [1.0, 2.0 + 0.5 * np.mean(np.log1p(np.array([3.0, 2.5]) ** 2))], rtol=1e-12)
    np.testing.assert_array_equal(told[1], errors[1])  # the all-zero pose is on the line
    gaussian = MotionPrior(Scripted(batches), weight=0.0, coupling=0.5, coupling_sigma=10.0, robust=False)
    gaussian.start(space, np.zeros(DIM), 10, np.random.default_rng(0))
    np.testing.assert_allclose(gaussian.penalty(batches[0]), [0.0, 0.5 * np.mean([9.0, 6.25])], rtol=1e-12)


def test_the_coupling_is_refused_where_the_space_names_no_dip_and_pip_and_its_arguments_are_checked():
    prior = MotionPrior(Scripted([]), coupling=0.1)
    with pytest.raises(ValueError, match="coupling > 0 needs DOF named <finger>_dip_flex and <finger>_pip_flex"):
        prior.start(space_of(AnalyticEnv()), np.zeros(DIM), 10, np.random.default_rng(0))
    MotionPrior(Scripted([]), coupling=0.0).start(space_of(AnalyticEnv()), np.zeros(DIM), 10,
                                                  np.random.default_rng(0))  # no coupling: any names
    for key, bad, message in (("coupling", -1.0, r"coupling must be a finite number >= 0"),
                              ("coupling_ratio", 2.5, r"coupling_ratio must be a finite number in \[0, 2\]"),
                              ("coupling_sigma", 0.0, r"coupling_sigma must be a finite number > 0")):
        with pytest.raises(ValueError, match=message):
            MotionPrior(Scripted([]), **{key: bad})


def test_weight_zero_is_the_wrapped_method_unchanged():
    plain_env, prior_env = AnalyticEnv(frames=4), AnalyticEnv(frames=4)
    plain = track(plain_env, optimizers.make("psopf-es"), evaluations_per_frame=300, seed=3)
    wrapped = track(prior_env, optimizers.make("prior:psopf-es", prior_weight=0.0), evaluations_per_frame=300, seed=3)
    np.testing.assert_array_equal(plain.estimates, wrapped.estimates)
    np.testing.assert_array_equal(np.concatenate(plain_env.evaluated), np.concatenate(prior_env.evaluated))


def test_a_positive_weight_changes_the_search_from_the_second_frame_on():
    env = AnalyticEnv(frames=4)
    result = track(env, optimizers.make("prior:psopf-es", prior_weight=5.0), evaluations_per_frame=300, seed=3)
    plain = track(AnalyticEnv(frames=4), optimizers.make("psopf-es"), evaluations_per_frame=300, seed=3)
    np.testing.assert_array_equal(result.estimates[0], plain.estimates[0])  # the first frame has no prior
    assert not np.array_equal(result.estimates[1:], plain.estimates[1:])
    assert np.all(result.evaluations == 300)


def test_the_prior_family_wraps_any_method_and_records_both_parameter_sets():
    made = optimizers.make("prior:psopf-es", popsize=24, prior_weight=0.5, prior_velocity=True)
    assert isinstance(made, MotionPrior) and isinstance(made.inner, ESRefinedPSOPF)
    assert made.name == "prior:psopf-es" and made.inner.name == "psopf-es" and made.inner.popsize == 24
    params = made.params()
    assert params["popsize"] == 24 and params["prior_weight"] == 0.5 and params["prior_velocity"] == 1.0
    assert params["prior_robust"] is True and params["prior_sigma"] is None
    assert {k: v for k, v in params.items() if not k.startswith("prior_")} == made.inner.params()
    assert type(optimizers.make("prior:pso").inner).__name__ == "GaussianPSO"
    with pytest.raises(ValueError, match="unknown optimizer 'nothing'"):
        optimizers.make("prior:nothing")
    assert MotionPrior(Scripted([]), sigma=[1.0] * DIM).params() == {
        "inner": 1, "prior_weight": 0.3, "prior_velocity": 0.6, "prior_robust": True, "prior_smoothing": 0.0,
        "prior_coupling": 0.0, "prior_coupling_ratio": 2 / 3, "prior_coupling_sigma": 20.0, "prior_sigma": [1.0] * DIM}
    coupled = optimizers.make("prior:psopf-es", prior_coupling=0.2, prior_coupling_ratio=0.5, prior_coupling_sigma=4)
    assert (coupled.coupling, coupled.coupling_ratio, coupled.coupling_sigma) == (0.2, 0.5, 4.0)


def test_bad_arguments_are_refused_with_what_was_expected():
    with pytest.raises(TypeError, match="inner must be an Optimizer"):
        MotionPrior("psopf-es")
    with pytest.raises(ValueError, match="weight"):
        MotionPrior(Scripted([]), weight=-0.1)
    with pytest.raises(ValueError, match="sigma"):
        MotionPrior(Scripted([]), sigma=[[1.0]])
    zero = MotionPrior(Scripted([]), sigma=0.0)
    with pytest.raises(ValueError, match="sigma must be > 0"):
        zero.start(space_of(AnalyticEnv()), np.zeros(DIM), 10, np.random.default_rng(0))
    prior = MotionPrior(Scripted([poses(1.0, 2.0)]))
    prior.start(space_of(AnalyticEnv()), np.zeros(DIM), 10, np.random.default_rng(0))
    prior.begin_frame()
    prior.ask()
    with pytest.raises(ValueError, match=r"expects \(2,\) errors"):
        prior.tell(np.zeros(3))


def test_psopf_map_is_psopf_es_with_the_motion_prior_and_the_coupling_and_tracks_the_hand():
    import gymnasium as gym
    from helpers import SMALL

    made = optimizers.make("psopf-map", prior_coupling_sigma=15)
    assert isinstance(made, MotionPrior) and isinstance(made.inner, ESRefinedPSOPF) and made.name == "psopf-map"
    assert (made.weight, made.velocity, made.coupling, made.coupling_sigma) == (0.3, 0.6, 0.3, 15.0)
    runs = []
    for _ in range(2):
        env = gym.make("HandFit-v0", backend="raycast", threads=1, camera=SMALL)
        try:
            runs.append(track(env, optimizers.make("psopf-map"), evaluations_per_frame=120, seed=1, max_frames=3))
        finally:
            env.close()
    np.testing.assert_array_equal(runs[0].estimates, runs[1].estimates)  # a fixed seed is the same run
    assert np.all(runs[0].evaluations == 120)
    plain = gym.make("HandFit-v0", backend="raycast", threads=1, camera=SMALL)
    try:
        es = track(plain, optimizers.make("psopf-es"), evaluations_per_frame=120, seed=1, max_frames=3)
    finally:
        plain.close()
    assert not np.array_equal(es.estimates, runs[0].estimates)  # the priors change the search
