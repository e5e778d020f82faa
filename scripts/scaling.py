"""How the ray caster's cost grows: hypotheses/s against batch size, image size, number of geoms, threads
and evaluation processes; memory against batch size; calibration time against frames.

Every rate is ``evaluate()`` of ``gym.make("HandFit-v0", backend="raycast")`` on frame 75 of
paper-synthetic, hypotheses scattered 5 mm / 3 degrees around its truth (as ``hand-fit speed``), timed as
back-to-back calls for at least ``--min-seconds``, the median of ``--repeats`` such runs. The model with
twice the geoms is the bundled hand with a copy of every geom in the same place (the same silhouette, each
ray tested against twice the primitives). Memory: the peak of numpy's allocations during one call
(``tracemalloc``), beside the renderer's fixed per-thread z-buffers. Calibration: ``calibrate()`` of
paper-synthetic@shape1 at 320x240 with each number of frames (default sweeps and budget).

    MUJOCO_GL=egl python scripts/scaling.py --repeats 5 --out docs

writes ``scaling.json`` and ``scaling.png`` there (about 2 minutes on 2 cores).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
import tracemalloc
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from hand_fit_env.benchmarks.speed import _open_env as open_env
from hand_fit_env.benchmarks.speed import _scattered
from hand_fit_env.benchmarks.speed import _steady_rate as steady_rate
from hand_fit_env.calibration import calibrate
from hand_fit_env.camera import Camera
from hand_fit_env.model import bundled_model_path
from hand_fit_env.settings import CLI_DEFAULTS, EnvSettings

BATCHES = (1, 10, 100, 1000, 10_000, 100_000)
SCALES = (0.25, 0.5, 0.75, 1.0)
CALIBRATION_FRAMES = (1, 2, 4, 8)
FRAME = 75


def doubled_model(directory: Path) -> Path:
    """The bundled hand with every named geom drawn twice (a copy named ``<name>_twin`` after it)."""
    tree = ET.parse(bundled_model_path())
    for parent in tree.getroot().iter():
        for index, geom in reversed(list(enumerate(parent))):
            if geom.tag == "geom" and geom.get("name"):
                twin = ET.Element("geom", dict(geom.attrib, name=geom.get("name") + "_twin"))
                parent.insert(index + 1, twin)
    path = directory / "hand_twice_the_geoms.xml"
    tree.write(path)
    return path


def _open(settings: EnvSettings):
    return open_env(settings, FRAME, seed=0)


def _rate(base, poses: np.ndarray, min_seconds: float, repeats: int) -> float:
    """Median over ``repeats`` of ``hand-fit speed``'s steady rate (back-to-back calls for ``min_seconds``)."""
    base.evaluate(poses[: min(len(poses), 8)])
    return float(np.median([steady_rate(base, poses, min_seconds) for _ in range(repeats)]))


def _rate_at(settings: EnvSettings, args: argparse.Namespace):
    """The environment of ``settings`` (closed again) and its :func:`_rate` on ``args.batch`` hypotheses."""
    env = _open(settings)
    try:
        base = env.unwrapped
        return base, _rate(base, _scattered(base, args.batch, 0), args.min_seconds, args.repeats)
    finally:
        env.close()


def _settings(scale: float = 0.5, threads: int = 2, workers: int = 1, model_path: str | None = None) -> EnvSettings:
    return CLI_DEFAULTS.replace(backend="raycast", camera=Camera().scaled(scale), threads=threads,
                                eval_workers=workers, tessellation=None, model_path=model_path)


def by_batch(args: argparse.Namespace) -> list[dict]:
    rows = []
    env = _open(_settings(threads=max(args.threads)))
    try:
        base = env.unwrapped
        for batch in BATCHES:
            poses = _scattered(base, batch, 0)
            rate = _rate(base, poses, args.min_seconds, args.repeats)
            tracemalloc.start()
            base.evaluate(poses)
            peak = tracemalloc.get_traced_memory()[1]
            tracemalloc.stop()
            rows.append({"batch": batch, "per_s": rate, "peak_mb": peak / 2**20})
            print(f"batch {batch}: {rate:.0f}/s, peak {peak / 2**20:.2f} MB", flush=True)
    finally:
        env.close()
    return rows


def by_image(args: argparse.Namespace, model_path: str | None = None, scales: tuple[float, ...] = SCALES) -> list[dict]:
    rows = []
    for scale in scales:
        for threads in args.threads:
            base, rate = _rate_at(_settings(scale, threads, model_path=model_path), args)
            width, height = base.camera.width, base.camera.height
            rows.append({"image": f"{width}x{height}", "pixels": width * height, "threads": threads,
                         "geoms": int(base.model.mj_model.ngeom), "per_s": rate})
            print(rows[-1], flush=True)
    return rows


def by_processes(args: argparse.Namespace) -> list[dict]:
    rows = []
    for workers, threads in ((1, 1), (1, 2), (2, 1)):
        _, rate = _rate_at(_settings(0.5, threads, workers), args)
        rows.append({"eval_workers": workers, "threads": threads, "per_s": rate})
        print(rows[-1], flush=True)
    return rows


def by_calibration_frames(args: argparse.Namespace) -> list[dict]:
    rows = []
    settings = CLI_DEFAULTS.replace(sequence="paper-synthetic@shape1", backend="raycast", tessellation=None,
                                    threads=max(args.threads))
    for frames in CALIBRATION_FRAMES:
        result = calibrate(settings, frames)
        rows.append({"frames": frames, "seconds": result.seconds, "shapes_scored": result.shape_evaluations})
        print(rows[-1], flush=True)
    return rows


def plot(results: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 3, figsize=(14, 8))
    a = axes[0, 0]
    batch = results["batch"]
    a.loglog([r["batch"] for r in batch], [r["per_s"] for r in batch], "o-")
    a.set(xlabel="hypotheses per evaluate() call", ylabel="hypotheses/s", title="batch size (320x240, 2 threads)")
    a = axes[0, 1]
    for threads in sorted({r["threads"] for r in results["image"]}):
        rows = [r for r in results["image"] if r["threads"] == threads]
        a.plot([r["pixels"] / 1e3 for r in rows], [r["per_s"] for r in rows], "o-", label=f"{threads} thread(s)")
        for r in rows:
            a.annotate(r["image"], (r["pixels"] / 1e3, r["per_s"]), fontsize=7)
    a.set(xlabel="image size (thousand pixels)", ylabel="hypotheses/s", title="image size (batch 512)")
    a.legend()
    a = axes[0, 2]
    for key, label in (("image", "bundled hand (17 geoms)"), ("doubled", "twice the geoms (34)")):
        rows = [r for r in results[key] if r["threads"] == max(r2["threads"] for r2 in results[key])]
        a.plot([r["pixels"] / 1e3 for r in rows], [r["per_s"] for r in rows], "o-", label=label)
    a.set(xlabel="image size (thousand pixels)", ylabel="hypotheses/s", title="number of geoms (2 threads)")
    a.legend()
    a = axes[1, 0]
    rows = results["processes"]
    a.bar([f"{r['eval_workers']} proc x {r['threads']} thr" for r in rows], [r["per_s"] for r in rows])
    a.set(ylabel="hypotheses/s", title="threads and evaluation processes (320x240)")
    a = axes[1, 1]
    a.loglog([r["batch"] for r in batch], [max(r["peak_mb"], 1e-3) for r in batch], "o-")
    a.set(xlabel="hypotheses per evaluate() call", ylabel="peak numpy memory per call (MB)",
          title=f"memory (beside {results['zbuffer_mb']:.1f} MB of z-buffers)")
    a = axes[1, 2]
    rows = results["calibration"]
    a.plot([r["frames"] for r in rows], [r["seconds"] for r in rows], "o-")
    a.set(xlabel="calibration frames", ylabel="seconds", title="calibration time (paper-synthetic@shape1)")
    fig.suptitle(f"ray caster scaling, {results['machine']}")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("--out", type=Path, default=Path("scaling"), help="folder for scaling.json and scaling.png")
    parser.add_argument("--batch", type=int, default=512, help="hypotheses per call where the batch is not varied")
    parser.add_argument("--threads", type=lambda t: [int(x) for x in t.split(",")], default=[1, 2],
                        help="comma-separated thread counts")
    parser.add_argument("--repeats", type=int, default=3, help="timed runs per point (the median is kept)")
    parser.add_argument("--min-seconds", type=float, default=0.5, help="each timed run lasts at least this long")
    parser.add_argument("--skip-calibration", action="store_true", help="leave out the calibration timing")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    results: dict = {"machine": f"{os.cpu_count()} cores, load {os.getloadavg()[0]:.2f} at start",
                     "command": " ".join(["scripts/scaling.py", *(argv if argv is not None else sys.argv[1:])])}
    results["zbuffer_mb"] = max(args.threads) * 320 * 240 * 4 / 2**20
    results["batch"] = by_batch(args)
    results["image"] = by_image(args)
    with tempfile.TemporaryDirectory() as tmp:
        results["doubled"] = by_image(args, str(doubled_model(Path(tmp))), scales=(0.5, 1.0))
    results["processes"] = by_processes(args)
    results["calibration"] = [] if args.skip_calibration else by_calibration_frames(args)
    results["load_at_end"] = os.getloadavg()
    results["seconds"] = time.perf_counter() - started
    (args.out / "scaling.json").write_text(json.dumps(results, indent=1))
    if results["calibration"]:
        plot(results, args.out / "scaling.png")
    print(f"wrote {args.out}/scaling.json in {results['seconds']:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
