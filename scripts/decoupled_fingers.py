"""What a DIP-PIP coupling prior costs where the fingers do not move on its line.

Every synthetic sequence of this project was written with each finger's distal joint at about half to two
thirds of its middle joint, the coupling ``psopf-map``'s prior pulls towards. This script draws the
fast-motion sequence's motion (its 51 frames, the paper's key poses) with the distal joints decoupled:

- ``straight``: every DIP held at 5 deg while the PIP flexes to 80 (up to 48 deg off the 2/3 line);
- ``hooked``: every DIP at the PIP's own angle (within its limit of 80 deg; up to 27 deg off the line);

clean and with the default sensor noise, and tracks each with the given methods at the benchmark's
settings (320 x 240, the ray caster, 1800 evaluations per frame, one thread). It prints, per sequence and
method, the mean over seeds of the joint-angle error (deg), the DIP joints' error (deg) and the fingertip
error (mm), with the Wilcoxon p of the paired comparison with the first method.

    MUJOCO_GL=egl python scripts/decoupled_fingers.py --methods psopf-map,prior:psopf-es,psopf-es,cma --seeds 10
"""

from __future__ import annotations

import argparse
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np

import hand_fit_env

MODES = ("straight", "hooked")
STRAIGHT_DIP_DEG = 5.0


def decoupled_poses(poses: np.ndarray, dof_names: tuple[str, ...], upper: np.ndarray, mode: str) -> np.ndarray:
    """``(T, D)`` ``poses`` with every finger's ``<f>_dip_flex`` replaced as ``mode`` says (module docstring),
    within the DIP's upper limit ``upper``; the other DOF unchanged."""
    from optimizers.motion_prior import coupled_joints

    if mode not in MODES:
        raise ValueError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
    dip, pip = coupled_joints(tuple(dof_names))
    out = np.array(poses, dtype=np.float64)
    out[:, dip] = STRAIGHT_DIP_DEG if mode == "straight" else np.minimum(out[:, pip], upper[dip])
    return out


def run_one(task: tuple[str, bool, str, int, int]) -> dict[str, Any]:
    """Tracks one (mode, noisy, method, seed, budget); returns its mean errors."""
    import gymnasium as gym

    import optimizers
    from hand_fit_env.camera import Camera
    from hand_fit_env.model import HandModel
    from hand_fit_env.noise import SensorNoise
    from hand_fit_env.sequences import make_sequence
    from hand_fit_env.sequences.synthetic import SyntheticSequence
    from optimizers.motion_prior import coupled_joints

    mode, noisy, method, seed, budget = task
    model = HandModel()
    truth = decoupled_poses(make_sequence("fast-motion", model).ground_truth, model.dof_names, model.upper, mode)
    name = f"fast-motion-{mode}" + ("-noisy" if noisy else "")
    sequence = SyntheticSequence(truth, name=name, noise=SensorNoise() if noisy else None)
    env = gym.make("HandFit-v0", sequence=sequence, backend="raycast", threads=1, camera=Camera().scaled(0.5))
    try:
        result = hand_fit_env.track(env, optimizers.make(method), evaluations_per_frame=budget, seed=seed)
    finally:
        env.close()
    dip, _ = coupled_joints(model.dof_names)
    summary = result.summary()
    return {"sequence": name, "method": method, "seed": seed, "deg": summary["joint_angle_error_deg_mean"],
            "dip": float(np.abs(result.estimates[:, dip] - truth[:, dip]).mean()),
            "tips": summary["tip_error_mm_mean"]}


def table(rows: list[dict[str, Any]], methods: list[str]) -> str:
    """Markdown: per sequence, per method, deg / DIP deg / tips mm (means over seeds), p against the first."""
    from hand_fit_env.benchmarks.stats import wilcoxon_signed_rank

    lines = ["| sequence | " + " | ".join(f"{m}: deg / DIP / tips mm" + ("" if k == 0 else " (p)")
                                          for k, m in enumerate(methods)) + " |",
             "| --- " * (len(methods) + 1) + "|"]
    for name in dict.fromkeys(r["sequence"] for r in rows):
        values = {m: sorted((r for r in rows if r["sequence"] == name and r["method"] == m), key=lambda r: r["seed"])
                  for m in methods}
        cells = []
        for k, m in enumerate(methods):
            parts = []
            for unit in ("deg", "dip", "tips"):
                mine = np.array([r[unit] for r in values[m]])
                text = f"{mine.mean():.2f}"
                if k > 0 and len(mine) >= 2:
                    first = np.array([r[unit] for r in values[methods[0]]])
                    text += f" ({wilcoxon_signed_rank(mine - first)[1]:.3f})"
                parts.append(text)
            cells.append(" / ".join(parts))
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("--methods", default="psopf-map,prior:psopf-es,psopf-es",
                        help="comma-separated optimizer names; p values against the first")
    parser.add_argument("--seeds", type=int, default=10, help="seeds 0 .. N-1")
    parser.add_argument("--modes", default=",".join(MODES), help=f"comma-separated, of {', '.join(MODES)}")
    parser.add_argument("--budget", type=int, default=1800, help="evaluations per frame")
    parser.add_argument("--jobs", type=int, default=2, help="runs at once (processes)")
    args = parser.parse_args(argv)
    args.methods = [m for m in args.methods.split(",") if m]
    args.modes = [m for m in args.modes.split(",") if m]
    for mode in args.modes:
        if mode not in MODES:
            parser.error(f"--modes: {mode!r} is not one of {', '.join(MODES)}")
    if args.seeds < 1 or args.jobs < 1:
        parser.error("--seeds and --jobs must be at least 1")
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    tasks = [(mode, noisy, method, seed, args.budget) for mode in args.modes for noisy in (False, True)
             for method in args.methods for seed in range(args.seeds)]
    with ProcessPoolExecutor(args.jobs) as pool:
        rows = list(pool.map(run_one, tasks))
    print(table(rows, args.methods))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
