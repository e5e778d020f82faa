"""The scene sequences beside the same motions without the scene, from ``hand-fit bench`` folders (docs/scenes.md).

For each motion and noise, one row per scene (none, ``+arm``, ``+arm+body``, ...) with each method's mean
fingertip error (mm) and mean joint-angle error (deg) over the seeds (each seed's mean over its frames), and the
ratio of the best method's fingertip error to the best one on the same motion without the scene.

    python scripts/scene_leaderboard.py results/scenes320 [results/other ...] --methods psopf-map,cma
"""

from __future__ import annotations

import argparse
import re
from collections import defaultdict
from pathlib import Path

import numpy as np

from hand_fit_env.results import TrackResult

SCENE = re.compile(r"(\+(arm|body\d*|table))+")


def read(folders: list[str]) -> dict[tuple[str, str], list[tuple[float, float]]]:
    """``(sequence, method) -> [(fingertip mm, joint deg) per seed]`` of every job file in ``folders``: the
    method as the bench names it (``psopf-map(prior_weight=0)``), the sequence with `` [calibrated]`` for
    that variant. A (sequence, method, seed) found in several folders counts once (the last folder's)."""
    by_seed: dict[tuple[str, str], dict[int, tuple[float, float]]] = defaultdict(dict)
    for folder in folders:
        for path in sorted(Path(folder, "jobs").glob("*.npz")):
            result, meta = TrackResult.load_with_meta(path)
            job = meta.get("bench_job") or {}
            sequence = result.sequence + (f" [{job['variant']}]" if job.get("variant") else "")
            summary = result.summary()
            by_seed[sequence, job.get("method", result.method)][result.seed] = (
                summary["tip_error_mm_mean"], summary.get("joint_angle_error_deg_mean", float("nan")))
    return {key: [seeds[s] for s in sorted(seeds)] for key, seeds in by_seed.items()}


def table(runs: dict[tuple[str, str], list[tuple[float, float]]], methods: list[str]) -> str:
    """The markdown table (module docstring)."""
    sequences = sorted({s for s, _ in runs})
    plain = {s: SCENE.sub("", s) for s in sequences}
    lines = ["| sequence | seeds | " + " | ".join(methods) + " | best / without the scene |",
             "| --- | --- | " + " | ".join("---" for _ in methods) + " | --- |"]
    order = sorted(sequences, key=lambda s: (plain[s], s != plain[s], s))
    for sequence in order:
        cells, best = [], np.inf
        for method in methods:
            values = runs.get((sequence, method))
            if not values:
                cells.append("-")
                continue
            tip, joint = np.mean(values, axis=0)
            best = min(best, tip)
            cells.append(f"{tip:.2f} mm / {joint:.2f} deg")
        base = [np.mean(runs[plain[sequence], m], axis=0)[0] for m in methods if (plain[sequence], m) in runs]
        ratio = "-" if sequence == plain[sequence] or not base else f"{best / min(base):.2f}x"
        seeds = max(len(runs.get((sequence, m), [])) for m in methods)
        lines.append(f"| {sequence} | {seeds} | " + " | ".join(cells) + f" | {ratio} |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("folders", nargs="+", help="hand-fit bench --out folders")
    parser.add_argument("--methods", default="psopf-map,psopf-es,psopf-refine,cma,psopf", help="columns")
    args = parser.parse_args()
    print(table(read(args.folders), args.methods.split(",")))


if __name__ == "__main__":
    main()
