"""Vector envs, wrappers, lifecycle, pickling, determinism, threads, and the GL-less error."""

import multiprocessing
import os
import pickle
import subprocess
import sys
import threading
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.wrappers import FlattenObservation, RecordEpisodeStatistics, TimeLimit
from helpers import SMALL

import hand_fit_env  # noqa: F401
import optimizers
from hand_fit_env.render import RendererError

ROOT = Path(__file__).resolve().parents[1]
KW = {"sequence": "paper-synthetic-noisy", "camera": SMALL, "tessellation": (12, 6)}
OFFSETS = np.linspace(-2.0, 2.0, 26)


def actions_for(hand, steps: int) -> list[np.ndarray]:
    """Ground truth moved by fixed offsets: deterministic actions that score E > 0."""
    return [np.clip(hand.sequence.ground_truth[t] + OFFSETS, hand.model.lower, hand.model.upper) for t in range(steps)]


def single_env_rollout(seed: int, steps: int = 3):
    env = gym.make("HandFit-v0", **KW)
    try:
        obs, _ = env.reset(seed=seed)
        depths, rewards = [obs["depth"]], []
        for action in actions_for(env.unwrapped, steps):
            obs, reward, *_ = env.step(action)
            depths.append(obs["depth"])
            rewards.append(reward)
        return np.stack(depths), np.array(rewards)
    finally:
        env.close()


def vector_rollout(envs, steps: int = 3):
    obs, _ = envs.reset(seed=[10, 11])
    template = gym.make("HandFit-v0", **KW)
    actions = actions_for(template.unwrapped, steps)
    template.close()
    depths, rewards = [obs["depth"]], []
    for action in actions:
        obs, reward, *_ = envs.step(np.stack([action, action]))
        depths.append(obs["depth"])
        rewards.append(reward)
    envs.close()
    return np.stack(depths, axis=1), np.stack(rewards, axis=1)  # (num_envs, steps + 1, H, W), (num_envs, steps)


@pytest.fixture(scope="module")
def single_rollouts():
    return [single_env_rollout(seed) for seed in (10, 11)]


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["sync", "async"])
def test_vector_envs_match_single_envs_bit_for_bit(mode, single_rollouts):
    # this test process already has EGL contexts, so async workers must be spawned (see test below)
    vector_kwargs = {"context": "spawn"} if mode == "async" else {}
    envs = gym.make_vec("HandFit-v0", num_envs=2, vectorization_mode=mode, vector_kwargs=vector_kwargs, **KW)
    depths, rewards = vector_rollout(envs)
    for i, (single_depths, single_rewards) in enumerate(single_rollouts):
        np.testing.assert_array_equal(depths[i], single_depths)
        np.testing.assert_array_equal(rewards[i], single_rewards)
    assert not np.array_equal(depths[0], depths[1])  # the two seeds got different noise


def test_forking_after_egl_started_raises_instead_of_hanging():
    warm = gym.make("HandFit-v0", camera=SMALL)
    warm.reset(seed=0)  # make sure this process has an EGL context
    warm.close()

    def child(queue):
        env = gym.make("HandFit-v0", camera=SMALL)
        try:
            env.reset(seed=0)
            queue.put("no error")
        except RendererError as exc:
            queue.put(str(exc))

    context = multiprocessing.get_context("fork")
    queue = context.Queue()
    process = context.Process(target=child, args=(queue,))
    process.start()
    message = queue.get(timeout=60)
    process.join(timeout=60)
    assert "forked" in message and "spawn" in message


def test_common_wrappers_work():
    env = RecordEpisodeStatistics(TimeLimit(gym.make("HandFit-v0", camera=SMALL), max_episode_steps=3))
    obs, info = env.reset(seed=0)
    truth = env.unwrapped.sequence.ground_truth
    total = 0.0
    for t in range(3):
        obs, reward, terminated, truncated, info = env.step(truth[t])
        total += reward
    assert truncated and not terminated
    assert info["episode"]["l"] == 3 and info["episode"]["r"] == pytest.approx(total) and total < 0
    env.close()

    flat = FlattenObservation(gym.make("HandFit-v0", camera=SMALL))
    obs, _ = flat.reset(seed=0)
    assert obs.shape == (120 * 160 + 26,) and flat.observation_space.contains(obs)
    obs, *_ = flat.step(truth[0])
    assert flat.observation_space.contains(obs)
    flat.close()


def test_close_is_idempotent_and_a_closed_env_says_so():
    env = gym.make("HandFit-v0", camera=SMALL)
    obs, info = env.reset(seed=0)
    env.close()
    env.close()
    hand = env.unwrapped
    for call in (lambda: hand.reset(seed=0), lambda: hand.step(info["initial_pose"]),
                 lambda: hand.evaluate(info["initial_pose"][None]), lambda: hand.render_pose(info["initial_pose"]),
                 lambda: hand.observed_frame(0)):
        with pytest.raises(RuntimeError, match="closed"):
            call()


def _rss_mb() -> float:
    return int(Path("/proc/self/statm").read_text().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


@pytest.mark.slow
def test_creating_and_closing_200_envs_does_not_leak():
    def cycle():
        env = gym.make("HandFit-v0", camera=SMALL, tessellation=(12, 6))
        _, info = env.reset(seed=0)
        env.unwrapped.evaluate(info["initial_pose"][None])
        env.close()

    for _ in range(10):  # warm-up: allocator pools, imports, driver caches
        cycle()
    rss, fds = _rss_mb(), len(os.listdir("/proc/self/fd"))
    for _ in range(200):
        cycle()
    grown_mb, grown_fds = _rss_mb() - rss, len(os.listdir("/proc/self/fd")) - fds
    print(f"200 envs: RSS grew {grown_mb:.1f} MB, file descriptors {grown_fds:+d}")
    assert grown_mb < 64, f"RSS grew by {grown_mb:.0f} MB over 200 envs"
    assert grown_fds <= 2, f"{grown_fds} file descriptors leaked over 200 envs"


def test_pickled_env_continues_the_episode_identically():
    env = gym.make("HandFit-v0", **KW)
    env.reset(seed=3)
    hand = env.unwrapped
    actions = actions_for(hand, 3)
    env.step(actions[0])
    hand.evaluate(actions[1][None])
    clone = pickle.loads(pickle.dumps(env))
    # what travels: constructor arguments (EzPickle), the spec, the episode state, the generator; no GL resources
    assert set(hand.__getstate__()) == {"_ezpickle_args", "_ezpickle_kwargs", "spec", "episode", "np_random"}
    assert clone.unwrapped.evaluations == hand.evaluations == {"frame": 1, "total": 1}
    for action in actions[1:]:
        a, b = env.step(action), clone.step(action)
        np.testing.assert_array_equal(a[0]["depth"], b[0]["depth"])
        assert a[1:4] == b[1:4]
    assert clone.unwrapped.np_random.random() == hand.np_random.random()
    env.close()
    clone.close()
    fresh = pickle.loads(pickle.dumps(gym.make("HandFit-v0", camera=SMALL)))  # never reset: still needs reset
    with pytest.raises(RuntimeError, match="reset"):
        fresh.unwrapped.evaluate(np.zeros((1, 26)))
    fresh.close()


def test_tracking_is_bit_identical_across_runs_and_processes(tmp_path):
    script = (
        "import sys, gymnasium as gym, hand_fit_env, optimizers\n"
        "from hand_fit_env import Camera\n"
        "env = gym.make('HandFit-v0', sequence='paper-synthetic-noisy', camera=Camera().scaled(0.25),"
        " tessellation=(12, 6))\n"
        "r = hand_fit_env.track(env, optimizers.make('psopf'), 120, seed=4, max_frames=2)\n"
        "r.save(sys.argv[1], timing=False)\n"
    )
    paths = [tmp_path / f"run{k}.npz" for k in range(2)]
    for path in paths:
        subprocess.run([sys.executable, "-c", script, str(path)], check=True, timeout=120, cwd=ROOT,
                       env={**os.environ, "MUJOCO_GL": "egl", "PYTHONPATH": str(ROOT)})
    env = gym.make("HandFit-v0", **KW)
    here = hand_fit_env.track(env, optimizers.make("psopf"), 120, seed=4, max_frames=2)
    env.close()
    here.save(tmp_path / "here.npz", timing=False)
    assert paths[0].read_bytes() == paths[1].read_bytes() == (tmp_path / "here.npz").read_bytes()
    other_seed = hand_fit_env.track(gym.make("HandFit-v0", **KW), optimizers.make("psopf"), 120, seed=5, max_frames=2)
    assert not np.array_equal(other_seed.estimates, here.estimates)


def test_an_env_is_bound_to_the_thread_that_first_renders():
    env = gym.make("HandFit-v0", camera=SMALL)
    _, info = env.reset(seed=0)
    hand = env.unwrapped
    before = hand.evaluations
    errors = []

    def misuse():
        try:
            hand.evaluate(info["initial_pose"][None])
        except RuntimeError as exc:
            errors.append(str(exc))

    worker = threading.Thread(target=misuse)
    worker.start()
    worker.join(timeout=60)
    assert len(errors) == 1 and "thread" in errors[0] and "one per thread" in errors[0]
    assert hand.evaluations == before  # nothing counted for the refused call
    assert hand.evaluate(info["initial_pose"][None]).shape == (1,)  # the owner thread still works
    env.close()


def test_one_env_per_thread_works_concurrently():
    results = {}

    def run(seed):
        env = gym.make("HandFit-v0", **KW)
        _, info = env.reset(seed=seed)
        poses = info["initial_pose"] + np.outer(np.linspace(0, 3, 16), np.ones(26))
        results[seed] = env.unwrapped.evaluate(np.clip(poses, env.unwrapped.model.lower, env.unwrapped.model.upper))
        env.close()

    threads = [threading.Thread(target=run, args=(s,)) for s in (0, 1)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=120)
    alone = dict(results)
    results.clear()
    run(0)
    np.testing.assert_array_equal(alone[0], results[0])
    assert not np.array_equal(alone[0], alone[1])


def test_without_egl_the_error_names_mujoco_gl_and_the_packages():
    script = (
        "import gymnasium as gym, hand_fit_env\n"
        "from hand_fit_env import Camera\n"
        "env = gym.make('HandFit-v0', camera=Camera().scaled(0.25))\n"
        "env.reset(seed=0)\n"
    )
    for extra in ({"MUJOCO_GL": "egl", "__EGL_VENDOR_LIBRARY_FILENAMES": "/nonexistent/egl_vendor.json"},
                  {"MUJOCO_GL": "glfw"}):
        run = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120, cwd=ROOT,
                             env={**os.environ, "PYTHONPATH": str(ROOT), **extra})
        assert run.returncode != 0
        last = run.stderr.strip().splitlines()[-1]
        assert last.startswith("hand_fit_env.render.base.RendererError"), run.stderr[-2000:]
        assert "MUJOCO_GL" in last and "libegl1" in last and "libgl1-mesa-dri" in last
