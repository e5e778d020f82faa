import importlib.util
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from helpers import AnalyticEnv  # noqa: E402

import hand_fit_env
import optimizers

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "random_search.py"
WRITING = ROOT / "examples" / "writing_an_optimizer.py"


def test_the_documented_optimizer_is_the_example_and_tracks():
    source = WRITING.read_text()
    assert f"```python\n{source}```" in (ROOT / "docs" / "optimizers.md").read_text()  # docs show this file
    assert len(source.splitlines()) <= 30
    namespace: dict = {}
    exec(compile(source, str(WRITING), "exec"), namespace)  # noqa: S102  (our own example file)
    env = AnalyticEnv(frames=3)
    result = hand_fit_env.track(env, namespace["HillClimber"](), evaluations_per_frame=250, seed=0)
    np.testing.assert_array_equal(result.evaluations, [250] * 3)  # 12 batches of 20 and one of 10
    targets = env.targets
    standing_still = np.sum(((targets[1:] - targets[:-1]) / 10) ** 2, axis=1)  # committing the last target
    assert result.matching_error[1:].mean() < standing_still.mean()  # it does climb


@pytest.fixture(scope="module")
def random_search():
    spec = importlib.util.spec_from_file_location("random_search", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    source = EXAMPLE.read_text()
    assert "optimizers." not in source.replace("optimizers.register", "").replace("optimizers.track", "").replace(
        "optimizers.make", ""
    ).replace("hand_fit_env.optimizers", "")  # only the public names
    if "random-search" not in optimizers.available():
        optimizers.register("random-search", module.RandomSearch)
    return module


def test_third_party_optimizer_runs_under_track(random_search):
    env = AnalyticEnv(frames=4)
    result = hand_fit_env.track(env, optimizers.make("random-search", batch=50), evaluations_per_frame=300, seed=0)
    np.testing.assert_array_equal(result.evaluations, [300] * 4)
    assert result.method == "random-search" and result.params["batch"] == 50


def test_third_party_optimizer_on_the_real_environment(random_search):
    env = gym.make("HandFit-v0", camera=hand_fit_env.Camera().scaled(0.25))
    try:
        result = hand_fit_env.track(env, optimizers.make("random-search", batch=40), evaluations_per_frame=120,
                                  seed=0, max_frames=2)
    finally:
        env.close()
    assert result.num_frames == 2 and result.sequence == "paper-synthetic"
    assert np.all(np.isfinite(result.matching_error)) and result.joint_angle_error_deg.shape == (2,)


def test_the_rl_example_s_environment_is_the_documented_one():
    spec = importlib.util.spec_from_file_location("rl_sac", ROOT / "examples" / "rl_sac.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)  # importing it needs no stable-baselines3
    env = module.make_env(0.25, 64)
    try:
        from gymnasium.utils.env_checker import check_env

        check_env(env, skip_render_check=True)
        obs, _ = env.reset(seed=0)
        assert obs["depth"].shape == (64, 64) and env.action_space.low.min() == -1.0
        assert sum(v.nbytes for v in obs.values()) == 16_608  # the bytes docs/rl.md gives
    finally:
        env.close()


@pytest.mark.slow
def test_the_rl_example_learns_with_stable_baselines3_where_it_is_installed():
    pytest.importorskip("stable_baselines3", reason="an optional tool of the RL example, not a dependency")
    import subprocess
    import sys

    done = subprocess.run([sys.executable, str(ROOT / "examples" / "rl_sac.py"), "--steps", "40"],
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert "40 steps in" in done.stdout and "observation 16608 bytes" in done.stdout
