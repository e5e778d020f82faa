import json
import logging
import re
import zipfile

import gymnasium as gym
import numpy as np
import pytest
from helpers import (  # noqa: E402
    DIM,
    FINGERS,
    AnalyticEnv,
    install_fake_plugin,  # noqa: E402
    space_of,
)

import hand_fit_env
import optimizers
from hand_fit_env import TrackResult, track
from optimizers import GaussianPSO, ImprovedPSOPF, Optimizer, OptimizerError, ParticleFilter
from optimizers.checks import number
from optimizers.common import normalised_weights, systematic_resample
from optimizers.psopf import annealing_acceptance, partial_randomisation

METHODS = ["pf", "pso", "psopf"]


def run(name, frames=4, budget=600, seed=0, **params):
    env = AnalyticEnv(frames=frames)
    result = track(env, optimizers.make(name, **params), evaluations_per_frame=budget, seed=seed)
    return env, result


def test_registry_lists_and_makes_the_built_in_methods():
    assert {"pf", "pso", "psopf"} <= set(optimizers.available())
    assert isinstance(optimizers.make("pf"), ParticleFilter)
    assert isinstance(optimizers.make("pso", particles=10), GaussianPSO)
    opt = optimizers.make("psopf", annealing=False)
    assert isinstance(opt, ImprovedPSOPF) and opt.name == "psopf" and not opt.annealing
    with pytest.raises(ValueError, match="unknown optimizer 'cmaes'.*pf, pso, psopf"):
        optimizers.make("cmaes")
    with pytest.raises(ValueError, match="already registered"):
        optimizers.register("pf", ParticleFilter)
    with pytest.raises(TypeError, match="not an optimizers.Optimizer"):
        optimizers.register("not-an-optimizer", dict)
        try:
            optimizers.make("not-an-optimizer")
        finally:
            optimizers.unregister("not-an-optimizer")
    assert "not-an-optimizer" not in optimizers.available()
    with pytest.raises(KeyError, match="no optimizer named 'not-an-optimizer'"):
        optimizers.unregister("not-an-optimizer")


def test_entry_point_plugins_are_found(tmp_path, monkeypatch):
    install_fake_plugin(tmp_path, monkeypatch, "plugin_opt",
                        "from optimizers.pso import GaussianPSO\n"
                        "def make(**params):\n    return GaussianPSO(particles=7, **params)\n",
                        "tiny-pso = plugin_opt:make")
    assert "tiny-pso" in optimizers.available()
    opt = optimizers.make("tiny-pso")
    assert isinstance(opt, GaussianPSO) and opt.name == "tiny-pso" and opt.params()["particles"] == 7
    record = optimizers.registry.spec("tiny-pso")
    assert record.factory == "plugin_opt:make"  # an entry point's record names its object, imported by make
    assert record.origin == optimizers.origin("tiny-pso") == "plugin plugin-opt (plugin_opt:make)"
    assert optimizers.describe("tiny-pso").startswith("GaussianPSO: ")


@pytest.mark.parametrize("name", METHODS)
def test_bounds_are_kept(name):
    env = AnalyticEnv(frames=3)
    env.targets[:] = 50.0  # the target sits on the upper bound
    track(env, optimizers.make(name, sigma=30.0), evaluations_per_frame=300, seed=1)
    asked = np.concatenate(env.evaluated)
    low, high = env.action_space.low, env.action_space.high
    assert np.all(asked >= low) and np.all(asked <= high)
    assert np.any(asked == high)  # clipping really happened


@pytest.mark.parametrize("name", METHODS)
def test_budget_is_spent_exactly(name):
    env, result = run(name, frames=3, budget=1800)
    np.testing.assert_array_equal(result.evaluations, [1800, 1800, 1800])
    assert [len(b) for b in env.evaluated][:2] == ([1800, 1800] if name == "pf" else [60, 60])
    _, small = run(name, frames=2, budget=300)
    np.testing.assert_array_equal(small.evaluations, [300, 300])


def test_swarms_use_whole_iterations_of_the_budget():
    _, result = run("pso", frames=2, budget=1000)  # 16 iterations of 60, 40 evaluations unused
    np.testing.assert_array_equal(result.evaluations, [960, 960])
    assert result.params["iterations"] == 16
    with pytest.raises(ValueError, match="less than one iteration"):
        run("psopf", frames=1, budget=30)


def test_simulated_annealing_acceptance_is_eq_6():
    lambda_e, temperature, reference = 10.0, 0.5, 0.2
    cand = np.array([0.1, 0.25, 0.3, 0.3])
    pers = np.array([0.3, 0.2, 0.3, 0.2])
    p = annealing_acceptance(cand, pers, reference, lambda_e, temperature)
    inv_f = lambda e: np.exp(lambda_e * (e - reference))  # noqa: E731  (1/f with f normalised at the reference)
    expected = np.minimum(1.0, np.exp(-(inv_f(cand) - inv_f(pers)) / temperature))
    np.testing.assert_allclose(p, expected)
    assert p[0] == 1.0 and p[2] == 1.0 and 0 < p[3] < p[1] < 1
    # the normalisation constant of f cancels in direction: scaling f by c scales dD by 1/c
    assert annealing_acceptance(np.array([5.0]), np.array([0.0]), 0.0, 10.0, 1.0)[0] == 0.0  # no overflow


def test_temperature_follows_the_cooling_schedule():
    env = AnalyticEnv(frames=1)
    opt = ImprovedPSOPF(particles=10, iterations=6, initial_temperature=2.0, alpha=0.8)
    opt.start(space_of(env), env.targets[0], 1800, np.random.default_rng(0))
    opt.begin_frame()
    temps = []
    while not opt.frame_done():
        opt.tell(env.errors(opt.ask()))
        temps.append(opt.temperature)
    np.testing.assert_allclose(temps, 2.0 * 0.8 ** np.arange(6))


def test_annealing_accepts_worse_personal_bests_sometimes_greedy_never():
    def worse_accepted(annealing):
        env = AnalyticEnv(frames=1)
        opt = ImprovedPSOPF(particles=40, iterations=8, annealing=annealing, randomisation=False,
                            initial_temperature=5.0)
        opt.start(space_of(env), env.targets[0], 1800, np.random.default_rng(3))
        opt.begin_frame()
        count = 0
        while not opt.frame_done():
            x = opt.ask()
            e = env.errors(x)
            before = opt.personal_best_errors
            opt.tell(e)
            if before is not None:
                count += int(np.sum(opt.personal_best_errors > before))
        return count

    assert worse_accepted(True) > 0
    assert worse_accepted(False) == 0


def test_partial_randomisation_touches_finger_coordinates_at_rate_pr():
    rng = np.random.default_rng(0)
    lower, upper = np.full(DIM, -50.0), np.full(DIM, 50.0)
    x = np.zeros((4000, DIM))
    new, mask = partial_randomisation(x, FINGERS, lower, upper, 0.01, rng)
    assert mask.shape == (4000, len(FINGERS))
    assert abs(mask.mean() - 0.01) < 3 * np.sqrt(0.01 * 0.99 / mask.size)
    np.testing.assert_array_equal(new[:, :2], 0.0)  # global DOF untouched
    changed = new[:, FINGERS] != 0.0
    np.testing.assert_array_equal(changed, mask)
    assert np.all(new >= lower) and np.all(new <= upper)


def test_psopf_randomises_from_the_third_iteration_at_rate_pr():
    env = AnalyticEnv(frames=3)
    opt = optimizers.make("psopf", particles=60, iterations=30, randomisation_probability=0.01)
    track(env, opt, evaluations_per_frame=1800, seed=0)
    eligible = 60 * len(FINGERS) * 28  # iterations 3..30
    assert abs(opt.randomised_fraction - 0.01) < 4 * np.sqrt(0.01 * 0.99 / eligible)
    off = optimizers.make("psopf", randomisation=False)
    track(AnalyticEnv(frames=2), off, evaluations_per_frame=600, seed=0)
    assert off.randomised_fraction == 0.0


def test_resampling_preserves_particle_count():
    rng = np.random.default_rng(0)
    w = normalised_weights(np.array([0.0, 0.1, 5.0, 0.05]), 10.0)
    assert w.sum() == pytest.approx(1.0)
    idx = systematic_resample(w, rng)
    assert idx.shape == (4,) and set(idx) <= {0, 1, 3}
    heavy = systematic_resample(np.array([0.0, 1.0, 0.0]), rng)
    np.testing.assert_array_equal(heavy, [1, 1, 1])
    env = AnalyticEnv(frames=3)
    pf = ParticleFilter(particles=500)
    track(env, pf, evaluations_per_frame=500, seed=0)
    pf.begin_frame()  # the resampled population keeps its size: the next frame asks for all 500
    assert pf.ask().shape == (500, DIM)
    psopf = ImprovedPSOPF(particles=20, iterations=5)
    track(AnalyticEnv(frames=3), psopf, evaluations_per_frame=100, seed=0)
    psopf.begin_frame()
    assert psopf.ask().shape == (20, DIM)


@pytest.mark.parametrize("name", METHODS)
def test_determinism_for_a_fixed_seed(name):
    _, a = run(name, seed=11)
    _, b = run(name, seed=11)
    _, c = run(name, seed=12)
    np.testing.assert_array_equal(a.estimates, b.estimates)
    np.testing.assert_array_equal(a.matching_error, b.matching_error)
    assert not np.array_equal(a.estimates, c.estimates)


@pytest.mark.parametrize("name", METHODS)
def test_methods_track_the_analytic_target(name):
    _, result = run(name, frames=6, budget=1200, sigma=3.0)  # sigma matched to the target's speed
    targets = AnalyticEnv(frames=6).targets
    standing_still = np.sum(((targets[1:] - targets[:-1]) / 10) ** 2, axis=1)  # committing the last target
    assert result.matching_error[1:].mean() < standing_still.mean()


def test_estimate_is_the_best_hypothesis_of_the_frame():
    for opt in (GaussianPSO(particles=10, iterations=4), ImprovedPSOPF(particles=10, iterations=4)):
        env = AnalyticEnv(frames=1)
        opt.start(space_of(env), env.targets[0], 1800, np.random.default_rng(0))
        opt.begin_frame()
        seen = []
        while not opt.frame_done():
            x = opt.ask()
            e = env.errors(x)
            seen.append((x, e))
            opt.tell(e)
        xs = np.concatenate([x for x, _ in seen])
        es = np.concatenate([e for _, e in seen])
        np.testing.assert_array_equal(opt.estimate(), xs[np.argmin(es)])


class Broken(Optimizer):
    def __init__(self, mode):
        self.mode = mode

    def start(self, space, initial_pose, budget, rng):
        self.x0, self.dim = initial_pose, space.dim

    def begin_frame(self):
        self.done = False

    def ask(self):
        x = np.repeat(self.x0[None], 4, axis=0)
        if self.mode == "nan":
            x[0, 0] = np.nan
        if self.mode == "shape":
            x = x[:, :3]
        if self.mode == "bounds":
            x[0, 0] = 1e6
        if self.mode == "greedy":
            x = np.repeat(self.x0[None], 1000, axis=0)
        return x

    def tell(self, errors):
        self.done = True

    def frame_done(self):
        return self.done

    def estimate(self):
        return np.full(self.dim, np.nan) if self.mode == "bad-estimate" else self.x0


@pytest.mark.parametrize(
    ("mode", "message"),
    [("nan", "NaN"), ("shape", r"\(k, 8\)"), ("bounds", "outside"), ("greedy", "only 600 evaluations are left"),
     ("bad-estimate", "estimate")],
)
def test_protocol_violations_name_the_optimizer(mode, message):
    opt = Broken(mode)
    opt.name = "broken"
    with pytest.raises(OptimizerError, match=f"broken.*{message}|{message}.*broken"):
        track(AnalyticEnv(frames=2), opt, evaluations_per_frame=600)


@pytest.mark.parametrize("name", METHODS)
def test_tell_with_the_wrong_length_raises(name):
    env = AnalyticEnv(frames=1)
    opt = optimizers.make(name)
    opt.start(space_of(env), env.targets[0], 120, np.random.default_rng(0))
    opt.begin_frame()
    x = opt.ask()
    with pytest.raises(ValueError, match="tell"):
        opt.tell(np.zeros(len(x) + 1))


def test_parameters_are_validated():
    with pytest.raises(ValueError, match="particles"):
        ParticleFilter(particles=0)
    with pytest.raises(ValueError, match="alpha"):
        ImprovedPSOPF(alpha=1.0)
    with pytest.raises(ValueError, match="randomisation_probability"):
        ImprovedPSOPF(randomisation_probability=1.5)
    with pytest.raises(ValueError, match="sigma"):
        GaussianPSO(sigma=-1.0)
    with pytest.raises(ValueError, match="sigma"):
        track(AnalyticEnv(frames=1), GaussianPSO(sigma=[1.0, 2.0]), evaluations_per_frame=60)
    with pytest.raises(ValueError, match="evaluations_per_frame"):
        track(AnalyticEnv(frames=1), GaussianPSO(), evaluations_per_frame=0)
    with pytest.raises(ValueError, match="max_frames"):
        track(AnalyticEnv(frames=1), GaussianPSO(), evaluations_per_frame=60, max_frames=0)


def test_frame_lines_go_to_the_optimizers_logger_at_info(caplog, capsys):
    with caplog.at_level(logging.INFO, logger="optimizers"):
        track(AnalyticEnv(frames=12), optimizers.make("pso", particles=10), evaluations_per_frame=60)
    lines = [r.getMessage() for r in caplog.records if r.name.startswith("optimizers") and r.levelno == logging.INFO]
    # one line per 10 frames and the last: frames 1, 11 and 12 (the env's last step terminates)
    assert [line.split(":")[0] for line in lines] == ["[pso] frame 1/12", "[pso] frame 11/12", "[pso] frame 12/12"]
    assert re.fullmatch(r"\[pso\] frame 1/12: E = \d+\.\d{4}, joint error \d+\.\d{2} deg, \d+\.\d{2} s", lines[0])
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err == ""  # nothing is printed
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="optimizers"):
        track(AnalyticEnv(frames=2), GaussianPSO(particles=10), evaluations_per_frame=60)
    assert not caplog.records


def test_track_checks_its_arguments_with_messages_naming_them():
    env = AnalyticEnv(frames=2)
    for kwargs, message in (({"evaluations_per_frame": 0}, "evaluations_per_frame must be an integer >= 1, got 0"),
                            ({"evaluations_per_frame": 1.5}, "evaluations_per_frame must be an integer >= 1"),
                            ({"evaluations_per_frame": True}, "evaluations_per_frame must be an integer >= 1"),
                            ({"max_frames": 0}, r"max_frames must be an integer >= 1 or None, got 0"),
                            ({"seed": -1}, r"seed must be an integer >= 0 or None, got -1"),
                            ({"seed": 1.5}, r"seed must be an integer >= 0 or None, got 1.5")):
        with pytest.raises(ValueError, match=message):
            track(env, GaussianPSO(particles=10), **({"evaluations_per_frame": 60} | kwargs))
    with pytest.raises(TypeError, match=r"optimizers.Optimizer \(e.g. optimizers.make\('pso'\)\), got str"):
        track(env, "pso", 60)
    result = track(env, GaussianPSO(particles=10), evaluations_per_frame=60.0, max_frames=1.0, seed=0)
    assert result.evaluations_per_frame == 60 and type(result.evaluations_per_frame) is int and result.num_frames == 1


def test_the_number_checks_name_the_argument_and_the_range():
    for value in (0.0, 1.0, -0.5, 2, np.nan, np.inf, True, "0.5", None):
        with pytest.raises(ValueError, match=r"alpha must be a finite number in \(0, 1\), got "):
            number("alpha", value, 0, 1, exclusive_minimum=True, exclusive_maximum=True)
    assert number("alpha", 0.5, 0, 1, exclusive_minimum=True, exclusive_maximum=True) == 0.5
    assert number("p", 0, 0, 1) == 0.0 and number("p", np.float32(1), 0, 1) == 1.0
    with pytest.raises(ValueError, match=r"^p must be a finite number in \[0, 1\], got 1.5$"):
        number("p", 1.5, 0, 1)
    with pytest.raises(ValueError, match=r"^s must be a finite number in \(0, 1\], got 0$"):
        number("s", 0, 0, 1, exclusive_minimum=True)
    with pytest.raises(ValueError, match=r"^x must be a finite number >= 2, got 1$"):
        number("x", 1, 2)
    with pytest.raises(ValueError, match=r"^x must be a finite number < 2, got 2$"):
        number("x", 2, maximum=2, exclusive_maximum=True)
    with pytest.raises(ValueError, match=r"^lambda_e must be a finite number > 0, got 0$"):
        ParticleFilter(lambda_e=0)
    with pytest.raises(ValueError, match=r"^particles must be an integer >= 1 or None \(the budget\), got 0$"):
        ParticleFilter(particles=0)
    with pytest.raises(ValueError, match=r"^randomisation_from_iteration must be an integer >= 1, got 0$"):
        ImprovedPSOPF(randomisation_from_iteration=0)
    with pytest.raises(ValueError, match=r"^swarm_share must be a finite number in \(0, 1\], got 1.5$"):
        optimizers.RefinedPSOPF(swarm_share=1.5)
    assert ImprovedPSOPF(particles=60.0, randomisation_from_iteration=3.0).params()["randomisation_from_iteration"] == 3


def test_progress_is_a_callable_called_after_each_frame():
    calls = []
    track(AnalyticEnv(frames=3), GaussianPSO(particles=10), evaluations_per_frame=60,
          progress=lambda done, frames: calls.append((done, frames)))
    assert calls == [(1, 3), (2, 3), (3, 3)]


@pytest.mark.parametrize("progress", [True, False, "yes", 1])
def test_progress_that_is_not_a_callable_is_a_type_error_pointing_to_the_logger(progress):
    with pytest.raises(TypeError, match=r"progress must be None or a callable progress\(frames_done, frames\).*"
                                        r"'optimizers' logger at INFO"):
        track(AnalyticEnv(frames=1), GaussianPSO(particles=10), evaluations_per_frame=60, progress=progress)


@pytest.mark.parametrize("suffix", [".json", ".npz"])
def test_track_result_round_trip(tmp_path, suffix):
    _, result = run("psopf", frames=3, budget=120)
    path = result.save(tmp_path / f"run{suffix}")
    loaded = TrackResult.load(path)
    for name in ("estimates", "matching_error", "joint_angle_error_deg", "evaluations", "wall_time_s"):
        np.testing.assert_array_equal(getattr(loaded, name), getattr(result, name))
    assert loaded.method == "psopf" and loaded.seed == 0 and loaded.params == result.params
    assert loaded.summary() == result.summary()
    with pytest.raises(ValueError, match=".json or .npz"):
        result.save(tmp_path / "run.csv")


@pytest.mark.parametrize("suffix", [".json", ".npz"])
def test_saved_files_keep_their_member_names(tmp_path, suffix):
    """The attributes were renamed; the files were not: old files load, new ones are the same bytes."""
    _, result = run("pso", frames=2, budget=120)
    path = result.save(tmp_path / f"run{suffix}")
    if suffix == ".json":
        keys = set(json.loads(path.read_text()))
    else:
        with zipfile.ZipFile(path) as archive:
            keys = {name.removesuffix(".npy") for name in archive.namelist()}
    assert {"estimates", "matching_errors", "joint_angle_errors", "evaluations", "wall_time_s"} <= keys
    assert not keys & {"matching_error", "joint_angle_error_deg"}
    assert set(TrackResult.load_meta(path)) == {"method", "sequence", "seed", "evaluations_per_frame", "dof_names",
                                                "params"}


def test_summary_has_table_1_statistics():
    _, result = run("pso", frames=4, budget=120)
    s = result.summary()
    j = result.joint_angle_error_deg
    assert s["joint_angle_error_deg_mean"] == pytest.approx(j.mean())
    assert s["joint_angle_error_deg_std"] == pytest.approx(j.std())
    assert s["joint_angle_error_deg_max"] == pytest.approx(j.max())
    assert s["matching_error_mean"] == pytest.approx(result.matching_error.mean())
    assert s["wall_time_s_mean"] == pytest.approx(result.wall_time_s.mean())
    assert s["evaluations_mean"] == 120
    assert s["first_frame_matching_error"] == result.matching_error[0]
    assert s["first_frame_joint_angle_error_deg"] == j[0]
    assert set(s) == {"matching_error_mean", "evaluations_mean", "wall_time_s_mean", "joint_angle_error_deg_mean",
                      "joint_angle_error_deg_std", "joint_angle_error_deg_max", "first_frame_matching_error",
                      "first_frame_joint_angle_error_deg"}
    assert result.evaluations_per_frame == 120  # the budget, an attribute


class _Recorder(Optimizer):
    """Asks the initial pose once per frame and commits it; remembers the errors it was told."""

    def start(self, space, initial_pose, budget, rng):
        self.pose, self.told = np.array(initial_pose), []

    def begin_frame(self):
        pass

    def ask(self):
        return self.pose[None].copy()

    def tell(self, errors):
        assert errors.dtype == np.float64 and errors.shape == (1,)
        self.told.append(float(errors[0]))

    def estimate(self):
        return self.pose


def test_track_scores_hypotheses_as_step_commits_them_through_action_wrappers():
    from helpers import SMALL

    env = gym.make("HandFit-v0", backend="raycast", threads=1, camera=SMALL)
    shift = np.zeros(env.action_space.shape)
    shift[0] = 6.0  # the wrapper moves every committed pose 6 mm along x
    wrapped = gym.wrappers.TransformAction(env, lambda pose: pose + shift, env.action_space)
    try:
        recorder = _Recorder()
        result = hand_fit_env.track(wrapped, recorder, evaluations_per_frame=1, seed=0, max_frames=3)
        np.testing.assert_allclose(recorder.told, result.matching_error, rtol=0, atol=1e-12)
        assert min(recorder.told) > 0.1  # the shift is seen: the unshifted ground truth would score ~0
    finally:
        wrapped.close()


@pytest.mark.parametrize("name", ["pf", "pso", "psopf", "psopf-refine", "psopf-es"])
@pytest.mark.parametrize("wrapper", ["ClipAction", "RescaleAction"])
def test_track_searches_the_model_space_under_clip_and_rescale_action(name, wrapper):
    from helpers import SMALL

    def make():
        return gym.make("HandFit-v0", backend="raycast", threads=1, camera=SMALL)

    plain = hand_fit_env.track(make(), optimizers.make(name), evaluations_per_frame=120, seed=0, max_frames=2)
    env = make()
    wrapped = (gym.wrappers.ClipAction(env) if wrapper == "ClipAction"
               else gym.wrappers.RescaleAction(env, -1.0, 1.0))
    try:
        result = hand_fit_env.track(wrapped, optimizers.make(name), evaluations_per_frame=120, seed=0, max_frames=2)
    finally:
        wrapped.close()
    np.testing.assert_allclose(result.estimates, plain.estimates, rtol=0, atol=1e-9)
    np.testing.assert_allclose(result.matching_error, plain.matching_error, rtol=0, atol=1e-6)


def test_rescale_action_takes_its_exact_bounds():
    from helpers import SMALL

    env = gym.wrappers.RescaleAction(gym.make("HandFit-v0", backend="raycast", threads=1, camera=SMALL), -1.0, 1.0)
    try:
        env.reset(seed=0)
        for action in (np.ones(26), -np.ones(26), np.ones(26, dtype=np.float32)):
            env.step(action)
    finally:
        env.close()


def test_track_refuses_an_action_wrapper_it_cannot_undo():
    from helpers import SMALL

    env = gym.make("HandFit-v0", backend="raycast", threads=1, camera=SMALL)
    box = gym.spaces.Box(-1.0, 1.0, shape=env.action_space.shape, dtype=np.float64)
    wrapped = gym.wrappers.TransformAction(env, lambda a: a, box)
    try:
        with pytest.raises(ValueError, match="cannot search through TransformAction"):
            hand_fit_env.track(wrapped, optimizers.make("pf"), evaluations_per_frame=10, seed=0, max_frames=1)
    finally:
        wrapped.close()
