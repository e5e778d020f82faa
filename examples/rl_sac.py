"""Reinforcement learning on HandFit-v0: Stable-Baselines3's SAC on a cropped observation (docs/rl.md).

Each step is a frame; the action is the pose to commit (rescaled to [-1, 1]); the reward is -E of the
paper's objective. The observation is :class:`hand_fit_env.wrappers.HandCrop`'s 64 x 64 square around the
hand, not the whole frame, so that a replay buffer holds about 17 kB per observation instead of 1.2 MB.

    pip install stable-baselines3        # with PyTorch; not a dependency of hand-fit-env
    MUJOCO_GL=egl python examples/rl_sac.py --steps 300
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np
from gymnasium.wrappers import RescaleAction, TimeLimit

import hand_fit_env
from hand_fit_env.wrappers import HandCrop


def make_env(scale: float, size: int) -> gym.Env:
    """HandFit-v0 on the ray caster at ``scale`` of 640 x 480, actions in [-1, 1], a ``size``-pixel crop, and
    episodes of at most 50 frames (a TimeLimit: truncated, not terminated, as Gymnasium means it)."""
    env = gym.make("HandFit-v0", backend="raycast", camera=hand_fit_env.Camera().scaled(scale))
    return TimeLimit(HandCrop(RescaleAction(env, -1.0, 1.0), size=size), max_episode_steps=50)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("--steps", type=int, default=300, help="environment steps to learn from")
    parser.add_argument("--scale", type=float, default=0.25, help="image scale (0.25: 160 x 120)")
    parser.add_argument("--size", type=int, default=64, help="side of the cropped depth, pixels")
    parser.add_argument("--seed", type=int, default=0, help="seed of the agent and the environment")
    args = parser.parse_args()

    from stable_baselines3 import SAC

    env = make_env(args.scale, args.size)
    entry = sum(int(np.prod(space.shape)) * space.dtype.itemsize for space in env.observation_space.spaces.values())
    start = time.perf_counter()
    model = SAC("MultiInputPolicy", env, learning_starts=min(100, args.steps), buffer_size=10_000, seed=args.seed,
                verbose=0)
    model.learn(total_timesteps=args.steps)
    seconds = time.perf_counter() - start
    obs, info = env.reset(seed=args.seed)
    action, _ = model.predict(obs, deterministic=True)
    _, reward, *_ = env.step(action)
    env.close()
    print(f"{args.steps} steps in {seconds:.0f} s; observation {entry} bytes (the replay buffer keeps it twice "
          f"per step); reward of the learnt policy's first step: {reward:.3f}")


if __name__ == "__main__":
    main()
