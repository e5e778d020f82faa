"""Try search-method settings on the tuning seeds and frames only (never the reported seeds 0-9).

Each variant is a method name with keyword arguments (``NAME``, ``NAME(KEY=VALUE,...)`` as ``hand-fit bench
--methods`` spells it, or ``NAME:KEY=VALUE,KEY=VALUE``; JSON values; ``NAME`` may be a family member such as
``prior:psopf-es``), tracked on the first ``--frames`` frames of each ``--sequences`` with seeds ``--seeds``
(100 and 101 by default: the benchmark reports seeds 0 onwards), the command line's environment with the ray
caster (320 x 240), 1800 evaluations per frame, and the other settings as ``--env KEY=VALUE`` give them
(``gym.make`` keywords, JSON values; the paper's objective by default). The runs are one ``hand-fit bench`` (its
plan, runner and job files in ``--out``: a variant tried before is read back, not run again); it prints the mean
joint-angle error (deg) per sequence and variant, and their mean. The defaults of ``psopf-es`` were chosen on
these seeds and frames (before this script), the objective variant's ``dropout_rim_px = 2`` with it
(docs/results/benchmark.md).

    MUJOCO_GL=egl python scripts/tune_search.py psopf-es 'psopf-es(popsize=24)' --jobs 2
    MUJOCO_GL=egl python scripts/tune_search.py psopf-es cma --env dropout_rim_px=2
    MUJOCO_GL=egl python scripts/tune_search.py prior:psopf-es:prior_weight=0.1 --seeds 100,101,102,103
"""

from __future__ import annotations

import argparse
import os
import time
from typing import Any

import numpy as np

from hand_fit_env.benchmarks import bench
from hand_fit_env.benchmarks.executors import open_runner
from hand_fit_env.cli.options import method_params, parse_method_param
from optimizers.configuration import method_label, parse_method_spec, split_top_level

TUNING_SEQUENCES = ("paper-synthetic", "wrist-turn", "fast-motion-noisy", "wrist-turn-noisy")
TUNING_SEEDS = (100, 101)


def parse_params(text: str, items: list[str]) -> dict[str, Any]:
    """``["key=value", ...]`` -> ``{key: value}``, each as ``--method-param`` reads it (JSON values);
    ``ValueError`` naming ``text`` otherwise."""
    try:
        return method_params([parse_method_param(item) for item in filter(None, items)])
    except (argparse.ArgumentTypeError, ValueError) as exc:
        raise ValueError(f"{text!r}: {exc}") from None


def parse_variant(text: str) -> tuple[str, dict[str, Any]]:
    """``"name:key=value,key=value"`` or ``"name(key=value,...)"`` -> ``(name, {key: json value})``; the name
    may be a family's (``ng:NGOpt``, ``prior:psopf-es``): in the first spelling the parameters follow the last
    ``:`` (so their values hold none); a value may be a JSON list (``prior_sigma=[1,1,2]``)."""
    import optimizers

    if text.rstrip().endswith(")"):
        return parse_method_spec(text)
    name, colon, rest = text.rpartition(":")
    if not colon or ("=" not in rest and optimizers.is_known(text)):
        return text, {}
    return name, parse_params(text, split_top_level(rest))


def tune(variants: list[str], sequences: list[str], seeds: list[int], frames: int, budget: int,
         env_kwargs: dict[str, Any], out: str, jobs: int) -> dict[tuple[str, str], float]:
    """``(variant, sequence) -> mean joint-angle error (deg)`` over ``seeds``: one bench run of every variant
    (its job files in ``out``, reused where a variant ran before)."""
    from hand_fit_env.settings import CLI_DEFAULTS

    labels = {variant: method_label(*parse_variant(variant)) for variant in variants}
    env = CLI_DEFAULTS.replace(**({"backend": "raycast", "tessellation": None, "threads": 1} | env_kwargs))
    the_plan = bench.plan(list(dict.fromkeys(labels.values())), sequences, seeds=seeds,
                          evaluations_per_frame=[budget], env=env, frames=frames, out=out, plots=False)
    with bench.folder_lock(the_plan.out), open_runner(jobs) as runner:
        outcome = bench.run(the_plan, runner)
        if outcome.failures:
            job, exc = outcome.failures[0]
            raise SystemExit(f"{len(outcome.failures)} runs failed, e.g. {job.key}: {type(exc).__name__}: {exc}")
        rows, _ = bench.summarise(the_plan, outcome)
    error = {(row["method"], row["sequence"]): row["joint_angle_error_deg_mean"] for row in rows}
    return {(variant, sequence): error[label, sequence] for variant, label in labels.items() for sequence in sequences}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("variants", nargs="+", help="NAME, NAME(KEY=VALUE,...) or NAME:KEY=VALUE,... (JSON values)")
    parser.add_argument("--sequences", default=",".join(TUNING_SEQUENCES), help="comma-separated suite names")
    parser.add_argument("--seeds", default=",".join(map(str, TUNING_SEEDS)), help="comma-separated seeds")
    parser.add_argument("--frames", type=int, default=60, help="first frames of each sequence")
    parser.add_argument("--budget", type=int, default=1800, help="evaluations per frame")
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="runs at once (processes)")
    parser.add_argument("--out", default="results-tuning", help="the bench folder of the runs (reused)")
    parser.add_argument("--env", action="append", default=[], metavar="KEY=VALUE",
                        help="a gym.make keyword (JSON value), repeatable (default: none: the paper's objective)")
    args = parser.parse_args()
    env_kwargs = parse_params("--env", args.env)
    for variant in args.variants:
        parse_variant(variant)  # a typo fails before any run
    sequences = args.sequences.split(",")
    seeds = [int(s) for s in args.seeds.split(",")]
    if set(seeds) & set(range(10)):
        parser.error("seeds 0-9 are the reported ones; tune on others")
    start = time.perf_counter()
    try:
        errors = tune(args.variants, sequences, seeds, args.frames, args.budget, env_kwargs, args.out, args.jobs)
    except (ValueError, bench.FolderBusyError) as exc:
        parser.error(str(exc))
    print("| variant | " + " | ".join(sequences) + " | mean |")
    print("| --- |" + " --- |" * (len(sequences) + 1))
    for variant in args.variants:
        means = [float(errors[variant, s]) for s in sequences]
        print(f"| {variant} | " + " | ".join(f"{m:.2f}" for m in means) + f" | {np.mean(means):.2f} |")
    print(f"wall time {time.perf_counter() - start:.0f} s, seeds {seeds}, first {args.frames} frames, env {env_kwargs}")


if __name__ == "__main__":
    main()
