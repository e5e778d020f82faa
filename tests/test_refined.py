"""psopf-refine (ours): budget, determinism, the elite particles, and what the refinement adds (analytic objective)."""


import numpy as np
import pytest
from helpers import DIM, AnalyticEnv  # noqa: E402

import optimizers
from hand_fit_env import track
from optimizers import RefinedPSOPF


def run(budget=600, seed=0, frames=4, **params):
    env = AnalyticEnv(frames=frames)
    result = track(env, optimizers.make("psopf-refine", **params), evaluations_per_frame=budget, seed=seed)
    return env, result


@pytest.mark.parametrize("budget", [60, 61, 300, 317, 600, 1800])
def test_every_frame_spends_exactly_the_budget(budget):
    env, result = run(budget=budget, frames=3)
    assert np.all(result.evaluations == budget), result.evaluations  # whatever the split, nothing is left over
    assert sum(len(p) for p in env.evaluated) == 3 * budget


def test_the_same_seed_gives_the_same_run_and_another_seed_another():
    (env_a, a), (env_b, b), (env_c, _) = run(seed=4), run(seed=4), run(seed=5)
    np.testing.assert_array_equal(a.estimates, b.estimates)
    np.testing.assert_array_equal(np.concatenate(env_a.evaluated), np.concatenate(env_b.evaluated))
    assert not np.array_equal(np.concatenate(env_a.evaluated), np.concatenate(env_c.evaluated))


def test_the_swarm_share_sizes_the_swarm_and_the_rest_refines():
    env, _ = run(budget=600, frames=1, swarm_share=0.5)
    sizes = [len(p) for p in env.evaluated]
    assert sizes[:5] == [60] * 5  # 300 evaluations of swarm: 5 iterations of 60
    assert sizes[5] == 2 * DIM and sizes[6] == 2  # then probes of every DOF and the two combined moves
    assert sum(sizes) == 600


def test_the_elite_particles_start_at_the_previous_estimate_and_its_extrapolation():
    env = AnalyticEnv(frames=3)
    optimizer = optimizers.make("psopf-refine")
    estimates = []
    original = optimizer.estimate

    def remember():
        estimates.append(original())
        return estimates[-1]

    optimizer.estimate = remember
    track(env, optimizer, evaluations_per_frame=300, seed=2)
    firsts = [k for k, p in enumerate(env.evaluated) if k == 0 or len(env.evaluated[k - 1]) != 60 and len(p) == 60]
    # the first ask of frames 2 and 3: their row 0 is the estimate committed for the frame before
    starts = [env.evaluated[k] for k in firsts]
    np.testing.assert_array_equal(starts[1][0], estimates[0])
    np.testing.assert_array_equal(starts[2][0], estimates[1])
    # and row 1 at the constant-velocity extrapolation (frame 1: no motion yet, the initial pose itself)
    np.testing.assert_array_equal(starts[1][1], np.clip(2 * estimates[0] - env.targets[0], -50, 50))
    np.testing.assert_array_equal(starts[2][1], np.clip(2 * estimates[1] - estimates[0], -50, 50))
    without = AnalyticEnv(frames=3)
    track(without, optimizers.make("psopf-refine", elitism=False, velocity_elite=False), evaluations_per_frame=300,
          seed=2)
    assert not np.array_equal(without.evaluated[5][0], estimates[0])
    assert not np.array_equal(without.evaluated[5][1], starts[1][1])


def test_the_refinement_finds_lower_errors_than_the_swarm_alone_at_the_same_budget():
    errors = {}
    for name, params in (("swarm only", {"swarm_share": 1.0}), ("refined", {})):
        _, result = run(budget=600, frames=6, **params)
        errors[name] = result.matching_error.mean()
    assert errors["refined"] < 0.5 * errors["swarm only"], errors


def test_bad_parameters_are_refused():
    for params in ({"swarm_share": 0.0}, {"swarm_share": 1.5}, {"initial_step": 0.0}, {"iterations": 10}):
        with pytest.raises(ValueError):
            RefinedPSOPF(**params)


@pytest.mark.parametrize("particles", [1, 2])
def test_small_swarms_hold_what_elites_fit(particles):
    env = AnalyticEnv(frames=3)
    result = track(env, optimizers.make("psopf-refine", particles=particles), evaluations_per_frame=120, seed=0)
    assert np.all(result.evaluations == 120)


# ----------------------------------------------------------------------------------------------- psopf-es
def run_es(budget=600, seed=0, frames=4, **params):
    env = AnalyticEnv(frames=frames)
    result = track(env, optimizers.make("psopf-es", **params), evaluations_per_frame=budget, seed=seed)
    return env, result


@pytest.mark.parametrize("budget", [60, 61, 300, 317, 1800])
def test_psopf_es_spends_exactly_the_budget_in_generations_of_popsize(budget):
    env, result = run_es(budget=budget, frames=3, popsize=12)  # 12: not the polish's 2 x 8 probes
    assert np.all(result.evaluations == budget) and sum(len(p) for p in env.evaluated) == 3 * budget
    if budget >= 300:
        sizes = [len(p) for p in env.evaluated[: len(env.evaluated) // 3]]
        swarm = int(budget * 0.4) // 60
        strategy = sizes[swarm:sizes.index(2 * DIM, swarm)]
        assert sizes[:swarm] == [60] * swarm and set(strategy) == {12}  # the swarm, whole generations, then
        polish = sum(sizes[swarm + len(strategy):])  # it starts once a quarter is left: up to 11 fewer
        assert int(0.25 * budget) - 11 <= polish <= int(0.25 * budget)


def test_psopf_es_is_deterministic_and_its_strategy_beats_the_swarm_alone():
    (_, a), (_, b) = run_es(seed=3), run_es(seed=3)
    np.testing.assert_array_equal(a.estimates, b.estimates)
    _, es = run_es(budget=600, frames=6, polish_share=0.0)  # the strategy alone after the swarm, no polish
    _, swarm_alone = run(budget=600, frames=6, swarm_share=1.0)
    assert es.matching_error.mean() < 0.5 * swarm_alone.matching_error.mean()


def test_psopf_es_refuses_bad_parameters():
    from optimizers import ESRefinedPSOPF

    for params in ({"popsize": 3}, {"es_step": 0.0}, {"swarm_share": 0.0}, {"iterations": 10}, {"polish_share": 1.0},
                   {"swarm_share": 0.8, "polish_share": 0.3}):
        with pytest.raises(ValueError):
            ESRefinedPSOPF(**params)


def test_psopf_es_polish_settles_a_smooth_error_closer_than_the_strategy_alone():
    _, without = run_es(budget=600, frames=6, polish_share=0.0)
    _, polished = run_es(budget=600, frames=6)
    assert polished.matching_error.mean() < without.matching_error.mean()


@pytest.mark.parametrize("asks_before", [1, 3, 6, 14])  # the swarm, the strategy, the strategy, the polish
def test_psopf_es_pickled_in_any_phase_continues_identically(asks_before):
    import pickle

    from optimizers import SearchSpace

    space = SearchSpace.box(np.full(DIM, -50.0), np.full(DIM, 50.0), finger_dofs=range(2, DIM))
    target = np.linspace(-20.0, 20.0, DIM)

    def score(poses):
        return np.sum(((poses - target) / 10.0) ** 2, axis=1)

    optimizer = optimizers.make("psopf-es")
    optimizer.start(space, np.zeros(DIM), 300, np.random.default_rng(0))  # 2 swarm iterations, then 180
    optimizer.begin_frame()
    for _ in range(asks_before):
        optimizer.tell(score(optimizer.ask()))
    copy = pickle.loads(pickle.dumps(optimizer))
    while not optimizer.frame_done():
        asked, asked_copy = optimizer.ask(), copy.ask()
        np.testing.assert_array_equal(asked_copy, asked)
        optimizer.tell(score(asked))
        copy.tell(score(asked_copy))
    assert copy.frame_done()
    np.testing.assert_array_equal(copy.estimate(), optimizer.estimate())
