"""The matching error along one joint group: does the objective hold that group at the truth?

For each sequence, every frame is observed as the tracker sees it (``env.reset(seed=--seed)``: the same noise
draws as a tracking run of that seed) and, on it, the pose ``base + delta`` is scored for each offset ``delta``
(degrees, or mm for the translation group) added to **every DOF of the group together**:

- ``--at truth`` (the default): ``base`` is the ground truth and the truth is committed after each frame (so
  ``Em`` is taken against the true previous pose);
- ``--at estimate --estimates DIR``: ``base`` is a tracker's estimate, read from the bench job files in
  ``DIR`` (``hand-fit bench --out``'s ``jobs/``) of ``--method``, ``--budget`` and ``--seed``, and the estimates are
  committed (``Em`` against the tracker's own previous estimate). The truth's group angles are also put
  into the estimate and scored (the ``truth's group`` column).

Offsets that leave the joint limits are not scored for that frame (a column scored on no frame shows ``-``);
the truth's whole pose is scored beside the estimate too (``truth: E lower``). It prints, per sequence, the mean rise of
``E`` over ``E(base)`` at each offset, the mean and median offset of the lowest ``E`` per frame, and how often
that offset is 0; ``--out`` also gets the per-frame values (``slice.npz``). With the paper's objective by default;
``--env KEY=VALUE`` (``gym.make`` keywords, JSON values) changes it, e.g. ``--env dropout_rim_px=2``.

    MUJOCO_GL=egl python scripts/joint_slice.py --sequences crossing-fingers-noisy crossing-fingers
    MUJOCO_GL=egl python scripts/joint_slice.py --at estimate --estimates results/jobs --method prior:psopf-es
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from hand_fit_env.benchmarks.jobs import job_files, job_stem
from hand_fit_env.cli.options import method_params, parse_method_param
from hand_fit_env.settings import CLI_DEFAULTS


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("--sequences", nargs="+", default=["crossing-fingers-noisy", "fast-motion-noisy"],
                        help="suite sequence names")
    parser.add_argument("--group", default="dip", help="a joint group of HandModel.dof_groups()")
    parser.add_argument("--offsets", default="-20:20:2", help="START:STOP:STEP of the offsets (inclusive)")
    parser.add_argument("--seed", type=int, default=0, help="the sensor noise's seed (env.reset)")
    parser.add_argument("--frames", type=int, default=None, help="only the first N frames (default: all)")
    parser.add_argument("--at", choices=("truth", "estimate"), default="truth", help="the pose the slice is around")
    parser.add_argument("--estimates", type=Path, default=None, help="bench jobs folder (with --at estimate)")
    parser.add_argument("--method", default="prior:psopf-es", help="the method whose bench job files are read")
    parser.add_argument("--budget", type=int, default=1800, help="evaluations per frame in the job files' names")
    parser.add_argument("--env", type=parse_method_param, action="append", default=[], metavar="KEY=VALUE",
                        help="a gym.make keyword (JSON value), repeatable (default: the paper's objective)")
    parser.add_argument("--out", type=Path, default=None, help="folder for slice.npz (default: none)")
    args = parser.parse_args(argv)
    if args.at == "estimate" and args.estimates is None:
        parser.error("--at estimate needs --estimates DIR")
    return args


def offsets_of(text: str) -> np.ndarray:
    """``"START:STOP:STEP"`` -> the offsets from START to STOP inclusive; a ``ValueError`` naming the text."""
    try:
        start, stop, step = (float(v) for v in text.split(":"))
    except ValueError:
        raise ValueError(f"--offsets must be START:STOP:STEP, got {text!r}") from None
    if step <= 0 or stop < start or not start <= 0 <= stop:
        raise ValueError(f"--offsets needs STEP > 0 and START <= 0 <= STOP, got {text!r}")
    offsets = np.round(np.arange(start, stop + step / 2, step), 9)
    if not np.any(offsets == 0):  # every slice is taken relative to E at offset 0
        raise ValueError(f"--offsets must step through 0 (START a multiple of STEP), got {text!r}: {offsets.tolist()}")
    return offsets


def slice_sequence(name: str, group: str, offsets: np.ndarray, seed: int, estimates: np.ndarray | None,
                   env_kwargs: dict[str, Any], frames: int | None = None) -> dict[str, np.ndarray]:
    """``rise`` ``(T, O)`` E(base + offset) - E(base) (NaN off the limits), ``best`` ``(T,)`` the offset of the
    lowest E, and with estimates ``truth_group_rise`` ``(T,)`` E(estimate with the truth's group) - E(estimate)
    and ``truth_rise`` ``(T,)`` E(truth) - E(estimate) (each against the tracker's previous estimate)."""
    settings = CLI_DEFAULTS.replace(**({"sequence": name, "backend": "raycast", "tessellation": None, "threads": 1}
                                       | env_kwargs))
    env = settings.make_env()
    try:
        base_env = env.unwrapped
        truth = np.asarray(base_env.sequence.ground_truth, np.float64)
        groups = base_env.model.dof_groups()
        if group not in groups:
            raise ValueError(f"--group must be one of {', '.join(groups)}, got {group!r}")
        index = groups[group]
        lower, upper = base_env.model.lower, base_env.model.upper
        bases = (truth if estimates is None else estimates)[:frames]
        env.reset(seed=seed)
        rise, best, truth_group, truth_whole = [], [], [], []
        for t in range(bases.shape[0]):
            poses = np.repeat(bases[t][None], offsets.shape[0], axis=0)
            poses[:, index] += offsets[:, None]
            inside = np.all((poses >= lower) & (poses <= upper), axis=1)
            errors = np.full(offsets.shape[0], np.nan)
            errors[inside] = base_env.evaluate(poses[inside])
            rise.append(errors - errors[offsets == 0])
            best.append(offsets[np.nanargmin(errors)])
            if estimates is not None:
                swapped = bases[t].copy()
                swapped[index] = truth[t][index]
                pair = base_env.evaluate(np.stack([swapped, truth[t]]))
                truth_group.append(pair[0] - errors[offsets == 0][0])
                truth_whole.append(pair[1] - errors[offsets == 0][0])
            env.step(bases[t])
    finally:
        env.close()
    out = {"rise": np.array(rise), "best": np.array(best)}
    if estimates is not None:
        out["truth_group_rise"], out["truth_rise"] = np.array(truth_group), np.array(truth_whole)
    return out


def main(argv: list[str] | None = None) -> None:
    args = parse_args(argv)
    offsets, env_kwargs = offsets_of(args.offsets), method_params(args.env)
    shown = offsets[np.isin(offsets, np.round(np.linspace(offsets[0], offsets[-1], 11), 9))]
    head = " | ".join(f"{v:+g}" for v in shown)
    extra = " | truth's group: E lower % | truth: E lower % |" if args.at == "estimate" else " |"
    print(f"{args.group} moved around the {args.at}, seed {args.seed}, env {env_kwargs}: the mean rise of E over "
          f"E({args.at}) at each offset, the offset of the lowest E")
    print(f"| sequence | {head} | best offset mean / median | best at 0 %{extra}")
    print("| --- |" + " --- |" * (shown.shape[0] + 2 + 2 * (args.at == "estimate")))
    saved = {}
    for name in args.sequences:
        estimates = None
        if args.at == "estimate":
            found = job_files(args.estimates, job_stem(name, args.method, args.budget, args.seed))
            if len(found) != 1:
                raise SystemExit(f"{args.estimates}: {len(found)} job files of {name}, {args.method}, budget "
                                 f"{args.budget}, seed {args.seed} (expected one): {[p.name for p in found]}")
            estimates = np.load(found[0])["estimates"]
        result = slice_sequence(name, args.group, offsets, args.seed, estimates, env_kwargs, args.frames)
        saved.update({f"{name}/{k}": v for k, v in result.items()})
        rise = result["rise"]
        scored = np.sum(np.isfinite(rise), axis=0)
        mean_rise = np.where(scored > 0, np.nansum(rise, axis=0) / np.maximum(scored, 1), np.nan)
        cells = [f"{mean_rise[offsets == v][0]:+.3f}" if np.isfinite(mean_rise[offsets == v][0]) else "-"
                 for v in shown]
        best = result["best"]
        row = (f"| {name} | " + " | ".join(cells) + f" | {best.mean():+.1f} / {np.median(best):+.1f}"
               f" | {100 * np.mean(best == 0):.0f} |")
        if estimates is not None:
            row += (f" {100 * np.mean(result['truth_group_rise'] < 0):.0f} |"
                    f" {100 * np.mean(result['truth_rise'] < 0):.0f} |")
        print(row)
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        np.savez(args.out / "slice.npz", offsets=offsets, **saved)


if __name__ == "__main__":
    main()
