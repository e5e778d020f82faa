"""Each depth sensor's noise beside the clean frame (docs/noise-presets.png; docs/scenes.md).

One row per frame (the hand alone; the hand with its forearm and a body behind), one column per model: the clean
frame, then ``kinect-v1``, ``tof`` and ``stereo`` (:data:`hand_fit_env.sensors.NOISE_PRESETS`), the same seed,
cropped about the hand and coloured by depth (near: red, far: blue; no data: black).

    python scripts/noise_presets.py --out docs/noise-presets.png
"""

from __future__ import annotations

import argparse

import cv2
import numpy as np

import hand_fit_env
from hand_fit_env.drawing import colorize_depth
from hand_fit_env.evaluation import frame_evaluator
from hand_fit_env.sensors import NOISE_PRESETS
from hand_fit_env.settings import EnvSettings

#: the frames pictured: (sequence, frame)
FRAMES = (("wrist-turn", 40), ("wrist-turn+arm+body", 40))


def crop(depths: list[np.ndarray], margin: int = 12) -> tuple[slice, slice]:
    """The box about the nearest surface of the first (clean) frame, ``margin`` px wider."""
    depth = depths[0]
    near = (depth > 0) & (depth < np.min(depth[depth > 0]) + 150.0)
    rows, cols = np.nonzero(near)
    return (slice(max(rows.min() - margin, 0), rows.max() + margin),
            slice(max(cols.min() - margin, 0), cols.max() + margin))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("--out", default="noise-presets.png", help="PNG to write")
    parser.add_argument("--seed", type=int, default=0, help="seed of the noise")
    args = parser.parse_args()
    rows = []
    for name, t in FRAMES:
        env = EnvSettings(sequence=name, camera=hand_fit_env.Camera(), backend="raycast").make_env()
        try:
            base = env.unwrapped
            drawer = frame_evaluator(base.config.draw_model, base.camera, base.settings)
            try:
                clean = np.asarray(drawer.draw_observation(base.sequence.ground_truth[t]), np.float64)
            finally:
                drawer.close()
            camera = base.camera
        finally:
            env.close()
        depths = [clean] + [model.apply(clean, camera, np.random.default_rng([args.seed, t]))
                            for model in NOISE_PRESETS.values()]
        box = crop(depths)
        valid = clean[clean > 0]
        near, far = float(np.percentile(valid, 1)), float(np.percentile(valid, 99))
        panels = [colorize_depth(d[box], near, far) for d in depths]
        for panel, label in zip(panels, ["clean", *NOISE_PRESETS], strict=True):
            cv2.putText(panel, label, (4, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)
        rows.append(np.hstack(panels))
    width = max(r.shape[1] for r in rows)
    picture = np.vstack([np.pad(r, ((0, 4), (0, width - r.shape[1]), (0, 0))) for r in rows])
    cv2.imwrite(args.out, np.ascontiguousarray(picture[:, :, ::-1]))  # colorize_depth gives RGB
    print(f"wrote {args.out} ({picture.shape[1]} x {picture.shape[0]})")


if __name__ == "__main__":
    main()
