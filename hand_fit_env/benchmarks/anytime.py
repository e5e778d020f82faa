"""How fast a method gets there: anytime curves and fixed-target runtimes from the jobs' anytime data, as the
black-box optimisation field reads a benchmark (COCO/BBOB: Hansen et al., "COCO: a platform for comparing
continuous optimizers in a black-box setting", 2021; IOHprofiler: Doerr et al. 2018).

Each job file holds, per frame, the best ``E`` after each evaluation that improved it
(:attr:`~hand_fit_env.results.TrackResult.anytime`). Here:

- **reference** per frame and seed: ``E`` of the ground truth, scored by an environment of the job's settings
  stepped on the truth (so the frame is observed as by a tracker that got every earlier frame right); without
  ground truth, the lowest ``E`` any method of the folder reached in that frame and seed;
- **targets** per frame: reference + delta for each delta of :data:`TARGET_DELTAS` (E's units; COCO's
  10^2..10^-8 precisions, cut to the range E's noise leaves meaningful);
- **runtime** of a (frame, target) pair: the evaluations spent in the frame until its best first reached the
  target, censored at the evaluations the frame had (a frame that never reached it is unsuccessful); with
  ground truth the first frame is left out (it starts at the truth, so every method solves it at once);
- **aRT** per target (COCO's average runtime): the evaluations of all pairs, successful ones up to their success
  and unsuccessful ones in full, divided by the successes (``inf`` without one);
- **ECDF**: the fraction of all (frame, target) pairs solved within ``x`` evaluations, ``x`` on a log grid;
- **anytime curve**: per frame the best ``E`` minus the reference after ``x`` evaluations, its median and
  interquartile range over frames and seeds.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from hand_fit_env.files import write_atomic

#: target precisions above the reference, in E's units: 10, 3.2, 1, 0.32, 0.1, 0.032, 0.01
TARGET_DELTAS = 10.0 ** np.arange(1.0, -2.01, -0.5)
#: evaluations at which curves are read: 1 to 10^5 in 41 log steps (cut at the budget)
GRID = np.unique(np.round(np.logspace(0, 5, 41)).astype(int))


def best_so_far(anytime: np.ndarray, frames: int, grid: np.ndarray = GRID) -> np.ndarray:
    """``(frames, G)``: per frame the best ``E`` after ``grid`` evaluations (NaN before its first)."""
    out = np.full((frames, grid.size), np.nan)
    for t in range(frames):
        rows = anytime[anytime[:, 0] == t]
        if rows.size:
            at = np.searchsorted(rows[:, 1], grid, side="right") - 1
            out[t] = np.where(at >= 0, rows[np.maximum(at, 0), 2], np.nan)
    return out


def runtimes(anytime: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """``(T, K)``: per frame and target (``targets`` ``(T, K)``), the evaluations until the frame's best first
    reached the target; ``inf`` where it never did."""
    out = np.full(targets.shape, np.inf)
    for t in range(targets.shape[0]):
        rows = anytime[anytime[:, 0] == t]
        for k, target in enumerate(targets[t]):
            hit = np.flatnonzero(rows[:, 2] <= target)
            if hit.size:
                out[t, k] = rows[hit[0], 1]
    return out


def average_runtime(times: np.ndarray, spent: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """COCO's aRT per target and the successes: ``times`` ``(R, K)`` runtimes of ``R`` (run, frame) pairs,
    ``spent`` ``(R,)`` the evaluations each frame had."""
    solved = np.isfinite(times)
    evaluations = np.where(solved, times, spent[:, None]).sum(axis=0)
    successes = solved.sum(axis=0)
    with np.errstate(divide="ignore"):
        return np.where(successes > 0, evaluations / np.maximum(successes, 1), np.inf), successes


def ecdf(times: np.ndarray, grid: np.ndarray = GRID) -> np.ndarray:
    """``(G,)``: the fraction of all (pair, target) entries of ``times`` solved within ``grid`` evaluations."""
    flat = times.reshape(-1)
    return np.array([np.mean(flat <= g) for g in grid]) if flat.size else np.full(grid.size, np.nan)


def reference_values(job: Any) -> np.ndarray | None:
    """``(T,)`` ``E`` of the ground truth per frame, in an environment of ``job``'s settings reset with its seed
    and stepped on the truth; ``None`` without ground truth."""
    return references_by_seed(job.env, job.frames, [job.seed])[job.seed]


def references_by_seed(settings: Any, frames: int | None, seeds: list[int]) -> dict[int, np.ndarray | None]:
    """:func:`reference_values` of each of ``seeds`` for jobs of ``settings`` (an
    :class:`~hand_fit_env.settings.EnvSettings`) over ``frames`` frames (``None``: all), from one environment
    reset with each seed in turn (a reset makes the frames and their noise those of the seed alone)."""
    env = settings.make_env()
    try:
        base = env.unwrapped
        truth = base.sequence.ground_truth
        if truth is None:
            return {seed: None for seed in seeds}
        count = len(truth) if frames is None else min(frames, len(truth))
        out = {}
        for seed in seeds:
            base.reset(seed=seed)
            values = []
            for t in range(count):
                values.append(float(base.evaluate(truth[t][None, :])[0]))
                if t + 1 < count:
                    base.step(truth[t])
            out[seed] = np.array(values)
        return out
    finally:
        env.close()


def summarise_anytime(results: list[tuple[Any, Any]], references: dict[tuple[str, int], np.ndarray | None],
                      grid: np.ndarray = GRID) -> list[dict[str, Any]]:
    """One entry per (sequence label, budget, method) with anytime data: the reference's kind, the targets,
    aRT and successes per target, the ECDF and the anytime curve's median and quartiles on ``grid``.
    ``references``: ``(job.label, seed) -> (T,)`` the truth's E (:func:`reference_values`) or ``None``."""
    usable = [(job, r) for job, r in results if getattr(r, "anytime", None) is not None]
    best_any: dict[tuple[str, int, int], np.ndarray] = {}  # (label, budget, seed) -> per frame, any method
    for job, result in usable:
        key = (job.label, job.evaluations_per_frame, job.seed)
        final = best_so_far(result.anytime, result.num_frames, np.array([np.iinfo(np.int64).max]))[:, 0]
        best_any[key] = final if key not in best_any else np.fmin(best_any[key], final)
    groups: dict[tuple[str, int, str], list[tuple[Any, Any]]] = {}
    for job, result in usable:
        groups.setdefault((job.label, job.evaluations_per_frame, job.method), []).append((job, result))
    entries = []
    for (label, budget, method), members in groups.items():
        cut = grid[grid <= max(int(r.evaluations.max()) for _, r in members)]
        times, spent, gaps, kinds = [], [], [], set()
        for job, result in members:
            reference = references.get((job.label, job.seed))
            if reference is None:
                reference, kind = best_any[(label, budget, job.seed)], "best of any method"
            else:
                reference, kind = reference[: result.num_frames], "ground truth"
            kinds.add(kind)
            targets = reference[:, None] + TARGET_DELTAS[None, :]
            first = 1 if kind == "ground truth" else 0  # frame 0 starts at the truth there: solved at once
            times.append(runtimes(result.anytime, targets)[first:])
            spent.append(result.evaluations.astype(np.float64)[first:])
            gaps.append((best_so_far(result.anytime, result.num_frames, cut) - reference[:, None])[first:])
        times_all, spent_all, gaps_all = np.concatenate(times), np.concatenate(spent), np.concatenate(gaps)
        art, successes = average_runtime(times_all, spent_all)
        with np.errstate(all="ignore"):
            quartiles = np.nanpercentile(gaps_all, [25, 50, 75], axis=0)
        entries.append({
            "sequence": label, "evaluations_per_frame": budget, "method": method, "seeds": len(members),
            "backend": ", ".join(sorted({job.env.backend for job, _ in members})),
            "reference": " / ".join(sorted(kinds)), "target_deltas": TARGET_DELTAS.tolist(),
            "aRT": [float(v) for v in art], "successes": [int(v) for v in successes], "pairs": int(times_all.shape[0]),
            "grid": cut.tolist(), "ecdf": ecdf(times_all, cut).tolist(),
            "gap_q25": quartiles[0].tolist(), "gap_median": quartiles[1].tolist(), "gap_q75": quartiles[2].tolist(),
        })
    return entries


def markdown(entries: list[dict[str, Any]]) -> str:
    """The aRT table: per sequence and method, aRT (evaluations) to reach reference + delta, with the successes
    out of the (frame, seed) pairs."""
    if not entries:
        return ""
    deltas = entries[0]["target_deltas"]
    lines = ["Fixed-target runtimes: aRT (COCO's average runtime, evaluations) to reach reference + delta in each "
             "frame; successes / (frames x seeds) in brackets; reference: the truth's E, else the best E any method "
             "reached in that frame.", "",
             "| sequence | method | evaluations/frame | reference | " + " | ".join(f"+{d:.2g}" for d in deltas) + " |",
             "| --- " * (4 + len(deltas)) + "|"]
    for e in entries:
        cells = [("-" if not np.isfinite(a) else f"{a:.0f}") + f" ({s}/{e['pairs']})"
                 for a, s in zip(e["aRT"], e["successes"], strict=True)]
        lines.append(f"| {e['sequence']} | {e['method']} | {e['evaluations_per_frame']} | {e['reference']} | "
                     + " | ".join(cells) + " |")
    return "\n".join(lines)


def write_anytime(out: Path, entries: list[dict[str, Any]], plots: bool) -> list[Path]:
    """``anytime.json`` (every entry), ``anytime.md`` (the aRT table) and, with ``plots``, per sequence and
    budget ``anytime-<sequence>-e<budget>.png`` (median and quartiles of best E minus the reference against
    evaluations, log-log) and ``ecdf-<sequence>-e<budget>.png``."""
    if not entries:
        return []
    written = [write_atomic(out / "anytime.json", json.dumps({"entries": entries}, indent=1) + "\n"),
               write_atomic(out / "anytime.md", markdown(entries) + "\n")]
    if plots:
        from hand_fit_env.benchmarks.plots import anytime_plots

        written += anytime_plots(out, entries)
    return written
