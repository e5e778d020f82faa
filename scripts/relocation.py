"""How fast a lost track is found again on the event sequences (``+jump``, ``+leave``; docs/scenes.md).

For each sequence and seed, the mean fingertip error (mm) is taken over the frames just before the event (the
:data:`BEFORE` frames before the jump, or before the hand leaves); the track is back at the first frame from the
jump (or from the hand's return) whose fingertip error is within :data:`BACK_FACTOR` times that. The script
prints per run the error before, the frames until the track is back (``-`` where it never is within the
sequence) and the frames re-initialised, with re-initialisation on and off, then how many seeds are back within
:data:`WITHIN` frames. With ``--uninterrupted`` each seed also tracks the same motion without its event (the name
without ``+jump``/``+leave``), and a second count compares with that track over the same frames: back where the
fingertip error is within :data:`BACK_FACTOR` times the uninterrupted track's mean over the jump's frame (or the
hand's return) and the :data:`WITHIN` after it (the motion itself can be harder there than before the event).

    python scripts/relocation.py --sequence fast-motion+arm+jump-noisy --seeds 0-9 --scale 0.5
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

import hand_fit_env
import optimizers
from hand_fit_env.sequences.events import EVENT_PARTS
from hand_fit_env.settings import EnvSettings

#: frames before the event whose fingertip error is the reference
BEFORE = 5
#: back: fingertip error within this factor of the reference
BACK_FACTOR = 2.0
#: the target: back within this many frames of the jump or the return
WITHIN = 3


def tip_errors(name: str, seed: int, method: str, budget: int, scale: float,
               reinitialise: bool) -> tuple[np.ndarray, object, list[int]]:
    """One track of ``name``: the mean fingertip error per frame (mm), the sequence, the relocated frames."""
    env = EnvSettings(sequence=name, camera=hand_fit_env.Camera().scaled(scale), backend="raycast").make_env()
    try:
        result = hand_fit_env.track(env, optimizers.make(method), budget, seed=seed, reinitialise=reinitialise)
        sequence = env.unwrapped.sequence
    finally:
        env.close()
    tips = [i for i, n in enumerate(result.keypoint_names) if n.endswith("_tip")]
    relocated = [] if result.relocated_frames is None else result.relocated_frames.tolist()
    return result.keypoint_errors_mm[:, tips].mean(axis=1), sequence, relocated


def uninterrupted_name(name: str) -> str:
    """``name`` without its event part: ``fast-motion+arm+leave-noisy`` -> ``fast-motion+arm-noisy``."""
    for part in EVENT_PARTS:
        name = name.replace(part, "")
    return name


def run(name: str, seed: int, method: str, budget: int, scale: float, reinitialise: bool,
        uninterrupted: bool = False) -> dict:
    """One track of ``name``: the reference error, the frames until back, the relocated frames (and against the
    uninterrupted track, where asked)."""
    started = time.perf_counter()
    tip, sequence, relocated = tip_errors(name, seed, method, budget, scale, reinitialise)
    event = sequence.jumps[0]
    back_from = sequence.jumps[-1]  # the jump itself, or the hand's return
    before = float(np.mean(tip[event - BEFORE:event]))
    within = np.nonzero(tip[back_from:] <= BACK_FACTOR * before)[0]
    row = {"sequence": name, "seed": seed, "reinitialise": reinitialise, "before_mm": before,
           "frames_to_back": int(within[0]) if within.size else None, "relocated": relocated,
           "after_mm": [round(float(v), 1) for v in tip[back_from:back_from + 6]]}
    if uninterrupted:
        plain, _, _ = tip_errors(uninterrupted_name(name), seed, method, budget, scale, reinitialise)
        reference = float(np.mean(plain[back_from:back_from + WITHIN + 1]))
        within = np.nonzero(tip[back_from:] <= BACK_FACTOR * reference)[0]
        row.update(uninterrupted_mm=reference, frames_to_back_uninterrupted=int(within[0]) if within.size else None)
    row["seconds"] = time.perf_counter() - started
    return row


def seeds_of(text: str) -> list[int]:
    """``"0-9"`` or ``"0,3,5"`` as a list of seeds."""
    if "-" in text:
        low, high = text.split("-")
        return list(range(int(low), int(high) + 1))
    return [int(v) for v in text.split(",")]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("--sequence", default="fast-motion+arm+jump", help="comma-separated event sequences")
    parser.add_argument("--seeds", default="0-9", help="seeds, 0-9 or 0,3,5")
    parser.add_argument("--method", default="psopf-map")
    parser.add_argument("--evaluations", type=int, default=1800, help="evaluations per frame")
    parser.add_argument("--scale", type=float, default=0.5, help="camera scale (0.5: 320x240)")
    parser.add_argument("--compare", action="store_true", help="also run without re-initialisation")
    parser.add_argument("--uninterrupted", action="store_true",
                        help="also track each motion without its event and count back against that track")
    parser.add_argument("--json", default=None, help="write the runs to this file")
    args = parser.parse_args()
    runs = []
    for name in args.sequence.split(","):
        for reinitialise in (True, False) if args.compare else (True,):
            for seed in seeds_of(args.seeds):
                row = run(name, seed, args.method, args.evaluations, args.scale, reinitialise, args.uninterrupted)
                runs.append(row)
                back = "-" if row["frames_to_back"] is None else row["frames_to_back"]
                against = ""
                if args.uninterrupted:
                    other = row["frames_to_back_uninterrupted"]
                    against = (f", uninterrupted {row['uninterrupted_mm']:.1f} mm, back against it after "
                               f"{'-' if other is None else other} frames")
                print(f"{name} seed {seed} reinit {reinitialise}: before {row['before_mm']:.1f} mm, back after "
                      f"{back} frames{against}, relocated {row['relocated']}, after {row['after_mm']} "
                      f"({row['seconds']:.0f} s)", flush=True)
            rows = [r for r in runs if r["sequence"] == name and r["reinitialise"] == reinitialise]
            counts = (("frames_to_back", ""), ("frames_to_back_uninterrupted", " (against the uninterrupted)"))
            for key, label in counts:
                if key in rows[0]:
                    good = sum(r[key] is not None and r[key] <= WITHIN for r in rows)
                    print(f"== {name} reinit {reinitialise}: back within {WITHIN} frames{label} on {good}/{len(rows)} "
                          "seeds", flush=True)
    if args.json:
        with open(args.json, "w") as file:
            json.dump(runs, file, indent=1)


if __name__ == "__main__":
    main()
