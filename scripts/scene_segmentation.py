"""How much of the hand the segmentation keeps on the scene sequences (docs/scenes.md).

For each frame of each named sequence (the suite's ``+table``, ``+arm+body``, ... names), the hand's own pixels
are those the environment observes of the same sequence without the scene (the same seed, so a noisy frame's
sensor dropouts are counted as they fall on the hand alone); the script reports per sequence the least fraction
of them that the environment's observed frame keeps, and the largest fraction of the observed frame that is not
the hand: outside the clean hand-alone silhouette grown by :data:`EDGE_PX` pixels (so that a noisy frame's
displaced edges are not counted; the table, the body and the forearm count, so ``+arm`` rows show its share).

    python scripts/scene_segmentation.py --sequence paper-synthetic+table,wrist-turn+table-noisy --scale 0.5
"""

from __future__ import annotations

import argparse
import re

import cv2
import numpy as np

import hand_fit_env
from hand_fit_env.settings import EnvSettings

#: the clean hand's silhouette grown by this many pixels is "the hand" for the not-hand fraction
EDGE_PX = 2


def measure(name: str, scale: float, seed: int, frames: int | None) -> dict[str, float]:
    """Per-frame kept and foreign fractions of sequence ``name`` (the raycast backend, one thread)."""
    hand_only = re.sub(r"\+(arm|table|body\d*)", "", name)
    clean = re.sub(r"-(noisy|tof|stereo)$", "", hand_only)
    envs = [EnvSettings(sequence=n, camera=hand_fit_env.Camera().scaled(scale), backend="raycast",
                        threads=1).make_env() for n in (name, hand_only, clean)]
    kept, foreign = [], []
    try:
        for env in envs:
            env.reset(seed=seed)
        scene, alone, clean_alone = (env.unwrapped for env in envs)
        count = scene.num_frames if frames is None else min(frames, scene.num_frames)
        grow = np.ones((2 * EDGE_PX + 1, 2 * EDGE_PX + 1), np.uint8)
        for t in range(count):
            hand, observed = alone.observed_frame(t) > 0, scene.observed_frame(t) > 0
            near_hand = cv2.dilate((clean_alone.observed_frame(t) > 0).astype(np.uint8), grow) > 0
            kept.append(np.count_nonzero(observed & hand) / max(1, np.count_nonzero(hand)))
            foreign.append(np.count_nonzero(observed & ~near_hand) / max(1, np.count_nonzero(observed)))
    finally:
        for env in envs:
            env.close()
    return {"frames": len(kept), "kept_min": float(np.min(kept)), "kept_mean": float(np.mean(kept)),
            "foreign_max": float(np.max(foreign)), "foreign_mean": float(np.mean(foreign))}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sequence", default="paper-synthetic+table", help="comma-separated names (default: "
                        "%(default)s); 'scenes' for the scene suite")
    parser.add_argument("--scale", type=float, default=0.5, help="image scale of the 640x480 camera (default: "
                        "%(default)s)")
    parser.add_argument("--seed", type=int, default=0, help="noise seed (default: %(default)s)")
    parser.add_argument("--frames", type=int, default=None, help="first N frames only (default: all)")
    args = parser.parse_args()
    names = hand_fit_env.sequences.SCENE_SUITE if args.sequence == "scenes" else args.sequence.split(",")
    print("| sequence | frames | hand kept, least | hand kept, mean | not hand, most | not hand, mean |")
    print("| --- | --- | --- | --- | --- | --- |")
    for name in names:
        r = measure(name, args.scale, args.seed, args.frames)
        print(f"| {name} | {r['frames']} | {100 * r['kept_min']:.1f} % | {100 * r['kept_mean']:.1f} % | "
              f"{100 * r['foreign_max']:.1f} % | {100 * r['foreign_mean']:.1f} % |", flush=True)


if __name__ == "__main__":
    main()
