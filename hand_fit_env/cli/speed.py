"""``hand-fit speed``: parse, measure (:func:`hand_fit_env.benchmarks.speed.measure`), print."""

from __future__ import annotations

import argparse
import importlib.util
import os
import platform

from hand_fit_env.benchmarks import speed as speed_benchmark
from hand_fit_env.camera import Camera
from hand_fit_env.cli.options import (
    default_scale,
    non_negative_float,
    parse_scale,
    parse_tessellation,
    positive_int,
    positive_int_list,
)
from hand_fit_env.render import BACKENDS
from hand_fit_env.settings import CLI_DEFAULTS


def add_speed(command) -> None:
    parser = command("speed", run_speed, help="measure evaluate() throughput",
                     description=speed_benchmark.__doc__.split("\n\n")[0].replace("``", ""))
    add = parser.add_argument
    add("--batch", type=positive_int, default=512, help="hypotheses per evaluate() call")
    add("--repeats", type=positive_int, default=5,
        help="interleaved repetitions of the throughput, and runs of the tracking; medians are reported")
    add("--naive-poses", type=positive_int, default=64, help="hypotheses the naive loop scores per repetition")
    add("--scale", type=parse_scale, default=default_scale(), help="image scale of the 640x480 Kinect camera "
        "(0.5: 320x240)")
    add("--tessellation", type=parse_tessellation, default=CLI_DEFAULTS.tessellation,
        help="egl's primitive meshes SLICESxSTACKS, or 'default' (28x16); the naive reference always uses the "
             "model's own (default: 12x6)")
    add("--min-seconds", type=non_negative_float, default=0.25,
        help="each repetition calls evaluate() back to back for at least this long")
    add("--track-frames", type=positive_int, default=10, help="paper-synthetic frames tracked with psopf")
    add("--evaluations-per-frame", type=positive_int, default=1800, help="tracking budget per frame")
    add("--memory-evaluations", type=positive_int, default=10_000,
        help="evaluations between the two resident-memory readings")
    add("--eval-workers", type=positive_int_list, default=[1],
        help="comma-separated process counts per evaluate() call to measure, e.g. 1,2 (default: 1)")
    add("--threads", type=positive_int_list, default=None,
        help="comma-separated raycast thread counts to measure (default: 1 and all cores)")
    add("--backends", default=None,
        help="comma-separated renderer backends, and 'raycast-cuda' for the ray caster on an NVIDIA GPU (default: "
             "egl, and warp and raycast where installed)")


def _backends(parser: argparse.ArgumentParser, text: str | None) -> tuple[str, ...]:
    if text is None:
        return ("egl",) + (("warp",) if importlib.util.find_spec("mujoco_warp") else ()) \
            + (("raycast",) if importlib.util.find_spec("numba") else ())
    backends = tuple(b for b in text.split(",") if b)
    if not backends or any(b not in (*BACKENDS, "raycast-cuda") for b in backends):
        parser.error(f"--backends must list some of {', '.join(BACKENDS)}, raycast-cuda, got {text!r}")
    return backends


def run_speed(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    if args.naive_poses > args.batch:
        parser.error("--naive-poses must not exceed --batch")
    backends = _backends(parser, args.backends)
    eval_workers = tuple(args.eval_workers)
    threads = tuple(dict.fromkeys((1, os.cpu_count() or 1))) if args.threads is None else tuple(args.threads)
    settings = CLI_DEFAULTS.replace(camera=Camera().scaled(args.scale), tessellation=args.tessellation)
    r = speed_benchmark.measure(
        settings, batch=args.batch, repeats=args.repeats, naive_poses=args.naive_poses,
        track_frames=args.track_frames, evaluations_per_frame=args.evaluations_per_frame,
        memory_evaluations=args.memory_evaluations, backends=backends, eval_workers=eval_workers, threads=threads,
        min_seconds=args.min_seconds)
    _print(r)
    return 0


def _print(r: dict) -> None:
    load = ", ".join(f"{v:.2f}" for v in os.getloadavg())
    print(f"machine: {platform.machine()}, {os.cpu_count()} CPU cores, load average {load}, "
          f"MUJOCO_GL={os.environ.get('MUJOCO_GL')}; image {r['image']}, region of interest {r['roi']}; "
          f"median of {r['repeats']} interleaved repetitions")
    naive_pixels = r["naive_pixels_per_hypothesis"]
    print(f"naive mujoco.Renderer loop (default quality, {r['naive_poses']} poses): {r['naive_per_s']:.0f} "
          f"evaluations/s; {naive_pixels} pixels rasterised and read back per hypothesis "
          f"({100 * naive_pixels / r['frame_pixels']:.1f} % of the frame), "
          f"{r['naive_per_s'] * naive_pixels / 1e6:.1f} M pixels/s on one thread")
    for b in r["setups"]:
        backend, workers = b.split("x")
        workers, _, count = workers.partition("t")
        detail = f"tessellation {r['tessellation']}" if backend == "egl" else "exact primitives"
        if count:
            detail += f", {count} thread(s)"
        print(f"evaluate() [{backend}, {workers} process(es), batch {r['batch']}, {detail}]: "
              f"{r[f'{b}_per_s']:.0f} evaluations/s, "
              f"{r[f'{b}_ratio']:.1f}x the naive loop; tracking {r[f'{b}_track_frames_per_s']:.2f} frames/s "
              f"(psopf, {r['evaluations_per_frame']} evaluations per frame, {r['track_frames']} frames; runs: "
              f"{', '.join(f'{v:.2f}' for v in r[f'{b}_track_frames_per_s_runs'])}); "
              f"resident memory {r[f'{b}_rss_before_mb']:.0f} MB -> {r[f'{b}_rss_after_mb']:.0f} MB over "
              f"{r['memory_evaluations']} evaluations")
        cast = r.get(f"{b}_pixels_cast_per_hypothesis")
        if cast is not None:
            print(f"  counted [{backend}]: {cast:.0f} pixels cast per hypothesis (its union box; "
                  f"{100 * cast / r['frame_pixels']:.1f} % of the frame), {r[f'{b}_per_s'] * cast / 1e9:.2f} G "
                  "pixels/s on the device")
        tests = r.get(f"{b}_ray_tests_per_hypothesis")
        if tests is not None:
            per_thread = r[f"{b}_per_s"] * tests / int(count or 1)
            print(f"  counted [{backend}, {count or 1} thread(s)]: {tests:.0f} ray tests per hypothesis (one pixel's "
                  f"ray against one geom; {100 * tests / r['frame_pixels']:.1f} % of the frame's "
                  f"{r['frame_pixels']} pixels), {r[f'{b}_pixels_summed_per_hypothesis']:.0f} pixels summed one "
                  f"by one (the rest from prefix sums); {per_thread / 1e6:.1f} M ray tests/s per thread")
    for name, count in r["full_frame_renders_per_repetition"].items():
        print(f"({name}: {count:.0f} hypotheses per repetition re-rendered at full frame)")
    print(f"peak resident memory of this process {r['peak_rss_mb']:.0f} MB")
