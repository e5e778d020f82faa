"""``python scripts/tracking_speed.py``: frames/s of psopf, psopf-map and psopf-map without its prior
(``prior_weight=0``), ray caster, 1800 evaluations per frame, 30 frames of paper-synthetic, at 320x240 and
640x480; three interleaved rounds (seeds 0-2), medians, and CPU time per frame (the fairer figure on a loaded
machine), with the load average."""
import os
import time

import gymnasium as gym
import numpy as np

import hand_fit_env
import optimizers

METHODS = {"psopf": {}, "psopf-map": {}, "psopf-map(prior_weight=0)": {"prior_weight": 0.0}}
results: dict[tuple[float, str], list[tuple[float, float]]] = {}
for scale in (0.5, 1.0):
    env = gym.make("HandFit-v0", sequence="paper-synthetic", backend="raycast",
                   camera=hand_fit_env.Camera().scaled(scale))
    try:
        hand_fit_env.track(env, optimizers.make("psopf"), 1800, seed=0, max_frames=3)  # kernels loaded, threads up
        for seed in range(3):
            for name, params in METHODS.items():
                method = optimizers.make(name.split("(")[0], **params)
                wall, cpu = time.perf_counter(), time.process_time()
                run = hand_fit_env.track(env, method, 1800, seed=seed, max_frames=30)
                results.setdefault((scale, name), []).append(
                    (run.num_frames / (time.perf_counter() - wall), (time.process_time() - cpu) / run.num_frames))
    finally:
        env.close()
for (scale, name), runs in results.items():
    rates, cpu = [r for r, _ in runs], [c for _, c in runs]
    print(f"{int(640 * scale)}x{int(480 * scale)} {name}: {np.median(rates):.1f} frames/s (runs "
          f"{', '.join(f'{r:.1f}' for r in rates)}), CPU {1e3 * np.median(cpu):.1f} ms/frame")
print("load average", ", ".join(f"{v:.2f}" for v in os.getloadavg()))
