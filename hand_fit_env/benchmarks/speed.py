"""Throughput of the batched objective: ``hand-fit speed`` / ``python -m hand_fit_env.benchmarks.speed``.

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
   frames of paper-synthetic.
3. Memory: resident memory before and after 10,000 further evaluations, and the process's
   peak resident memory (which includes the naive renderer).
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import sys
import time
from pathlib import Path

import numpy as np

from hand_fit_env.benchmarks import parse_int_list, parse_tessellation, positive_int
from hand_fit_env.evaluation import DEFAULT_ROI_MARGIN_PX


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


def _open_env(backend: str, scale: float, tessellation: tuple[int, int] | None, frame: int, seed: int,
              workers: int = 1, threads: int | None = None):
    from hand_fit_env.settings import EnvSettings

    env = EnvSettings(scale=scale, backend=backend, tessellation=tessellation if backend == "egl" else None,
                      threads=threads, eval_workers=workers).make_env()
    env.reset(seed=seed)
    base = env.unwrapped
    for _ in range(frame):
        base.step(base.sequence.ground_truth[base.frame_index])
    return env


def measure(
    batch: int = 512,
    repeats: int = 5,
    scale: float = 0.5,
    tessellation: tuple[int, int] | None = (12, 6),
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
    threads) setup; returns a flat dict keyed by setup ``"<backend>x<workers>"`` (raycast:
    ``"raycastx<workers>t<threads>"``): ``<setup>_per_s``, ``<setup>_ratio``,
    ``<setup>_track_frames_per_s``, ``<setup>_rss_before_mb``/``_after_mb``; ``setups`` lists them."""
    import optimizers
    from hand_fit_env.benchmarks.naive import NaiveEvaluator

    setups = [(backend, workers, count if backend == "raycast" else None)
              for backend in backends for workers in eval_workers
              for count in (threads if backend == "raycast" else (None,))]
    names = [f"{backend}x{workers}" + (f"t{count}" if count else "") for backend, workers, count in setups]
    out: dict[str, object] = {"batch": batch, "repeats": repeats, "naive_poses": naive_poses, "setups": names}
    envs = {}
    try:
        for name, (backend, workers, count) in zip(names, setups, strict=True):
            envs[name] = _open_env(backend, scale, tessellation, frame, seed, workers, count)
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

    for name, (backend, workers, count) in zip(names, setups, strict=True):
        env = _open_env(backend, scale, tessellation, 0, seed, workers, count)
        try:
            start = time.perf_counter()
            result = optimizers.track(env, optimizers.make("psopf"), evaluations_per_frame, seed=seed,
                                      max_frames=track_frames)
            out[f"{name}_track_frames_per_s"] = result.num_frames / (time.perf_counter() - start)
        finally:
            env.close()
    out.update(track_frames=track_frames, evaluations_per_frame=evaluations_per_frame,
               peak_rss_mb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0)
    return out


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--batch", type=positive_int, default=512, help="hypotheses per evaluate() call (default: 512)")
    parser.add_argument("--repeats", type=positive_int, default=5,
                        help="interleaved repetitions; medians are reported (default: 5)")
    parser.add_argument("--naive-poses", type=positive_int, default=64,
                        help="hypotheses the naive loop scores per repetition (default: 64)")
    parser.add_argument("--scale", type=float, default=0.5,
                        help="image scale of the 640x480 Kinect camera (default: 0.5, 320x240)")
    parser.add_argument("--tessellation", type=parse_tessellation, default=(12, 6),
                        help="egl's primitive meshes SLICESxSTACKS, or 'default' (28x16); the naive "
                             "reference always uses the model's own (default: 12x6)")
    parser.add_argument("--min-seconds", type=float, default=0.25,
                        help="each repetition calls evaluate() back to back for at least this long (default: 0.25)")
    parser.add_argument("--track-frames", type=positive_int, default=10,
                        help="paper-synthetic frames tracked with psopf (default: 10)")
    parser.add_argument("--evaluations-per-frame", type=positive_int, default=1800,
                        help="tracking budget per frame (default: 1800)")
    parser.add_argument("--memory-evaluations", type=positive_int, default=10_000,
                        help="evaluations between the two resident-memory readings (default: 10000)")
    parser.add_argument("--eval-workers", type=parse_int_list, default=[1],
                        help="comma-separated process counts per evaluate() call to measure, e.g. 1,2 (default: 1)")
    parser.add_argument("--threads", type=parse_int_list, default=None,
                        help="comma-separated raycast thread counts to measure (default: 1 and all cores)")
    parser.add_argument("--backends", default=None,
                        help="comma-separated renderer backends (default: egl, and warp and raycast where "
                             "installed)")


def main(argv: list[str] | None = None) -> int:
    """``python -m hand_fit_env.benchmarks.speed``: the same command as ``hand-fit speed``."""
    from hand_fit_env.cli import main as hand_fit

    return hand_fit(["speed", *(sys.argv[1:] if argv is None else argv)])


def run(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    if min(args.batch, args.repeats, args.naive_poses, args.track_frames, args.evaluations_per_frame,
           args.memory_evaluations) < 1:
        parser.error("--batch, --repeats, --naive-poses, --track-frames, --evaluations-per-frame and "
                     "--memory-evaluations must be >= 1")
    if not args.min_seconds >= 0:
        parser.error("--min-seconds must be >= 0")
    if args.naive_poses > args.batch:
        parser.error("--naive-poses must not exceed --batch")
    if args.backends is None:
        import importlib.util

        backends = ("egl",) + (("warp",) if importlib.util.find_spec("mujoco_warp") else ()) \
            + (("raycast",) if importlib.util.find_spec("numba") else ())
    else:
        backends = tuple(b for b in args.backends.split(",") if b)
    from hand_fit_env.render import BACKENDS

    if not backends or any(b not in BACKENDS for b in backends):
        parser.error(f"--backends must list some of {', '.join(BACKENDS)}, got {args.backends!r}")
    eval_workers = tuple(args.eval_workers)
    threads = tuple(dict.fromkeys((1, os.cpu_count() or 1))) if args.threads is None else tuple(args.threads)
    for option, values in (("--eval-workers", eval_workers), ("--threads", threads)):
        if min(values) < 1:
            parser.error(f"{option} must be integers >= 1, got {','.join(map(str, values))}")
    r = measure(batch=args.batch, repeats=args.repeats, scale=args.scale, tessellation=args.tessellation,
                naive_poses=args.naive_poses, track_frames=args.track_frames,
                evaluations_per_frame=args.evaluations_per_frame, memory_evaluations=args.memory_evaluations,
                backends=backends, eval_workers=eval_workers, threads=threads, min_seconds=args.min_seconds)
    load = ", ".join(f"{v:.2f}" for v in os.getloadavg())
    print(f"machine: {platform.machine()}, {os.cpu_count()} CPU cores, load average {load}, "
          f"MUJOCO_GL={os.environ.get('MUJOCO_GL')}; image {r['image']}, region of interest {r['roi']}; "
          f"median of {r['repeats']} interleaved repetitions")
    print(f"naive mujoco.Renderer loop (default quality, {r['naive_poses']} poses): {r['naive_per_s']:.0f} "
          "evaluations/s")
    for b in r["setups"]:
        backend, workers = b.split("x")
        workers, _, count = workers.partition("t")
        detail = f"tessellation {r['tessellation']}" if backend == "egl" else "exact primitives"
        if count:
            detail += f", {count} thread(s)"
        print(f"evaluate() [{backend}, {workers} process(es), batch {r['batch']}, {detail}]: "
              f"{r[f'{b}_per_s']:.0f} evaluations/s, "
              f"{r[f'{b}_ratio']:.1f}x the naive loop; tracking {r[f'{b}_track_frames_per_s']:.2f} frames/s "
              f"(psopf, {r['evaluations_per_frame']} evaluations per frame, {r['track_frames']} frames); "
              f"resident memory {r[f'{b}_rss_before_mb']:.0f} MB -> {r[f'{b}_rss_after_mb']:.0f} MB over "
              f"{r['memory_evaluations']} evaluations")
    for name, count in r["full_frame_renders_per_repetition"].items():
        print(f"({name}: {count:.0f} hypotheses per repetition re-rendered at full frame)")
    print(f"peak resident memory of this process {r['peak_rss_mb']:.0f} MB")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
