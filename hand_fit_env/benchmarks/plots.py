"""PNG plots of a benchmark (matplotlib, the optional extra ``hand-fit-env[bench]``).

- ``matching_error-<sequence>-e<budget>.png``: matching error per frame per method
  (the paper's Fig. 5a): the mean over seeds, the band from the lowest to the highest seed;
- ``joint_error-<sequence>-e<budget>.png``: joint-angle error per frame (Fig. 5b), where
  the sequence has ground truth;
- ``mean_error-<sequence>.png``: bar chart of each method's mean error with the spread
  across seeds as error bars, grouped by budget;
- ``budget_sweep-<sequence>.png``: mean error against evaluations per frame, where
  several budgets were run;
- ``keypoint_error-<sequence>-e<budget>.png`` (mean 3-D keypoint error per frame, mm) and
  ``keypoint_curve-<sequence>-e<budget>.png`` (the field's curve: the fraction of frames whose worst
  keypoint is within x mm, 0-80 mm), where the sequence has keypoints.

Figures are made with ``matplotlib.figure.Figure`` and the Agg canvas directly, so no
global pyplot state or display is touched.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from hand_fit_env.benchmarks.jobs import BenchJob, sequence_stem
from hand_fit_env.files import atomic_path
from hand_fit_env.results import CURVE_THRESHOLDS_MM


def check_available() -> None:
    """Raise ``ImportError`` with the install hint if matplotlib is missing."""
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        raise ImportError("plots need matplotlib: pip install 'hand-fit-env[bench]', or pass --no-plots") from None


def _figure(width: float = 7.0, height: float = 4.0):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=(width, height), dpi=100)
    FigureCanvasAgg(figure)
    return figure


def _save(figure, axes, path: Path) -> Path:
    """Errors start at 0, light grid, legend; write the PNG."""
    axes.set_ylim(bottom=0)
    axes.grid(alpha=0.3)
    axes.legend(fontsize=8)
    figure.tight_layout()
    with atomic_path(path) as temporary:
        figure.savefig(temporary)
    return path


def _slug(sequence: str) -> str:
    return sequence_stem(sequence)


#: the colours (matplotlib's tab10) of the built-in methods, the same in every plot and run
METHOD_COLOURS = {
    "pf": "#7f7f7f", "pso": "#1f77b4", "psopf": "#ff7f0e", "psopf-sa": "#bcbd22", "psopf-pr": "#8c564b",
    "psopf-plain": "#e377c2", "psopf-refine": "#2ca02c", "cma": "#d62728", "ng:NGOpt": "#9467bd",
    "ng:TwoPointsDE": "#17becf", "psopf-es": "#000000",
}
_OTHER_COLOURS = ("#aec7e8", "#ffbb78", "#98df8a", "#ff9896", "#c5b0d5", "#c49c94", "#f7b6d2", "#c7c7c7",
                  "#dbdb8d", "#9edae5", "#393b79", "#637939", "#8c6d31", "#843c39", "#7b4173")


def method_colour(method: str) -> str:
    """The colour of ``method`` in every plot: :data:`METHOD_COLOURS`, else one picked by a digest of its name
    (stable across runs and whatever other methods are plotted)."""
    if method in METHOD_COLOURS:
        return METHOD_COLOURS[method]
    return _OTHER_COLOURS[int(hashlib.sha256(method.encode()).hexdigest(), 16) % len(_OTHER_COLOURS)]


def write_plots(out: Path, results: Sequence[tuple[BenchJob, Any]], rows: list[dict[str, Any]],
                methods: Sequence[str]) -> list[Path]:
    """Write every plot that the finished jobs support into ``out``; returns the paths."""
    check_available()
    written = []
    for sequence in sorted({job.label for job, _ in results}):
        mine = [(j, r) for j, r in results if j.label == sequence]
        budgets = sorted({j.evaluations_per_frame for j, _ in mine})
        titled = f"{sequence} ({', '.join(sorted({j.env.backend for j, _ in mine}))})"  # the renderer in every title
        has_truth = all(r.joint_angle_error_deg is not None for _, r in mine)
        for budget in budgets:
            at_budget = [(j, r) for j, r in mine if j.evaluations_per_frame == budget]
            written.append(_per_frame(out / f"matching_error-{_slug(sequence)}-e{budget}.png", at_budget, methods,
                                      "matching_error", "matching error E", f"{titled}, {budget} evaluations/frame"))
            if has_truth:
                written.append(_per_frame(out / f"joint_error-{_slug(sequence)}-e{budget}.png", at_budget, methods,
                                          "joint_angle_error_deg", "joint-angle error (deg)",
                                          f"{titled}, {budget} evaluations/frame"))
            if all(r.keypoint_errors_mm is not None for _, r in at_budget):
                written += _keypoint_plots(out, sequence, budget, at_budget, rows, methods, titled)
        stat = "joint_angle_error_deg_mean" if has_truth else "matching_error_mean"
        label = "mean joint-angle error (deg)" if has_truth else "mean matching error E"
        seq_rows = [r for r in rows if r["sequence"] == sequence]
        written.append(_bars(out / f"mean_error-{_slug(sequence)}.png", seq_rows, methods, budgets, stat, label,
                             titled))
        if len(budgets) > 1:
            written.append(_sweep(out / f"budget_sweep-{_slug(sequence)}.png", seq_rows, methods, stat, label,
                                  titled))
    return written


def _keypoint_plots(out: Path, sequence: str, budget: int, results, rows, methods, titled: str) -> list[Path]:
    title = f"{titled}, {budget} evaluations/frame"
    per_frame = _per_frame(out / f"keypoint_error-{_slug(sequence)}-e{budget}.png", results, methods,
                           "keypoint_error_mm", "mean keypoint error (mm)", title)
    figure = _figure()
    axes = figure.add_subplot()
    for method in methods:
        row = next((r for r in rows if (r["sequence"], r["evaluations_per_frame"], r["method"]) ==
                    (sequence, budget, method)), None)
        if row is not None and row.get("within_mm"):
            axes.plot(CURVE_THRESHOLDS_MM, 100 * np.asarray(row["within_mm"]), label=f"{method} ({row['seeds']} "
                      "seeds)", linewidth=1.2, color=method_colour(method))
    axes.set_xlabel("worst keypoint error within x (mm)")
    axes.set_ylabel("frames (%)")
    axes.set_ylim(0, 100)
    axes.set_title(title + " (mean over seeds)", fontsize=9)
    return [per_frame, _save(figure, axes, out / f"keypoint_curve-{_slug(sequence)}-e{budget}.png")]


def anytime_plots(out: Path, entries: list[dict[str, Any]]) -> list[Path]:
    """Per sequence and budget: the anytime curve (median and interquartile band of best E minus the reference
    against evaluations, log-log) and the ECDF of fixed-target runtimes, one line per method."""
    written = []
    for sequence, budget in dict.fromkeys((e["sequence"], e["evaluations_per_frame"]) for e in entries):
        chosen = [e for e in entries if (e["sequence"], e["evaluations_per_frame"]) == (sequence, budget)]
        curve, ecdf_figure = _figure(), _figure()
        axes, ecdf_axes = curve.add_subplot(), ecdf_figure.add_subplot()
        for e in chosen:
            colour = method_colour(e["method"])
            grid = np.asarray(e["grid"], dtype=np.float64)
            low, mid, high = (np.clip(np.asarray(e[k], dtype=np.float64), 1e-3, None)
                              for k in ("gap_q25", "gap_median", "gap_q75"))
            axes.plot(grid, mid, label=e["method"], color=colour, linewidth=1.2)
            axes.fill_between(grid, low, high, color=colour, alpha=0.15)
            ecdf_axes.plot(grid, 100 * np.asarray(e["ecdf"]), label=e["method"], color=colour, linewidth=1.2)
        axes.set_xscale("log")
        axes.set_yscale("log")
        axes.set_xlabel("evaluations in the frame")
        axes.set_ylabel(f"best E - reference ({chosen[0]['reference']}), floor 1e-3")
        titled = f"{sequence} ({', '.join(sorted({e['backend'] for e in chosen}))}), {budget} evaluations/frame"
        axes.set_title(f"{titled}: median and quartiles over frames and seeds", fontsize=9)
        axes.grid(alpha=0.3, which="both")
        axes.legend(fontsize=8)
        curve.tight_layout()
        path = out / f"anytime-{_slug(sequence)}-e{budget}.png"
        with atomic_path(path) as temporary:
            curve.savefig(temporary)
        ecdf_axes.set_xscale("log")
        ecdf_axes.set_xlabel("evaluations in the frame")
        ecdf_axes.set_ylabel("(frame, target) pairs solved (%)")
        ecdf_axes.set_ylim(0, 100)
        ecdf_axes.set_title(f"{titled}: targets reference + {min(chosen[0]['target_deltas']):g}.."
                            f"{max(chosen[0]['target_deltas']):g}", fontsize=9)
        written += [path, _save(ecdf_figure, ecdf_axes, out / f"ecdf-{_slug(sequence)}-e{budget}.png")]
    return written


def keypoint_curve_plot(path: Path, curves: dict[str, Sequence[float]], title: str) -> Path:
    """The field's curve (frames whose worst keypoint is within x mm, x = 0..80) of each ``label -> fractions``
    as one PNG at ``path``."""
    figure = _figure()
    axes = figure.add_subplot()
    for label, fractions in curves.items():
        axes.plot(CURVE_THRESHOLDS_MM, 100 * np.asarray(fractions), label=label, linewidth=1.2)
    axes.set_xlabel("worst keypoint error within x (mm)")
    axes.set_ylabel("frames (%)")
    axes.set_ylim(0, 100)
    axes.set_title(title, fontsize=9)
    return _save(figure, axes, path)


def _per_frame(path: Path, results, methods, field: str, ylabel: str, title: str) -> Path:
    figure = _figure()
    axes = figure.add_subplot()
    for method in methods:
        series = [getattr(r, field) for j, r in results if j.method == method]
        if not series:
            continue
        length = min(len(s) for s in series)
        stack = np.stack([s[:length] for s in series])
        frames = np.arange(length)
        colour = method_colour(method)
        axes.plot(frames, stack.mean(axis=0), label=f"{method} ({len(series)} seeds)", linewidth=1.2, color=colour)
        if len(series) > 1:
            axes.fill_between(frames, stack.min(axis=0), stack.max(axis=0), color=colour, alpha=0.2, linewidth=0)
    axes.set_xlabel("frame")
    axes.set_ylabel(ylabel)
    axes.set_title(title + " (line: mean over seeds, band: min-max)", fontsize=9)
    return _save(figure, axes, path)


def _bars(path: Path, rows, methods, budgets, stat: str, ylabel: str, sequence: str) -> Path:
    figure = _figure()
    axes = figure.add_subplot()
    width = 0.8 / max(len(budgets), 1)
    positions = np.arange(len(methods))
    for k, budget in enumerate(budgets):
        by_method = {r["method"]: r for r in rows if r["evaluations_per_frame"] == budget}
        means = [by_method[m][stat] if m in by_method else np.nan for m in methods]
        spreads = [by_method[m][f"{stat}_spread"] if m in by_method else 0.0 for m in methods]
        axes.bar(positions + (k - (len(budgets) - 1) / 2) * width, means, width, yerr=spreads, capsize=3,
                 label=f"{budget} evaluations/frame")
    axes.set_xticks(positions, list(methods))
    axes.set_ylabel(ylabel)
    axes.set_title(f"{sequence}: mean over frames, error bar = spread across seeds", fontsize=9)
    axes.grid(alpha=0.3, axis="y")
    axes.legend(fontsize=8)
    figure.tight_layout()
    with atomic_path(path) as temporary:
        figure.savefig(temporary)
    return path


def _sweep(path: Path, rows, methods, stat: str, ylabel: str, sequence: str) -> Path:
    from matplotlib.ticker import NullLocator

    figure = _figure()
    axes = figure.add_subplot()
    for method in methods:
        mine = sorted((r for r in rows if r["method"] == method), key=lambda r: r["evaluations_per_frame"])
        if not mine:
            continue
        axes.errorbar([r["evaluations_per_frame"] for r in mine], [r[stat] for r in mine],
                      yerr=[r[f"{stat}_spread"] for r in mine], marker="o", capsize=3, label=method,
                      color=method_colour(method))
    budgets = sorted({r["evaluations_per_frame"] for r in rows})
    axes.set_xscale("log")
    axes.set_xticks(budgets, [str(b) for b in budgets])
    axes.xaxis.set_minor_locator(NullLocator())
    axes.set_xlabel("evaluations per frame")
    axes.set_ylabel(ylabel)
    axes.set_title(f"{sequence}: error against budget (error bar = spread across seeds)", fontsize=9)
    return _save(figure, axes, path)
