"""``python scripts/calibration_population.py 5,6,7,8,9 clean`` (or ``noisy``): calibration on shape-population
members 5-9 (not used when choosing the method's settings): fingertip error of psopf-refine at 1800
evaluations/frame with the default shape and with the calibrated one, clean and noisy."""
import json
import sys
import time

import numpy as np

import hand_fit_env
import optimizers
from hand_fit_env import CLI_DEFAULTS
from hand_fit_env.calibration import calibrate
from hand_fit_env.sequences import SUITE_ENTRIES, population_shape

rows = []
members = [int(a) for a in sys.argv[1].split(",")]
noisy = sys.argv[2] == "noisy"
for k in members:
    name = f"{SUITE_ENTRIES[k % 4].name}@shape{k}" + ("-noisy" if noisy else "")
    base = CLI_DEFAULTS.replace(sequence=name, backend="raycast", tessellation=None)
    cal = calibrate(base, seed=0)
    truth = population_shape(k)
    row = {"sequence": name, "calibration_s": round(cal.seconds, 1), "E_before": round(cal.error_before, 3),
           "E_after": round(cal.error_after, 3),
           "length_error_pct_default": round(100 * float(np.mean(np.abs(1 / truth.lengths - 1))), 2),
           "length_error_pct_calibrated": round(100 * float(np.mean(np.abs(cal.shape.lengths / truth.lengths - 1))), 2)}
    for label, shape in (("default", None), ("calibrated", cal.shape)):
        env = base.replace(shape=shape).make_env()
        try:
            t0 = time.perf_counter()
            r = hand_fit_env.track(env, optimizers.make("psopf-refine"), 1800, seed=1)
            s = r.summary()
        finally:
            env.close()
        row[f"tip_mm_{label}"] = round(s["tip_error_mm_mean"], 2)
        row[f"keypoint_mm_{label}"] = round(s["keypoint_error_mm_mean"], 2)
        row[f"joint_deg_{label}"] = round(s["joint_angle_error_deg_mean"], 2)
        row[f"track_s_{label}"] = round(time.perf_counter() - t0, 1)
    rows.append(row)
    print(json.dumps(row), flush=True)
