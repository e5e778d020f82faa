"""The single-frame problem suite (hand_fit_env.problems, 96 instances at 320 x 240) solved through the plain
function by SciPy's Nelder-Mead, pycma's fmin2 and nevergrad's NGOpt, and by our psopf, pso and cma through
the ask/tell protocol (optimizers.tracking.search_frame), each with the instance's 1800 evaluations; every
scored value watched (optimizers.tracking.Anytime), so all methods share one ECDF of fixed-target runtimes
(targets reference + 10 .. 0.01, hand_fit_env.benchmarks.anytime): ``python scripts/problem_suite.py [--out
DIR] [--instances N]``. Writes ``DIR/problem_suite.json``, ``.md``, ``ecdf.png`` and ``DIR/ioh/`` (the runs in
the IOHprofiler format, as ``hand-fit export`` writes a bench folder's: a function per instance, the seed as
the instance)."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

import optimizers
from hand_fit_env.benchmarks.anytime import GRID, TARGET_DELTAS, average_runtime, ecdf, runtimes
from hand_fit_env.benchmarks.ioh_export import write_runs
from hand_fit_env.benchmarks.jobs import portable_name
from hand_fit_env.problems import FrameProblem, suite_instances
from optimizers.protocol import SearchSpace
from optimizers.tracking import Anytime, search_frame


def scipy_nelder_mead(f, watched, budget, seed):
    from scipy.optimize import minimize

    minimize(lambda x: watched(x[None, :])[0], f.start, method="Nelder-Mead",
             bounds=list(zip(f.lower, f.upper, strict=True)), options={"maxfev": budget})


def pycma(f, watched, budget, seed):
    import cma

    cma.fmin2(lambda x: float(watched(np.asarray(x)[None, :])[0]), f.start, 5.0,
              {"maxfevals": budget, "bounds": [list(f.lower), list(f.upper)], "verbose": -9, "seed": seed + 1})


def nevergrad_ngopt(f, watched, budget, seed):
    import nevergrad as ng

    parametrization = ng.p.Array(init=f.start).set_bounds(f.lower, f.upper)
    parametrization.random_state = np.random.RandomState(seed)
    ng.optimizers.NGOpt(parametrization=parametrization, budget=budget).minimize(
        lambda x: float(watched(np.asarray(x)[None, :])[0]))


def ours(name):
    def run(f, watched, budget, seed):
        optimizer = optimizers.make(name)
        space = SearchSpace(f.lower, f.upper, f.dof_names, np.arange(6, f.dimension))
        optimizer.start(space, f.start, budget, np.random.default_rng(seed))
        search_frame(optimizer, watched, space, budget)
    return run


METHODS = {"scipy:Nelder-Mead": scipy_nelder_mead, "pycma:fmin2": pycma, "nevergrad:NGOpt": nevergrad_ngopt,
           "psopf": ours("psopf"), "pso": ours("pso"), "cma": ours("cma")}


class BestPose:
    """``f`` on poses clipped to its box, remembering the best pose scored within the budget (``pose``)."""

    def __init__(self, f: FrameProblem) -> None:
        self._f, self._scored, self._best = f, 0, np.inf
        self.pose = f.start

    def __call__(self, poses: np.ndarray) -> np.ndarray:
        clipped = np.clip(poses, self._f.lower, self._f.upper)
        values = np.atleast_1d(self._f(clipped))
        within = values[: max(0, self._f.budget - self._scored)]
        if within.size and within.min() < self._best:
            self._best, self.pose = float(within.min()), clipped.reshape(len(values), -1)[int(within.argmin())]
        self._scored += values.size
        return values


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("results/problem-suite"),
                        help="(default: results/problem-suite)")
    parser.add_argument("--instances", type=int, default=96, help="the first N of the suite (default: 96)")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    times = {m: [] for m in METHODS}
    spent = {m: [] for m in METHODS}
    seconds = {m: 0.0 for m in METHODS}
    ioh_runs = {}
    for number, instance in enumerate(suite_instances()[: args.instances], start=1):
        with FrameProblem(instance) as f:
            targets = (f.reference_value + TARGET_DELTAS)[None, :]
            for method, run in METHODS.items():
                best = BestPose(f)
                watched = Anytime(best)
                start = time.perf_counter()
                run(f, watched, f.budget, instance.seed)
                seconds[method] += time.perf_counter() - start
                rows = watched.points(1)
                rows = rows[rows[:, 1] <= f.budget]  # what a method scored beyond the budget does not count
                times[method].append(runtimes(rows, targets)[0])
                spent[method].append(min(f.budget, watched.spent))
                name = portable_name(f"{instance.sequence}_f{instance.frame}_{instance.start}")
                ioh_runs[(method, number, name)] = [{"instance": instance.seed, "evals": spent[method][-1],
                                                     "rows": rows, "x": best.pose}]
    entries = []
    for method in METHODS:
        all_times, all_spent = np.array(times[method]), np.array(spent[method], dtype=np.float64)
        art, successes = average_runtime(all_times, all_spent)
        grid = GRID[GRID <= 1800]
        entries.append({"method": method, "pairs": len(all_times), "aRT": art.tolist(), "successes": successes.tolist(),
                        "grid": grid.tolist(), "ecdf": ecdf(all_times, grid).tolist(),
                        "seconds": round(seconds[method], 1)})
    write_runs(args.out / "ioh", ioh_runs, "scripts/problem_suite.py")
    (args.out / "problem_suite.json").write_text(json.dumps({"target_deltas": TARGET_DELTAS.tolist(),
                                                             "entries": entries}, indent=1) + "\n")
    lines = ["| method | " + " | ".join(f"+{d:.2g}" for d in TARGET_DELTAS) + " | seconds |",
             "| --- " * (len(TARGET_DELTAS) + 2) + "|"]
    for e in entries:
        cells = [("-" if not np.isfinite(a) else f"{a:.0f}") + f" ({s}/{e['pairs']})"
                 for a, s in zip(e["aRT"], e["successes"], strict=True)]
        lines.append(f"| {e['method']} | " + " | ".join(cells) + f" | {e['seconds']} |")
    (args.out / "problem_suite.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=(7, 4), dpi=100)
    FigureCanvasAgg(figure)
    axes = figure.add_subplot()
    for e in entries:
        axes.plot(e["grid"], 100 * np.asarray(e["ecdf"]), label=e["method"], linewidth=1.2)
    axes.set_xscale("log")
    axes.set_xlabel("evaluations")
    axes.set_ylabel("(instance, target) pairs solved (%)")
    axes.set_ylim(0, 100)
    axes.set_title(f"single-frame suite, {len(times['psopf'])} instances, targets reference + 10..0.01", fontsize=9)
    axes.grid(alpha=0.3, which="both")
    axes.legend(fontsize=8)
    figure.tight_layout()
    figure.savefig(args.out / "ecdf.png")


if __name__ == "__main__":
    main()
