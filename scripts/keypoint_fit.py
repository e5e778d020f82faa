"""The pose-from-keypoints fit on our sequences: the truth's keypoints back to angles (clean, our shape), and on
the shape population's members with and without the shape fitted (5 frames of the paper sequence each):
``python scripts/keypoint_fit.py``. Fingertip figures are the fit's residuals in mm (the distance between the
fitted model's fingertips and the member's)."""

from __future__ import annotations

import time

import numpy as np

from hand_fit_env import HandModel
from hand_fit_env.pose_from_keypoints import fit_pose_to_keypoints, fit_sequence, fit_shape_and_poses
from hand_fit_env.sequences import make_sequence, population_shape

model = HandModel()
tips = [i for i, n in enumerate(model.keypoint_names) if n.endswith("_tip")]
for name in ("paper-synthetic", "fast-motion", "wrist-turn", "crossing-fingers"):
    truth = make_sequence(name, model).ground_truth
    frames = np.linspace(0, len(truth) - 1, 10).astype(int)
    start = time.perf_counter()
    fits = [fit_pose_to_keypoints(model, model.keypoints(truth[t])[0], model.keypoint_names) for t in frames]
    angles = [model.joint_angle_error_deg(f.pose, truth[t]) for f, t in zip(fits, frames, strict=True)]
    print(f"{name}: 10 frames from a cold start, joint angles {np.mean(angles):.4f} deg mean ({max(angles):.4f} max), "
          f"fingertips {max(f.residual_mm[tips].max() for f in fits):.4f} mm max, "
          f"{(time.perf_counter() - start) / len(frames):.2f} s a frame")
truth = make_sequence("paper-synthetic", model).ground_truth[[10, 45, 80, 115, 140]]
for member in range(8):
    keypoints = model.with_shape(population_shape(member)).keypoints(truth)
    alone = fit_sequence(model, keypoints, model.keypoint_names)
    start = time.perf_counter()
    shaped = fit_shape_and_poses(model, keypoints, model.keypoint_names)
    seconds = time.perf_counter() - start
    def tip_text(fits):
        return (f"{np.mean([f.residual_mm[tips].mean() for f in fits]):.2f} mean, "
                f"{max(f.residual_mm[tips].max() for f in fits):.2f} max")
    angles = np.mean([model.joint_angle_error_deg(f.pose, p) for f, p in zip(shaped.fits, truth, strict=True)])
    print(f"shape member {member}: fingertips pose alone {tip_text(alone)} mm; shape fitted too "
          f"{tip_text(shaped.fits)} mm, joint angles {angles:.2f} deg, {seconds:.1f} s")
