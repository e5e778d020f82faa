"""``python scripts/calibration_foreign.py shadow-hand,shadow-hand+arm-noisy [psopf-refine,psopf-map]``: another
project's hand (shadow-hand, with or without its forearm): keypoint and fingertip errors of each method (default
psopf-refine), 1800 evaluations/frame, ray caster, 320x240, default shape vs calibrated (calibration seed 0,
tracking seeds 1-3)."""
import json
import sys

import hand_fit_env
import optimizers
from hand_fit_env import CLI_DEFAULTS
from hand_fit_env.calibration import calibrate

methods = sys.argv[2].split(",") if len(sys.argv) > 2 else ["psopf-refine"]
for name in sys.argv[1].split(","):
    base = CLI_DEFAULTS.replace(sequence=name, backend="raycast", tessellation=None, camera=None)
    cal = calibrate(base, seed=0)
    for method in methods:
        row = {"sequence": name, "method": method, "calibration_s": round(cal.seconds, 1),
               "E_before": round(cal.error_before, 2), "E_after": round(cal.error_after, 2),
               "shape": cal.shape.to_json()}
        for label, shape in (("default", None), ("calibrated", cal.shape)):
            tips, kps, first = [], [], []
            for seed in (1, 2, 3):
                env = base.replace(shape=shape).make_env()
                try:
                    s = hand_fit_env.track(env, optimizers.make(method), 1800, seed=seed).summary()
                finally:
                    env.close()
                tips.append(s["tip_error_mm_mean"])
                kps.append(s["keypoint_error_mm_mean"])
                first.append(s["first_frame_keypoint_error_mm"])
            row[f"tip_mm_{label}"] = [round(v, 2) for v in tips]
            row[f"keypoint_mm_{label}"] = [round(v, 2) for v in kps]
            row[f"first_frame_keypoint_mm_{label}"] = [round(v, 2) for v in first]
        print(json.dumps(row), flush=True)
