"""The defining steps of the paper's improved PSOPF (Li & Zhou 2014, section 4.3), pinned exactly.

Each test drives :class:`~optimizers.psopf.ImprovedPSOPF` by hand through
``start``/``begin_frame``/``ask``/``tell`` on the analytic stand-in objective (no rendering)
with a fixed ``np.random.Generator``, and checks one step of the method either by replaying
the generator's stream (copies of the generator taken before an ``ask`` or ``tell``) or by
recording what the optimizer hands to the shared helpers:

- eq. (5): particle ``i`` of frame ``t`` starts at ``p_{t-1}^i + N(0, Sigma)``, ``p_{t-1}^i``
  being the personal bests of frame ``t - 1`` after resampling;
- eq. (2) and steps 3-4: weights ``w ∝ exp(-lambda_e E)`` over the personal bests, which are
  resampled by those weights at the end of every frame;
- eq. (6): the annealing temperature is ``T_k = alpha^k T_0`` in the ``k``-th update, restarting
  from ``T_0`` at every frame;
- eq. (7): from the 3rd iteration on (the 1st being the evaluation of the eq. (5) positions),
  finger coordinates only are redrawn ``U(min_j, max_j)`` with probability ``P_r``.
"""

import copy

import numpy as np
import pytest
from helpers import DIM, FINGERS, AnalyticEnv, space_of  # noqa: E402

import optimizers.psopf as psopf
from optimizers import ImprovedPSOPF

GLOBAL = np.setdiff1d(np.arange(DIM), FINGERS)
# optimizers.common's default Sigma for this layout: 2 global DOF (both translations, 1 mm), fingers 2 deg
DEFAULT_SIGMA = np.where(np.isin(np.arange(DIM), FINGERS), 2.0, 1.0)


def drive(opt, frames, seed=0, env=None, errors=None, after_frame=None):
    """Track ``frames`` frames by hand; a log per frame of every ask with copies of the generator.

    ``errors(x, frame, k)`` replaces the analytic objective where given; ``after_frame(opt, t)``
    is called after frame ``t``.
    """
    env = env or AnalyticEnv(frames=frames)
    rng = np.random.default_rng(seed)
    opt.start(space_of(env), env.targets[0], 1800, rng)
    log = []
    for t in range(frames):
        frame = {"rng_before_begin": copy.deepcopy(rng)}
        opt.begin_frame()
        steps = []
        while not opt.frame_done():
            step = {"rng_before_ask": copy.deepcopy(rng), "x_before": opt._x.copy(),
                    "p_before": None if opt._p is None else opt._p.copy(),
                    "p_err_before": None if opt._p_err is None else opt._p_err.copy(), "g_before": opt._g.copy()}
            x = opt.ask()
            e = env.errors(x) if errors is None else np.asarray(errors(x, t, len(steps)), np.float64)
            step.update(x=x, e=e, rng_before_tell=copy.deepcopy(rng))
            opt.tell(e)
            step.update(p=opt._p.copy(), p_err=opt._p_err.copy())
            steps.append(step)
        frame.update(steps=steps, seeds=opt._seeds.copy(), estimate=opt.estimate(), weights=opt.weights.copy())
        env.step(frame["estimate"])
        log.append(frame)
        if after_frame is not None:
            after_frame(opt, t)
    return env, log


def eq2_weights(errors, lambda_e):
    w = np.exp(-lambda_e * (errors - errors.min()))
    return w / w.sum()


def systematic_indices(weights, u):
    cumulative = np.cumsum(weights)
    cumulative[-1] = 1.0
    return np.searchsorted(cumulative, (u + np.arange(len(weights))) / len(weights), side="right")


@pytest.fixture
def resample_spy(monkeypatch):
    """Records ``(weights, indices)`` of every :func:`systematic_resample` call of the optimizer."""
    calls = []
    real = psopf.systematic_resample

    def spy(weights, rng):
        idx = real(weights, rng)
        calls.append((np.array(weights, copy=True), np.array(idx, copy=True)))
        return idx

    monkeypatch.setattr(psopf, "systematic_resample", spy)
    return calls


def test_paper_parameters_are_the_defaults():
    opt = ImprovedPSOPF()
    params = opt.params()
    assert params["particles"] == 60 and params["iterations"] == 30
    assert params["alpha"] == 0.8 and params["randomisation_probability"] == 0.01
    assert params["randomisation_from_iteration"] == 3
    assert params["annealing"] and params["randomisation"]
    env = AnalyticEnv(frames=1)
    opt.start(space_of(env), env.targets[0], 1800, np.random.default_rng(0))  # the paper's 1800 per frame
    assert opt.params()["iterations"] == 30  # 30 iterations of 60


def test_eq5_each_particle_starts_at_its_own_resampled_personal_best_plus_noise():
    """The first ask of every frame, replayed from the generator: frame 1 around the initial pose,
    later frames at ``p_{t-1}[idx] + N(0, Sigma)`` with ``idx`` drawn systematically by the eq. (2)
    weights of the previous frame's final personal bests."""
    lambda_e, n = 50.0, 12
    opt = ImprovedPSOPF(particles=n, iterations=4, lambda_e=lambda_e, randomisation_probability=0.2)
    env, log = drive(opt, frames=3, seed=5)
    low, high = env.action_space.low, env.action_space.high
    first = log[0]["steps"][0]
    r = copy.deepcopy(log[0]["rng_before_begin"])
    expected = np.clip(env.targets[0] + r.normal(size=(n, DIM)) * DEFAULT_SIGMA, low, high)
    np.testing.assert_allclose(first["x"], expected, rtol=0, atol=1e-12)
    for previous, frame in zip(log[:-1], log[1:], strict=True):
        last = previous["steps"][-1]
        r = copy.deepcopy(last["rng_before_tell"])
        r.random(n)  # the eq. (6) acceptance draws of the last update
        idx = systematic_indices(eq2_weights(last["p_err"], lambda_e), r.random())
        noise = copy.deepcopy(frame["rng_before_begin"]).normal(size=(n, DIM)) * DEFAULT_SIGMA
        expected = np.clip(last["p"][idx] + noise, low, high)
        np.testing.assert_allclose(frame["steps"][0]["x"], expected, rtol=0, atol=1e-12)
        # the checks discriminate: resampling really reorders, personal bests are not the last
        # positions, and they are not all the global best
        assert len(set(idx.tolist())) < n
        assert not np.array_equal(last["p"], last["x"])
        assert len(np.unique(last["p"][idx], axis=0)) > 1


def test_noise_free_transition_gives_exactly_the_resampled_personal_bests(resample_spy):
    n = 10
    opt = ImprovedPSOPF(particles=n, iterations=5, lambda_e=20.0, randomisation_probability=0.2)

    def noise_off(opt, t):
        opt._sigma = np.zeros(DIM)  # frame 1 spreads the swarm; later transitions are noise-free

    _, log = drive(opt, frames=3, seed=2, after_frame=noise_off)
    assert len(resample_spy) == 3
    for (_, idx), previous, frame in zip(resample_spy[:-1], log[:-1], log[1:], strict=True):
        p_end = previous["steps"][-1]["p"]
        np.testing.assert_array_equal(previous["seeds"], p_end[idx])
        np.testing.assert_array_equal(frame["steps"][0]["x"], p_end[idx])
        assert not np.array_equal(idx, np.arange(n))  # the checks discriminate, as above
        assert not np.array_equal(p_end, previous["steps"][-1]["x"])
        assert len(np.unique(p_end[idx], axis=0)) > 1


def test_eq5_noise_is_zero_mean_gaussian_with_the_default_sigma(resample_spy):
    n = 600
    opt = ImprovedPSOPF(particles=n, iterations=2)
    _, log = drive(opt, frames=2, seed=9)
    (_, idx), _ = resample_spy
    residual = log[1]["steps"][0]["x"] - log[0]["steps"][-1]["p"][idx]  # bounds are far: no clipping
    np.testing.assert_allclose(residual.std(axis=0), DEFAULT_SIGMA, rtol=0.15)
    assert np.all(np.abs(residual.mean(axis=0)) < 4 * DEFAULT_SIGMA / np.sqrt(n))


def test_resampling_uses_the_eq2_weights_of_the_final_personal_bests(resample_spy):
    lambda_e = 30.0
    opt = ImprovedPSOPF(particles=10, iterations=4, lambda_e=lambda_e, randomisation_probability=0.2)
    _, log = drive(opt, frames=3, seed=4)
    assert len(resample_spy) == 3  # once per frame, at its end
    for (weights, idx), frame in zip(resample_spy, log, strict=True):
        last = frame["steps"][-1]
        np.testing.assert_allclose(weights, eq2_weights(last["p_err"], lambda_e), rtol=1e-12)
        np.testing.assert_allclose(frame["weights"], weights, rtol=1e-12)
        np.testing.assert_array_equal(frame["seeds"], last["p"][idx])
        assert not np.allclose(last["p_err"], last["e"])  # personal bests' errors, not the last positions'


def test_a_dominant_personal_best_seeds_the_whole_next_frame():
    """Black box: particle 0's first position is by far the best personal best; with Sigma = 0 every
    particle of frame 2 starts exactly there, wherever the swarm went afterwards."""
    n = 8

    def errors(x, frame, k):
        e = np.ones(len(x))
        e[0] = 0.0 if (frame, k) == (0, 0) else (100.0 if frame == 0 else 1.0)
        return e

    opt = ImprovedPSOPF(particles=n, iterations=4, sigma=0.0, lambda_e=50.0, randomisation_probability=0.5)
    _, log = drive(opt, frames=2, seed=1, errors=errors)
    best = log[0]["steps"][0]["x"][0]
    assert not np.array_equal(log[0]["steps"][-1]["x"][0], best)  # particle 0 moved on
    np.testing.assert_array_equal(log[1]["steps"][0]["x"], np.repeat(best[None], n, axis=0))


def test_annealing_temperature_decays_by_alpha_and_restarts_each_frame(monkeypatch):
    temperatures = []
    real = psopf.annealing_acceptance

    def spy(candidate_errors, personal_errors, reference_error, lambda_e, temperature):
        temperatures.append(temperature)
        return real(candidate_errors, personal_errors, reference_error, lambda_e, temperature)

    monkeypatch.setattr(psopf, "annealing_acceptance", spy)
    iterations, frames, t0, alpha = 6, 3, 2.0, 0.5
    drive(ImprovedPSOPF(particles=6, iterations=iterations, initial_temperature=t0, alpha=alpha), frames=frames)
    per_frame = t0 * alpha ** np.arange(1, iterations)  # T_{k+1} = alpha T_k for updates k + 1 = 1 .. K - 1
    np.testing.assert_allclose(temperatures, np.tile(per_frame, frames), rtol=1e-12)


@pytest.mark.parametrize("start", [3, 5])
def test_randomisation_redraws_finger_coordinates_only_from_its_start_iteration(start):
    """Each ask is compared with the pure eq. (3)-(4) step replayed from the generator: the
    coordinates that differ are the eq. (7) redraws."""
    n, iterations, pr = 50, 8, 0.25
    opt = ImprovedPSOPF(particles=n, iterations=iterations, randomisation_probability=pr,
                        randomisation_from_iteration=start)
    env, log = drive(opt, frames=2, seed=3)
    low, high = env.action_space.low, env.action_space.high
    redrawn = []
    for frame in log:
        redrawn.append(0)
        for k, step in enumerate(frame["steps"]):
            if k == 0:
                continue  # iteration 1 evaluates the eq. (5) positions
            r = copy.deepcopy(step["rng_before_ask"])
            x, p, g = step["x_before"], step["p_before"], step["g_before"]
            r1, r2 = np.abs(r.normal(size=x.shape)), np.abs(r.normal(size=x.shape))
            swarm = np.clip(x + (r1 * (p - x) + r2 * (g - x)), low, high)
            changed = step["x"] != swarm
            iteration = k + 1
            if iteration < start:
                assert not changed.any(), f"coordinates redrawn in iteration {iteration} < {start}"
                continue
            assert not changed[:, GLOBAL].any(), "a global DOF was redrawn"
            assert changed[:, FINGERS].any(), f"nothing redrawn in iteration {iteration}"
            redrawn[-1] += int(changed.sum())
            inside = (step["x"] >= low) & (step["x"] <= high)
            assert inside[changed].all()
    per_frame = (iterations - start + 1) * n * len(FINGERS)  # eligible finger coordinates of a frame
    rate = sum(redrawn) / (len(log) * per_frame)
    assert abs(rate - pr) < 4 * np.sqrt(pr * (1 - pr) / (len(log) * per_frame))
    assert opt.randomised_fraction == redrawn[-1] / per_frame  # reported for the last frame


def reference_tracker(n, iterations, sigma, lambda_e, temperature, pr, start, seed, frames):
    """Section 4.3 written out, consuming the generator in the library's order: the asks and estimates.

    ``temperature(t, k)`` is the eq. (6) temperature of update ``k`` (1 .. K - 1) in frame ``t``. Eq. (6)
    uses the library's normalisation ``f = exp(-lambda_e (E - E_ref))`` with ``E_ref`` the frame's best
    error so far (the paper defines ``f`` up to a constant).
    """
    env = AnalyticEnv(frames=frames)
    rng = np.random.default_rng(seed)
    low, high = env.action_space.low, env.action_space.high
    seeds = np.repeat(env.targets[0][None], n, axis=0)
    asks, estimates = [], []
    for t in range(frames):
        x = np.clip(seeds + rng.normal(size=seeds.shape) * sigma, low, high)  # eq. (5)
        e = env.errors(x)
        asks.append(x)
        p, p_err = x.copy(), e.copy()
        g, g_err = x[np.argmin(e)].copy(), float(e.min())
        for k in range(1, iterations):
            r1, r2 = np.abs(rng.normal(size=x.shape)), np.abs(rng.normal(size=x.shape))
            x = np.clip(x + (r1 * (p - x) + r2 * (g - x)), low, high)  # eq. (3)-(4)
            if k + 1 >= start:  # eq. (7)
                mask = rng.random((n, len(FINGERS))) < pr
                drawn = rng.uniform(low[FINGERS], high[FINGERS], size=mask.shape)
                sub = x[:, FINGERS]
                sub[mask] = drawn[mask]
                x[:, FINGERS] = sub
            e = env.errors(x)
            asks.append(x)
            ref = min(g_err, float(e.min()))  # eq. (6)
            with np.errstate(over="ignore"):
                d = np.exp(lambda_e * (e - ref)) - np.exp(lambda_e * (p_err - ref))
                take = rng.random(n) < np.where(d <= 0, 1.0, np.exp(-d / temperature(t, k)))
            p[take], p_err[take] = x[take], e[take]
            if e.min() < g_err:
                g, g_err = x[np.argmin(e)].copy(), float(e.min())
        seeds = p[systematic_indices(eq2_weights(p_err, lambda_e), rng.random())]  # eq. (2), steps 3-4
        estimates.append(g)
        env.step(g)
    return np.concatenate(asks), np.array(estimates)


def test_whole_tracker_matches_a_reference_implementation_of_section_4():
    n, iterations, lambda_e, t0, alpha, pr, seed, frames = 16, 8, 20.0, 1.0, 0.8, 0.1, 8, 3
    opt = ImprovedPSOPF(particles=n, iterations=iterations, lambda_e=lambda_e, initial_temperature=t0, alpha=alpha,
                        randomisation_probability=pr)
    _, log = drive(opt, frames=frames, seed=seed)
    got = np.concatenate([step["x"] for frame in log for step in frame["steps"]])

    def reference(temperature):
        return reference_tracker(n, iterations, DEFAULT_SIGMA, lambda_e, temperature, pr, 3, seed, frames)

    asks, estimates = reference(lambda t, k: t0 * alpha**k)
    assert got.shape == asks.shape
    np.testing.assert_allclose(got, asks, rtol=0, atol=1e-9)
    np.testing.assert_allclose([frame["estimate"] for frame in log], estimates, rtol=0, atol=1e-9)
    # the comparison is sensitive to the annealing schedule: other schedules give other asks
    for wrong in (lambda t, k: t0, lambda t, k: t0 * alpha ** (2 * k), lambda t, k: t0 * alpha ** (k - 1),
                  lambda t, k: t0 * alpha ** (t * (iterations - 1) + k)):
        assert not np.allclose(reference(wrong)[0], asks)
