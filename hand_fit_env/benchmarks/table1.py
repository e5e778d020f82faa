"""The paper's Table 1 protocol: ``hand-fit track``.

Every (method, seed) pair tracks the same sequence (``paper-synthetic``: 150 frames)
from frame 0's ground truth with the same number of matching-error evaluations per
frame (1800), and the per-frame joint-angle error is summarised as the paper does:
mean, standard deviation and maximum over the sequence; across seeds we report the
mean and the standard deviation (the spread) of each statistic.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path

import numpy as np

from hand_fit_env.benchmarks import parse_tessellation

PAPER_TABLE_1 = {"pf": (13.83, 10.77, 38.49), "pso": (5.30, 4.02, 13.98), "psopf": (2.29, 1.66, 5.93)}


@dataclass(frozen=True)
class Job:
    method: str
    seed: int
    evaluations_per_frame: int
    frames: int | None
    scale: float
    tessellation: tuple[int, int] | None
    out: str | None

    @property
    def filename(self) -> str:
        return f"{self.method}-seed{self.seed}.npz"


def run_job(job: Job):
    """Run one (method, seed) tracking job in this process; returns its TrackResult."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    import gymnasium as gym

    import hand_fit_env  # noqa: F401
    import optimizers
    from hand_fit_env.camera import Camera

    env = gym.make("HandFit-v0", camera=Camera().scaled(job.scale), tessellation=job.tessellation)
    try:
        result = optimizers.track(env, optimizers.make(job.method), job.evaluations_per_frame, seed=job.seed,
                                  max_frames=job.frames)
    finally:
        env.close()
    if job.out is not None:
        result.save(Path(job.out) / job.filename)
    return result


def table(results_by_method: dict[str, list]) -> list[dict[str, float]]:
    """Rows of Table 1: per method, mean and spread across seeds of each statistic."""
    rows = []
    for method, results in results_by_method.items():
        stats = np.array([[r.summary()[k] for k in ("joint_error_mean", "joint_error_std", "joint_error_max",
                                                    "mean_matching_error", "wall_time_per_frame_s")]
                          for r in results])
        mean, spread = stats.mean(axis=0), stats.std(axis=0)
        rows.append({
            "method": method, "seeds": len(results),
            "mean": mean[0], "mean_spread": spread[0], "std": mean[1], "std_spread": spread[1],
            "max": mean[2], "max_spread": spread[2], "matching_error": mean[3], "seconds_per_frame": mean[4],
        })
    return rows


def markdown(rows: list[dict[str, float]]) -> str:
    lines = [
        "| method | joint error mean (deg) | std (deg) | max (deg) | mean E | s/frame | paper mean / std / max |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in rows:
        paper = PAPER_TABLE_1.get(r["method"])
        paper_text = " / ".join(f"{v:.2f}" for v in paper) if paper else "-"
        lines.append(
            f"| {r['method']} | {r['mean']:.2f} ± {r['mean_spread']:.2f} | {r['std']:.2f} ± {r['std_spread']:.2f} | "
            f"{r['max']:.2f} ± {r['max_spread']:.2f} | {r['matching_error']:.3f} | {r['seconds_per_frame']:.2f} | "
            f"{paper_text} |"
        )
    return "\n".join(lines)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--methods", default="pf,pso,psopf", help="comma-separated optimizer names")
    parser.add_argument("--seeds", type=int, default=3, help="number of seeds (0 .. N-1)")
    parser.add_argument("--evaluations-per-frame", type=int, default=1800)
    parser.add_argument("--frames", type=int, default=None, help="track only the first N frames")
    parser.add_argument("--scale", type=float, default=0.5, help="image scale of the 640x480 Kinect camera")
    parser.add_argument("--tessellation", type=parse_tessellation, default=(12, 6),
                        help="primitive meshes SLICESxSTACKS, or 'default' for MuJoCo's 28x16")
    parser.add_argument("--workers", type=int, default=1, help="parallel processes, each with its own renderer")
    parser.add_argument("--out", default=None, help="folder for per-run .npz files and table1.md")


def run(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    import optimizers

    methods = [m for m in args.methods.split(",") if m]
    unknown = [m for m in methods if m not in optimizers.available()]
    if not methods or unknown:
        parser.error(f"unknown method(s) {unknown}; available: {', '.join(optimizers.available())}")
    if args.seeds < 1 or args.evaluations_per_frame < 1 or args.workers < 1:
        parser.error("--seeds, --evaluations-per-frame and --workers must be >= 1")
    if args.frames is not None and args.frames < 1:
        parser.error("--frames must be >= 1")
    if args.out is not None:
        Path(args.out).mkdir(parents=True, exist_ok=True)
    # seed-major order: with several workers, every method's first seed finishes first
    jobs = [Job(m, s, args.evaluations_per_frame, args.frames, args.scale, args.tessellation, args.out)
            for s in range(args.seeds) for m in methods]
    started = time.perf_counter()
    if args.workers == 1:
        results = [run_job(job) for job in jobs]
    else:
        with ProcessPoolExecutor(max_workers=args.workers, mp_context=get_context("spawn")) as pool:
            results = list(pool.map(run_job, jobs))
    by_method: dict[str, list] = {m: [] for m in methods}
    for job, result in zip(jobs, results, strict=True):
        by_method[job.method].append(result)
    text = markdown(table(by_method))
    frames = results[0].num_frames
    header = (
        f"paper-synthetic, {frames} frames, {args.evaluations_per_frame} evaluations per frame,"
        f" seeds 0-{args.seeds - 1},"
        f" images {int(640 * args.scale)}x{int(480 * args.scale)},"
        f" tessellation {args.tessellation or 'default'}; {platform.machine()}, {os.cpu_count()} cores,"
        f" {args.workers} worker(s), {time.perf_counter() - started:.0f} s in all"
    )
    print(header)
    print(text)
    if args.out is not None:
        (Path(args.out) / "table1.md").write_text(header + "\n\n" + text + "\n")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="hand-fit track", description=__doc__.splitlines()[0])
    add_arguments(parser)
    return run(parser, parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
