"""Peak memory of a large dataset read on demand: writes an NYU-layout folder of ``--frames`` 640 x 480 frames
(joint_data.mat with 3 kinects, depth_1_*.png), then in a fresh process loads it, reads every frame, takes the
sequence digest a bench takes, and prints the peak resident memory:
``python scripts/dataset_memory.py --frames 10000 --folder /tmp/nyu-large``."""

from __future__ import annotations

import argparse
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np


def write(folder: Path, frames: int) -> None:
    import cv2
    import scipy.io

    from hand_fit_env.sequences.datasets.conventions import NYU

    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(0)
    xyz = rng.uniform([-100, -100, 500], [100, 100, 800], size=(3, frames, len(NYU.names), 3))
    scipy.io.savemat(folder / "joint_data.mat", {"joint_xyz": xyz, "joint_uvd": xyz})
    rows, columns = np.mgrid[:480, :640]
    for t in range(frames):
        depth = np.full((480, 640), 1500, np.uint16)
        depth[(rows - 240) ** 2 + (columns - 320 - t % 50) ** 2 < 90 ** 2] = 600 + t % 100
        bgr = np.zeros((480, 640, 3), np.uint8)
        bgr[..., 0], bgr[..., 1] = depth & 0xFF, depth >> 8
        cv2.imwrite(str(folder / f"depth_1_{t + 1:07d}.png"), bgr)


def measure(folder: Path) -> None:
    from hand_fit_env.benchmarks.jobs import sequence_digest
    from hand_fit_env.model import HandModel
    from hand_fit_env.sequences import make_sequence

    start = time.perf_counter()
    sequence = make_sequence(f"nyu:{folder}", HandModel())
    loaded = time.perf_counter() - start
    peak_loaded = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    for t in range(len(sequence)):
        sequence.observed_depth(t)
    digest = sequence_digest(sequence)
    print(f"{len(sequence)} frames of {sequence.camera.width} x {sequence.camera.height}: loaded in {loaded:.1f} s "
          f"(peak {peak_loaded:.0f} MB), every frame read and the digest {digest} taken in "
          f"{time.perf_counter() - start:.1f} s: peak resident memory "
          f"{resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB "
          f"(the stack in memory would be {len(sequence) * 640 * 480 * 4 / 1e6:,.0f} MB)")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=10000, help="frames to write (default: 10000)")
    parser.add_argument("--folder", type=Path, default=Path("/tmp/nyu-large"), help="where (default: /tmp/nyu-large)")
    parser.add_argument("--measure-only", action="store_true", help="measure an existing folder (default: write it)")
    args = parser.parse_args()
    if args.measure_only:
        measure(args.folder)
    else:
        if not (args.folder / "joint_data.mat").exists():
            write(args.folder, args.frames)
        subprocess.run([sys.executable, __file__, "--measure-only", "--folder", str(args.folder)], check=True)
