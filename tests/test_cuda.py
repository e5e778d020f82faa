"""The ray caster's CUDA path (``device="cuda"``) against the CPU ray caster, under numba's CUDA simulator.

The simulator runs the CUDA kernels on the CPU as Python (``NUMBA_ENABLE_CUDASIM=1``, read when numba is
imported), so each check runs in a child process of its own, on small images and few hypotheses. Bounds: the
same pixels drawn, depth within 1e-3 mm (the entry tests are the CPU kernels' own, the simulator computes their
square roots in float64), the pixel counts exact, the residual within 1e-6 of its size (the device sums each
drawn pixel's change from the frame's "nothing drawn" total).
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from hand_fit_env.render import check_renderer_options

ROOT = Path(__file__).resolve().parents[1]


def run_simulated(code: str, timeout: float = 600.0) -> str:
    """``code`` run by a child Python with the CUDA simulator on; its output (a failure shows its stderr)."""
    env = dict(os.environ, NUMBA_ENABLE_CUDASIM="1", MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    done = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=timeout)
    assert done.returncode == 0, done.stderr[-3000:]
    return done.stdout


SETUP = """
    import numpy as np
    from hand_fit_env import Camera, HandModel
    from hand_fit_env.objective import pixel_sums, unknown_pixels
    from hand_fit_env.render import make_renderer
    from hand_fit_env.sequences import SyntheticSequence

    hand = HandModel()
    camera = Camera().scaled(0.1)  # 64 x 48
    cpu = make_renderer(hand, camera, "raycast", threads=1)
    gpu = make_renderer(hand, camera, "raycast", threads=1, device="cuda")
    truth = SyntheticSequence.paper(hand).ground_truth[60]
    rng = np.random.default_rng(5)
    batch = np.clip(truth + rng.normal(0, 4, (5, hand.dim)), hand.lower, hand.upper)
    batch[0] = truth
    batch[1, hand.index("global_tx")] += 900.0  # out of view: draws nothing
"""


@pytest.mark.slow
def test_the_simulated_device_draws_what_the_cpu_draws():
    out = run_simulated(SETUP + """
    assert type(gpu).__name__ == "CudaRaycastRenderer"
    a, b = cpu.render(batch), gpu.render(batch)
    assert a.shape == b.shape == (5, 48, 64) and not (a[1] > 0).any() and (a[0] > 0).sum() > 100
    assert np.array_equal(a > 0, b > 0)
    assert np.abs(a - b).max() < 1e-3
    region = camera.region_around(a[0] > 0, 3)
    c, d = cpu.render(batch, region), gpu.render(batch, region)
    assert c.shape == d.shape == (5, region.height, region.width) and np.abs(c - d).max() < 1e-3
    print("ok", int((a > 0).sum()))
    """)
    assert out.startswith("ok")


@pytest.mark.slow
def test_the_simulated_device_reduces_the_objectives_sums_as_the_cpu():
    out = run_simulated(SETUP + """
    observed = cpu.render(truth[None])[0]
    observed[observed > 0] += rng.normal(0, 2, int((observed > 0).sum())).astype(np.float32)
    observed[rng.random(observed.shape) < 0.05] = 0.0  # holes
    rows = np.flatnonzero((observed > 0).any(axis=1))
    strip = (observed > 0) & (np.arange(48)[:, None] > np.percentile(rows, 70))
    for rim, one_sided in ((0, None), (2, None), (0, strip), (1, strip)):
        unknown = unknown_pixels(observed, rim)
        want = cpu.pixel_sums(batch, cpu.observe(observed, 40.0, unknown, one_sided))
        got = gpu.pixel_sums(batch, gpu.observe(observed, 40.0, unknown, one_sided))
        for name in ("union", "observed", "rendered", "missed", "extra"):
            assert np.array_equal(getattr(got, name), getattr(want, name)), (rim, name)
        assert np.allclose(got.depth_residual, want.depth_residual, rtol=1e-6, atol=1e-3), rim
        images = pixel_sums(observed, cpu.render(batch), 40.0, unknown, one_sided)
        assert np.array_equal(got.rendered, images.rendered)
    assert strip.any() and want.rendered[1] == 0 and want.missed[1] == want.observed[1]
    print("ok")
    """)
    assert out.startswith("ok")


@pytest.mark.slow
def test_an_environment_scores_on_the_simulated_device_as_on_the_cpu():
    out = run_simulated("""
    import gymnasium as gym
    import numpy as np
    import hand_fit_env

    kwargs = dict(sequence="paper-synthetic+arm", backend="raycast", camera=hand_fit_env.Camera().scaled(0.1))
    with gym.make("HandFit-v0", **kwargs) as cpu, gym.make("HandFit-v0", device="cuda", **kwargs) as gpu:
        cpu.reset(seed=0)
        gpu.reset(seed=0)
        truth = cpu.unwrapped.sequence.ground_truth
        poses = np.stack([truth[0], truth[1], np.clip(truth[0] + 3.0, cpu.unwrapped.model.lower,
                                                       cpu.unwrapped.model.upper)])
        a, b = cpu.unwrapped.evaluate(poses), gpu.unwrapped.evaluate(poses)
        assert np.allclose(a, b, rtol=1e-6, atol=1e-6), (a, b)
        _, ra, *_ = cpu.step(truth[0])
        _, rb, *_ = gpu.step(truth[0])
        assert abs(ra - rb) < 1e-6
    print("ok")
    """)
    assert out.startswith("ok")


def test_the_device_is_checked_before_anything_is_made():
    with pytest.raises(ValueError, match="unknown device 'gpu'; available: cpu, cuda"):
        check_renderer_options("raycast", None, None, "gpu")
    with pytest.raises(ValueError, match="device='cuda' applies to the 'raycast' backend, not 'egl'"):
        check_renderer_options("egl", None, None, "cuda")
    check_renderer_options("raycast", None, 2, "cuda")


def test_without_a_gpu_or_the_simulator_the_error_says_what_is_needed():
    code = """
    from hand_fit_env import HandModel
    from hand_fit_env.render import RendererError, make_renderer
    try:
        make_renderer(HandModel(), backend="raycast", device="cuda")
    except RendererError as exc:
        print(exc)
    """
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_ENABLE_CUDASIM"}
    done = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert "no CUDA device is available" in done.stdout and "NUMBA_ENABLE_CUDASIM=1" in done.stdout
