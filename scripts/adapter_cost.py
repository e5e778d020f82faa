"""Where a library adapter's time per frame goes: the library's own code, the scoring, and ours.

Tracks the first ``--frames`` frames of paper-synthetic at 320x240 with the ray caster (``--threads``
threads) and each ``--methods`` entry, with wall-clock timers around

- the library: pycma's ``CMAEvolutionStrategy`` construction, ``ask`` and ``tell``; nevergrad's
  optimizer construction, ``ask`` and ``tell`` (the outermost call only, so that NGOpt's delegation to
  its sub-optimizer is not counted twice), the parametrisation built each frame included;
- the scoring: ``HandFitEnv.evaluate_terms`` (our checks, the ray caster, the objective);
- ours: the rest of each frame (the adapter, the tracking loop, the step to the next frame), of which
  the single-thread BLAS context (``SerialBLAS``) and nevergrad's global-generator keeping are also
  timed on their own.

    MUJOCO_GL=egl python scripts/adapter_cost.py --methods cma,ng:NGOpt,ng:TwoPointsDE,psopf

prints one line per method and writes nothing.
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import os
import time
from collections import defaultdict

import gymnasium as gym

import hand_fit_env  # noqa: F401  (registers HandFit-v0)
import optimizers
from hand_fit_env.camera import Camera
from hand_fit_env.env import HandFitEnv
from optimizers import common, nevergrad_family

TIMES: dict[str, float] = defaultdict(float)
_DEPTH: dict[str, int] = defaultdict(int)


def _timed(key: str, function):
    """``function`` with its outermost calls' wall time added to ``TIMES[key]``."""

    @functools.wraps(function)
    def wrapper(*args, **kwargs):
        _DEPTH[key] += 1
        start = time.perf_counter()
        try:
            return function(*args, **kwargs)
        finally:
            _DEPTH[key] -= 1
            if _DEPTH[key] == 0:
                TIMES[key] += time.perf_counter() - start

    return wrapper


class _TimedContext:
    def __init__(self, key: str, context) -> None:
        self.key, self.context = key, context

    def __enter__(self):
        start = time.perf_counter()
        value = self.context.__enter__()
        TIMES[self.key] += time.perf_counter() - start
        return value

    def __exit__(self, *exc):
        start = time.perf_counter()
        result = self.context.__exit__(*exc)
        TIMES[self.key] += time.perf_counter() - start
        return result


def install_timers() -> None:
    """Wrap the library entry points, the scoring and our two contexts (see the module docstring)."""
    HandFitEnv.evaluate_terms = _timed("scoring", HandFitEnv.evaluate_terms)
    serial_call = common.SerialBLAS.__call__
    common.SerialBLAS.__call__ = lambda self: _TimedContext("ours: SerialBLAS", serial_call(self))
    kept = nevergrad_family._global_rng_kept
    nevergrad_family._global_rng_kept = lambda: _TimedContext("ours: global generator kept", kept())
    with contextlib.suppress(ImportError):
        import cma

        strategy = cma.CMAEvolutionStrategy
        for name in ("__init__", "ask", "tell"):
            setattr(strategy, name, _timed("library", getattr(strategy, name)))
    with contextlib.suppress(ImportError):
        import nevergrad as ng

        base = ng.optimizers.base.Optimizer
        for name in ("__init__", "ask", "tell"):
            setattr(base, name, _timed("library", getattr(base, name)))
        array = ng.p.Array
        for name in ("__init__", "set_bounds", "set_mutation"):
            setattr(array, name, _timed("library", getattr(array, name)))


def measure(method: str, frames: int, threads: int, budget: int) -> dict[str, float]:
    env = gym.make("HandFit-v0", backend="raycast", threads=threads, camera=Camera().scaled(0.5))
    try:
        hand_fit_env.track(env, optimizers.make(method), budget, seed=0, max_frames=2)  # warm-up
        TIMES.clear()
        start = time.perf_counter()
        result = hand_fit_env.track(env, optimizers.make(method), budget, seed=0, max_frames=frames)
        total = time.perf_counter() - start
    finally:
        env.close()
    per_frame = {key: value / result.num_frames for key, value in TIMES.items()}
    per_frame["total"] = total / result.num_frames
    per_frame["ours"] = per_frame["total"] - per_frame.get("scoring", 0.0) - per_frame.get("library", 0.0)
    return per_frame


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("--methods", default="cma,ng:NGOpt,ng:TwoPointsDE,psopf", help="comma-separated methods")
    parser.add_argument("--frames", type=int, default=10, help="frames tracked per method (after 2 of warm-up)")
    parser.add_argument("--threads", type=int, default=2, help="ray-caster threads")
    parser.add_argument("--evaluations-per-frame", type=int, default=1800, help="budget per frame")
    args = parser.parse_args(argv)
    install_timers()
    print(f"{os.cpu_count()} cores, load {os.getloadavg()[0]:.2f}; paper-synthetic 320x240, raycast "
          f"{args.threads} thread(s), {args.evaluations_per_frame} evaluations per frame, {args.frames} frames; "
          "seconds per frame")
    for method in args.methods.split(","):
        t = measure(method, args.frames, args.threads, args.evaluations_per_frame)
        parts = ", ".join(f"{key} {value:.3f}" for key, value in sorted(t.items()) if key.startswith("ours: "))
        print(f"{method}: total {t['total']:.3f} = scoring {t.get('scoring', 0):.3f} + library "
              f"{t.get('library', 0):.3f} + ours {t['ours']:.3f}" + (f" ({parts})" if parts else ""), flush=True)
    print(f"load average at the end {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
