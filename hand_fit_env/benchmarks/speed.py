"""Throughput of the batched objective, measured for ``hand-fit speed``.

Measures, in one process on this machine:

1. ``evaluate()`` of each renderer backend (``--backends``; EGL, MuJoCo Warp and the ray
   caster where installed; the ray caster with each of ``--threads``) against the naive
   reference (:mod:`hand_fit_env.benchmarks.naive`: one ``mujoco.Renderer``, one pose at a
   time, MuJoCo's default visual quality, only the region of interest around the observed
   hand, as EGL renders it), interleaved: each repetition times the naive loop on
   ``--naive-poses`` hypotheses, then back-to-back ``evaluate()`` calls on a batch of ``--batch``
   for at least ``--min-seconds``; the
   hypotheses are scattered (5 mm, 3 degrees) around the ground truth of a
   paper-synthetic frame. Reported: the medians of each rate and of the per-repetition ratio.
2. Tracking frames/s: PSOPF at ``--evaluations-per-frame`` on the first ``--track-frames``
   frames of paper-synthetic, ``--repeats`` runs on one environment (each from frame 0 with the same
   seed; the first also pays the backend's start: its threads, the first calls), reported as the median
   run and each run's rate.
3. Memory: resident memory before and after 10,000 further evaluations, and the process's
   peak resident memory (which includes the naive renderer).
4. What is counted: the ray caster's ray tests and summed pixels per hypothesis over the timed calls
   (exact counts, not timings), beside the frame's pixels and the naive loop's rendered region, and from
   them pixel tests per second per thread (docs/raycast.md, "What a hypothesis costs").
"""

from __future__ import annotations

import os
import resource
import time
from pathlib import Path

import numpy as np

import optimizers
from hand_fit_env.benchmarks.naive import NaiveEvaluator
from hand_fit_env.evaluation import DEFAULT_ROI_MARGIN_PX
from hand_fit_env.settings import CLI_DEFAULTS, EnvSettings
from hand_fit_env.tracking import track


def _rss_mb() -> float:
    return int(Path("/proc/self/statm").read_text().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def _scattered(base, batch: int, seed: int) -> np.ndarray:
    truth = base.sequence.ground_truth[base.frame_index]
    sigma = np.where(np.isin(np.arange(base.model.dim), base.model.translation_dofs), 5.0, 3.0)
    rng = np.random.default_rng(seed)
    return np.clip(truth + rng.normal(size=(batch, base.model.dim)) * sigma, base.model.lower, base.model.upper)


def _steady_rate(base, poses: np.ndarray, min_seconds: float) -> float:
    """Evaluations/s of back-to-back ``evaluate(poses)`` calls for at least ``min_seconds`` (one call at
    least), as a search method makes them: a single short call after other work would also time the
    wake-up of the backend's idle threads."""
    calls, start = 0, time.perf_counter()
    while True:
        base.evaluate(poses)
        calls += 1
        elapsed = time.perf_counter() - start
        if elapsed >= min_seconds:
            return calls * poses.shape[0] / elapsed


def _tracking_rates(settings: EnvSettings, runs: int, evaluations_per_frame: int, frames: int,
                    seed: int) -> list[float]:
    """Frames/s of ``runs`` psopf tracking runs of the first ``frames`` frames, one after another on one
    environment of ``settings`` (each from frame 0 with ``seed``)."""
    env = _open_env(settings, 0, seed)
    try:
        rates = []
        for _ in range(runs):
            start = time.perf_counter()
            result = track(env, optimizers.make("psopf"), evaluations_per_frame, seed=seed,
                                      max_frames=frames)
            rates.append(result.num_frames / (time.perf_counter() - start))
        return rates
    finally:
        env.close()


def _open_env(settings: EnvSettings, frame: int, seed: int):
    """The environment of ``settings`` at ``frame`` of its sequence (stepped there with the ground truth)."""
    env = settings.make_env()
    env.reset(seed=seed)
    base = env.unwrapped
    for _ in range(frame):
        base.step(base.sequence.ground_truth[base.frame_index])
    return env


def _work_per_hypothesis(names: list[str], setups: list[EnvSettings], envs: dict, before: dict) -> dict[str, float]:
    """``<setup>_ray_tests_per_hypothesis`` and ``<setup>_pixels_summed_per_hypothesis`` of the ray caster's
    setups with one evaluation process (counted in this process only), since the counts ``before``."""
    out = {}
    for name, setup in zip(names, setups, strict=True):
        start, end = before[name], envs[name].unwrapped.renderer_work_counts
        if start is None or end is None or setup.eval_workers != 1:
            continue
        hypotheses = end["hypotheses"] - start["hypotheses"]
        if "pixels_cast" in end:  # the device path counts the pixels it casts
            out[f"{name}_pixels_cast_per_hypothesis"] = (end["pixels_cast"] - start["pixels_cast"]) / hypotheses
            continue
        out[f"{name}_ray_tests_per_hypothesis"] = (end["ray_tests"] - start["ray_tests"]) / hypotheses
        out[f"{name}_pixels_summed_per_hypothesis"] = (end["pixels_summed"] - start["pixels_summed"]) / hypotheses
    return out


def _setups(settings: EnvSettings, backends: tuple[str, ...], eval_workers: tuple[int, ...],
            threads: tuple[int, ...]) -> tuple[list[EnvSettings], list[str]]:
    """The settings of each (backend, evaluation workers, raycast threads) setup and their names
    (``"<backend>x<workers>"``, raycast ``"raycastx<workers>t<threads>"``, the device path ``"raycast-cudax1"``)."""
    setups = [settings.replace(backend=backend.removesuffix("-cuda"), eval_workers=workers,
                               threads=count if backend == "raycast" else None,
                               tessellation=settings.tessellation if backend == "egl" else None,
                               device="cuda" if backend == "raycast-cuda" else "cpu")
              for backend in backends for workers in eval_workers
              for count in (threads if backend == "raycast" else (None,))]
    names = [f"{s.backend}{'-cuda' if s.device == 'cuda' else ''}x{s.eval_workers}"
             + (f"t{s.threads}" if s.threads else "") for s in setups]
    return setups, names


def measure(
    settings: EnvSettings = CLI_DEFAULTS,
    batch: int = 512,
    repeats: int = 5,
    naive_poses: int = 64,
    frame: int = 75,
    track_frames: int = 10,
    evaluations_per_frame: int = 1800,
    memory_evaluations: int = 10_000,
    seed: int = 0,
    backends: tuple[str, ...] = ("egl",),
    eval_workers: tuple[int, ...] = (1,),
    threads: tuple[int, ...] = (1,),
    min_seconds: float = 0.25,
) -> dict[str, object]:
    """Run the measurements of the module docstring for each (backend, evaluation workers, raycast
    threads) setup of ``settings`` (a sequence with ground truth; the camera and EGL's tessellation are
    taken from it, the tessellation for ``"egl"`` only); returns a flat dict keyed by setup
    ``"<backend>x<workers>"`` (raycast: ``"raycastx<workers>t<threads>"``): ``<setup>_per_s``, ``<setup>_ratio``,
    ``<setup>_track_frames_per_s`` (the median run) and ``<setup>_track_frames_per_s_runs``,
    ``<setup>_rss_before_mb``/``_after_mb``; ``setups`` lists them; the work counts (:func:`_work_per_hypothesis`,
    beside ``frame_pixels`` and ``naive_pixels_per_hypothesis``, the region the naive loop reads back)."""
    tessellation = settings.tessellation
    setups, names = _setups(settings, backends, eval_workers, threads)
    out: dict[str, object] = {"batch": batch, "repeats": repeats, "naive_poses": naive_poses, "setups": names}
    envs = {}
    try:
        for name, setup in zip(names, setups, strict=True):
            envs[name] = _open_env(setup, frame, seed)
        reference = envs[names[0]].unwrapped
        poses = _scattered(reference, batch, seed)
        # the naive loop renders the region of interest EGL would (the fused ray caster needs none)
        observed = reference.observed_frame(reference.frame_index)
        region = reference.camera.region_around(observed > 0, DEFAULT_ROI_MARGIN_PX) or reference.camera.full_region
        out.update(image=f"{reference.camera.width}x{reference.camera.height}",
                   roi=f"{region.width}x{region.height}",
                   tessellation="x".join(map(str, tessellation)) if tessellation else "default (28x16)")
        for env in envs.values():
            env.unwrapped.evaluate(poses[:8])  # warm-up (Warp, raycast: compile or load their kernels)
        renders_before = {name: env.unwrapped.full_frame_renders for name, env in envs.items()}
        work_before = {name: env.unwrapped.renderer_work_counts for name, env in envs.items()}  # the timed calls
        rates: dict[str, list[float]] = {name: [] for name in ("naive", *names)}
        with NaiveEvaluator(reference.model, reference.camera, region, reference.weights) as naive:
            naive.terms(observed, poses[:2], reference.previous_estimate)  # warm-up
            for _ in range(repeats):  # interleaved: every rate sees the same machine load
                start = time.perf_counter()
                naive.terms(observed, poses[:naive_poses], reference.previous_estimate)
                rates["naive"].append(naive_poses / (time.perf_counter() - start))
                for name, env in envs.items():
                    rates[name].append(_steady_rate(env.unwrapped, poses, min_seconds))
        out["naive_per_s"] = float(np.median(rates["naive"]))
        out.update(naive_pixels_per_hypothesis=region.width * region.height, frame_pixels=reference.camera.width
                   * reference.camera.height, **_work_per_hypothesis(names, setups, envs, work_before))
        out["full_frame_renders_per_repetition"] = {
            name: (env.unwrapped.full_frame_renders - renders_before[name]) / repeats
            for name, env in envs.items() if name.startswith("egl")}
        for name in names:
            out[f"{name}_per_s"] = float(np.median(rates[name]))
            out[f"{name}_ratio"] = float(np.median(np.array(rates[name]) / np.array(rates["naive"])))
            base = envs[name].unwrapped
            before = _rss_mb()
            for _ in range(-(-memory_evaluations // batch)):
                base.evaluate(poses)
            out[f"{name}_rss_before_mb"], out[f"{name}_rss_after_mb"] = before, _rss_mb()
        out["memory_evaluations"] = memory_evaluations
    finally:
        for env in envs.values():
            env.close()

    for name, setup in zip(names, setups, strict=True):
        runs = _tracking_rates(setup, repeats, evaluations_per_frame, track_frames, seed)
        out[f"{name}_track_frames_per_s"] = float(np.median(runs))
        out[f"{name}_track_frames_per_s_runs"] = runs
    out.update(track_frames=track_frames, evaluations_per_frame=evaluations_per_frame,
               peak_rss_mb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0)
    return out
