"""``python scripts/calibration_foreign.py shadow-hand,shadow-hand+arm-noisy [psopf-refine,psopf-map]``: another
project's hand (shadow-hand, with or without its forearm): keypoint and fingertip errors of each method (default
psopf-refine), 1800 evaluations/frame, ray caster, 320x240, default shape vs calibrated (calibration seed 0,
tracking seeds 1-3; with ``--tuning`` the tuning seeds: calibration seed 100, tracking seeds 101-103).
``--model-forearm``: the tracked model with its forearm part (``EnvSettings.model_forearm``)."""
import json
import sys

import hand_fit_env
import optimizers
from hand_fit_env import CLI_DEFAULTS
from hand_fit_env.calibration import calibrate

model_forearm, tuning = "--model-forearm" in sys.argv, "--tuning" in sys.argv
args = [a for a in sys.argv[1:] if a not in ("--model-forearm", "--tuning")]
calibration_seed, tracking_seeds = (100, (101, 102, 103)) if tuning else (0, (1, 2, 3))
methods = args[1].split(",") if len(args) > 1 else ["psopf-refine"]
for name in args[0].split(","):
    base = CLI_DEFAULTS.replace(sequence=name, backend="raycast", tessellation=None, camera=None,
                                model_forearm=model_forearm)
    cal = calibrate(base, seed=calibration_seed)
    for method in methods:
        row = {"sequence": name, "method": method, "calibration_s": round(cal.seconds, 1),
               "E_before": round(cal.error_before, 2), "E_after": round(cal.error_after, 2),
               "shape": cal.shape.to_json()}
        for label, shape in (("default", None), ("calibrated", cal.shape)):
            tips, kps, first = [], [], []
            for seed in tracking_seeds:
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
