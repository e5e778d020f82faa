"""Table 1 statistics over finished jobs: ``summary.csv``, ``summary.json``, ``summary.md``.

Per job (one seed) the per-frame joint-angle error is reduced as the paper does: its
mean, standard deviation and maximum over the sequence. Per (sequence, method,
budget) row, each statistic is then averaged over seeds, and its spread is the
standard deviation across seeds (population, ``ddof=0``). Rows are sorted by
sequence (in the order of the results), budget, then the order the methods were asked for.

Where the sequence has keypoints (:mod:`hand_fit_env.keypoints`), the same for the 3-D keypoint
errors in mm: ``keypoint_error_mm_mean`` (over frames and keypoints), ``tip_error_mm_mean`` and
``<finger>_tip_error_mm_mean``, ``keypoint_error_mm_max``, and ``within_mm``, the fraction of frames whose
worst keypoint is within 0, 1, ..., 80 mm (mean over seeds; in ``summary.json``).

Confidence and comparisons (:mod:`~hand_fit_env.benchmarks.stats`): each row's *score* is one named
metric for every row (``score_metric``, one of :data:`METRICS`; by default the per-seed mean
joint-angle error in degrees), NaN where a sequence lacks it, so degrees are never averaged with
millimetres or ``E``. ``score_ci95`` is the half-width of the 95 % Student-t confidence interval of
its mean across seeds (NaN for one seed); ``<statistic>_ci95`` the same for the mean joint-angle,
matching and keypoint errors. The Markdown tables show an error's interval from at least 0 (an error
cannot be negative; with 2 seeds the t interval is wide: ``t = 12.7``). Every method is compared with a
reference method (``--reference``,
default ``psopf``) on the seeds both ran for the same sequence and budget: the paired differences
``score(method) - score(reference)`` give ``vs_reference_mean`` (negative: better than the
reference), its 95 % t interval ``vs_reference_ci95``, the exact two-sided Wilcoxon signed-rank
p-value ``vs_reference_p``, and ``vs_reference_better`` (seeds on which the method scored lower) of
``vs_reference_seeds``. They are NaN for the reference itself and where it did not run.

The leaderboard (:func:`leaderboard`) ranks the methods per (sequence, budget) by mean
score, lowest first, ties sharing their average rank, and orders them by their mean rank
over the sequences they ran (a sequence without the metric is not ranked).

Per-joint-group errors show where a method fails. For each job whose sequence has
ground truth, and each group of :meth:`HandModel.dof_groups
<hand_fit_env.model.HandModel.dof_groups>` (DIP, PIP, MCP flexion, MCP abduction,
thumb, global translation, global rotation), the error is the mean over frames of the
mean absolute difference over the group's DOF between the saved estimates and the
ground truth (degrees; millimetres for the translation group). A row holds its mean
over seeds as ``group_<name>_<unit>`` (e.g. ``group_dip_deg``,
``group_global_translation_mm``) and the spread as ``group_<name>_<unit>_spread``,
the same convention as above; without ground truth they are NaN (``null`` in JSON).
``summary.md`` shows them in a second table below Table 1.

Wall times differ between identical runs; everything else in a row is determined by
the jobs' seeds. :data:`TIMING_FIELDS` names the fields that are not.
"""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from hand_fit_env.benchmarks.jobs import BenchJob
from hand_fit_env.benchmarks.stats import average_ranks, t_halfwidth, wilcoxon_signed_rank
from hand_fit_env.files import write_atomic
from hand_fit_env.keypoints import KEYPOINT_NAMES, TIP_NAMES
from hand_fit_env.objective import ObjectiveWeights

#: the paper's Table 1 (degrees): mean, std, max of the joint-angle error at 1800 evaluations per frame
PAPER_TABLE_1 = {"pf": (13.83, 10.77, 38.49), "pso": (5.30, 4.02, 13.98), "psopf": (2.29, 1.66, 5.93)}
TIMING_FIELDS = ("seconds_per_frame",)
#: row fields that hold a list or a mapping (in summary.json only)
CURVE_FIELDS = ("within_mm", "per_keypoint_mm", "subset_keypoints")

_STATS = ("joint_angle_error_deg_mean", "joint_angle_error_deg_std", "joint_angle_error_deg_max", "matching_error_mean",
          "keypoint_error_mm_mean", "tip_error_mm_mean", "keypoint_error_mm_max", "first_frame_matching_error",
          "first_frame_joint_angle_error_deg", "first_frame_keypoint_error_mm",
          *(f"{tip}_error_mm_mean" for tip in TIP_NAMES), "subset_error_mm_mean")
#: the statistics with a 95 % interval across seeds
_WITH_INTERVAL = ("joint_angle_error_deg_mean", "matching_error_mean", "keypoint_error_mm_mean", "tip_error_mm_mean")

#: what the leaderboard can rank by (one metric for every sequence; never degrees with mm or E): the
#: summary statistic -> (label, unit, digits)
METRICS = {
    "joint_angle_error_deg_mean": ("mean joint-angle error", "deg", 2),
    "keypoint_error_mm_mean": ("mean keypoint error", "mm", 1),
    "tip_error_mm_mean": ("mean fingertip error", "mm", 1),
    "matching_error_mean": ("mean matching error E", "", 3),
}
DEFAULT_METRIC = "joint_angle_error_deg_mean"


#: headings of the known joint groups in the second ``summary.md`` table
GROUP_LABELS = {"dip": "DIP", "pip": "PIP", "mcp_flex": "MCP flex", "mcp_abd": "MCP abd", "thumb": "thumb",
                "global_translation": "global transl.", "global_rotation": "global rot."}


def group_columns(model: Any) -> dict[str, np.ndarray]:
    """``group_<name>_<unit>`` -> pose indices, one per :meth:`HandModel.dof_groups` group.

    The unit is ``mm`` for a group of slide (translation) DOF, ``deg`` for one of hinges, and
    ``mixed`` where a model's names put both in one group.
    """
    slides = set(np.asarray(model.translation_dofs).tolist())
    columns = {}
    for name, indices in model.dof_groups().items():
        inside = [int(i) in slides for i in indices]
        unit = "mm" if all(inside) else "deg" if not any(inside) else "mixed"
        columns[f"group_{name}_{unit}"] = indices
    return columns


def job_group_errors(result: Any, truth: np.ndarray | None, columns: Mapping[str, np.ndarray]) -> dict[str, float]:
    """Per group: the mean over frames of the mean absolute error over the group's DOF, between
    ``result.estimates`` ``(T, D)`` and the first ``T`` frames of ``truth``; NaN where ``truth`` is None."""
    if truth is None:
        return {column: float("nan") for column in columns}
    estimates = np.asarray(result.estimates, dtype=np.float64)
    truth = np.asarray(truth, dtype=np.float64)
    if truth.ndim != 2 or truth.shape[0] < estimates.shape[0] or truth.shape[1] != estimates.shape[1]:
        raise ValueError(f"ground truth of shape {truth.shape} does not cover estimates of shape {estimates.shape} "
                         f"({result.sequence}, {result.method}, seed {result.seed})")
    difference = np.abs(estimates - truth[: estimates.shape[0]])
    return {column: float(np.mean(np.mean(difference[:, indices], axis=1))) for column, indices in columns.items()}


#: the reference method of the paired comparisons unless ``--reference`` names another
DEFAULT_REFERENCE = "psopf"


#: the constants of ``E`` (eq. 1); ``lambda_e`` scales the likelihood only and is not part of the objective
OBJECTIVE_CONSTANTS = ("lambda_d", "lambda_s", "lambda_m", "depth_clamp_mm", "dropout_rim_px")


def objective_label(weights: ObjectiveWeights) -> str:
    """``"paper"`` for the paper's constants of ``E`` (eq. 1), else ``"variant: lambda_m=0.015 (paper 0.005)"``
    naming each constant that differs: results on two objectives are not comparable."""
    paper = ObjectiveWeights()
    changed = [f"{name}={getattr(weights, name)!r} (paper {getattr(paper, name)!r})"
               for name in OBJECTIVE_CONSTANTS if getattr(weights, name) != getattr(paper, name)]
    return "variant: " + ", ".join(changed) if changed else "paper"


def summary_rows(results: Sequence[tuple[BenchJob, Any]], methods: Sequence[str],
                 ground_truth: Mapping[str, np.ndarray | None] | None = None,
                 model: Any = None, reference: str | None = DEFAULT_REFERENCE,
                 metric: str = DEFAULT_METRIC) -> list[dict[str, Any]]:
    """One row per (sequence, method, budget) from ``(job, TrackResult)`` pairs; a calibrated variant of a
    sequence (:attr:`BenchJob.label <hand_fit_env.benchmarks.jobs.BenchJob.label>`) is a sequence of its own.

    Args:
        reference: the method every other is compared with, seed by seed (``None``: no comparison).
        metric: the row's ``score`` (one of :data:`METRICS`), which the comparison and the leaderboard
            use; NaN (not ranked) where a sequence lacks it (no ground truth, no keypoints).
        ground_truth: sequence name (as in ``job.sequence``) -> ``(T, D)`` ground-truth poses in
            mm and degrees, or ``None``; a sequence not in it has none. Without ground truth the
            group columns are NaN.
        model: the :class:`~hand_fit_env.model.HandModel` the results were tracked with, for the
            joint groups (default: the bundled hand). Its DOF names must be the results'.
    """
    if model is None:
        from hand_fit_env.model import HandModel

        model = HandModel()
    columns = group_columns(model)
    objectives = {objective_label(job.env.weights) for job, _ in results}
    if len(objectives) > 1:  # one table, one leaderboard: never two objectives in it
        raise ValueError(f"results on different objectives cannot be summarised together: {sorted(objectives)}")
    ground_truth = ground_truth or {}
    groups: dict[tuple[str, int, str], list[tuple[BenchJob, Any]]] = {}
    for job, result in results:
        groups.setdefault((job.label, job.evaluations_per_frame, job.method), []).append((job, result))
    order = {m: i for i, m in enumerate(methods)}
    sequence_order = {s: i for i, s in enumerate(dict.fromkeys(job.label for job, _ in results))}
    rows = []
    for (sequence, budget, method), members in sorted(
            groups.items(), key=lambda kv: (sequence_order[kv[0][0]], kv[0][1], order.get(kv[0][2], 0))):
        members.sort(key=lambda jr: jr[0].seed)
        summaries = [r.summary() for _, r in members]
        row: dict[str, Any] = {
            "sequence": sequence, "method": method, "backend": members[0][0].env.backend,
            "objective": objective_label(members[0][0].env.weights), "evaluations_per_frame": budget,
            "seeds": len(members), "frames": members[0][1].num_frames,
            "method_params": json.dumps(members[0][0].params, sort_keys=True),
        }
        scores = _statistics(row, summaries, metric)
        row["_per_seed"] = dict(zip([job.seed for job, _ in members], scores.tolist(), strict=True))
        row["within_mm"] = _curve([r for _, r in members])
        row["per_keypoint_mm"] = _per_keypoint([r for _, r in members])
        row["subset_keypoints"] = list(members[0][1].subset_keypoints)
        used = np.concatenate([r.evaluations for _, r in members])
        row["evaluations_used_per_frame"] = float(np.mean(used))
        row["evaluations_total"] = int(np.sum(used))
        walls = [r.wall_time_s for _, r in members if r.wall_time_s is not None]
        row["seconds_per_frame"] = float(np.mean(np.concatenate(walls))) if walls else float("nan")
        for job, result in members:
            if list(result.dof_names) != list(model.dof_names):
                raise ValueError(f"job {job.key} was tracked with DOF {list(result.dof_names)}, not the model's "
                                 f"{list(model.dof_names)}; pass the model it was tracked with")
        truth = ground_truth.get(members[0][0].sequence)
        per_job = [job_group_errors(r, truth, columns) for _, r in members]
        for column in columns:
            values = np.array([errors[column] for errors in per_job], dtype=np.float64)
            row[column] = float(np.mean(values))
            row[f"{column}_spread"] = float(np.std(values))
        rows.append(row)
    _compare_with_reference(rows, reference)
    for row in rows:
        del row["_per_seed"]
    return rows


def _statistics(row: dict[str, Any], summaries: list[dict[str, float]], metric: str) -> np.ndarray:
    """Each of :data:`_STATS` into ``row`` (mean over seeds, spread, interval) and the score; returns the
    per-seed scores."""
    if metric not in METRICS:
        raise ValueError(f"metric must be one of {', '.join(METRICS)}, got {metric!r}")
    for stat in _STATS:
        values = np.array([s.get(stat, np.nan) for s in summaries], dtype=np.float64)
        row[stat] = float(np.mean(values))
        row[f"{stat}_spread"] = float(np.std(values))
        if stat in _WITH_INTERVAL:
            row[f"{stat}_ci95"] = t_halfwidth(values)
    scores = np.array([s.get(metric, np.nan) for s in summaries], dtype=np.float64)
    row["score_metric"] = metric
    row["score"] = float(np.mean(scores))
    row["score_ci95"] = t_halfwidth(scores)
    return scores


def _curve(results: list[Any]) -> list[float] | None:
    """The fraction of frames whose worst keypoint is within each of ``CURVE_THRESHOLDS_MM``, mean over the
    seeds (``None`` where a seed has no keypoints)."""
    if any(r.keypoint_errors_mm is None for r in results):
        return None
    return [float(v) for v in np.mean([r.fraction_within_mm() for r in results], axis=0)]


def _per_keypoint(results: list[Any]) -> dict[str, float] | None:
    """Each keypoint's mean error (mm) over frames, mean over the seeds (``None`` without keypoints)."""
    if any(r.keypoint_errors_mm is None for r in results):
        return None
    per_seed = [r.per_keypoint_mm() for r in results]
    return {name: float(np.mean([p[name] for p in per_seed])) for name in per_seed[0]}


def _compare_with_reference(rows: list[dict[str, Any]], reference: str | None) -> None:
    """Add the ``vs_reference_*`` columns: paired differences with ``reference`` on shared seeds."""
    by_key = {(r["sequence"], r["evaluations_per_frame"], r["method"]): r for r in rows}
    for row in rows:
        row["reference"] = reference
        ref = by_key.get((row["sequence"], row["evaluations_per_frame"], reference))
        seeds = [] if ref is None else sorted(  # seeds both have a score on (none without the metric)
            s for s in set(row["_per_seed"]) & set(ref["_per_seed"])
            if np.isfinite(row["_per_seed"][s]) and np.isfinite(ref["_per_seed"][s]))
        if ref is None or row is ref or not seeds or ref["score_metric"] != row["score_metric"]:
            row.update(vs_reference_seeds=len(seeds) if row is not ref else 0, vs_reference_mean=float("nan"),
                       vs_reference_ci95=float("nan"), vs_reference_p=float("nan"), vs_reference_better=0)
            continue
        differences = np.array([row["_per_seed"][s] - ref["_per_seed"][s] for s in seeds])
        _, p_value, _ = wilcoxon_signed_rank(differences)
        row.update(vs_reference_seeds=len(seeds), vs_reference_mean=float(np.mean(differences)),
                   vs_reference_ci95=t_halfwidth(differences), vs_reference_p=p_value,
                   vs_reference_better=int(np.sum(differences < 0)))


def leaderboard(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Methods ranked per (sequence, budget) by mean score, and ordered by mean rank over sequences.

    Returns one dict per (budget, method), sorted by budget then mean rank (then method
    name): ``evaluations_per_frame``, ``method``, ``mean_rank``, ``sequences`` (how many it
    ran), ``mean_score`` (its mean score over them), and per sequence ``rank:<sequence>`` and
    ``score:<sequence>`` (NaN where it did not run).
    """
    budgets = sorted({r["evaluations_per_frame"] for r in rows})
    sequences = list(dict.fromkeys(r["sequence"] for r in rows))
    board = []
    for budget in budgets:
        at_budget = [r for r in rows if r["evaluations_per_frame"] == budget]
        methods = list(dict.fromkeys(r["method"] for r in at_budget))
        ranks: dict[str, dict[str, float]] = {m: {} for m in methods}
        scores: dict[str, dict[str, float]] = {m: {} for m in methods}
        for sequence in sequences:
            members = [r for r in at_budget if r["sequence"] == sequence and not np.isnan(r["score"])]
            for r, rank in zip(members, average_ranks(np.array([r["score"] for r in members])), strict=True):
                ranks[r["method"]][sequence] = float(rank)
                scores[r["method"]][sequence] = r["score"]
        entries = []
        for method in methods:
            ran = list(ranks[method].values())
            entry: dict[str, Any] = {
                "evaluations_per_frame": budget, "method": method,
                "mean_rank": float(np.mean(ran)) if ran else float("nan"), "sequences": len(ran),
                "mean_score": float(np.mean(list(scores[method].values()))) if ran else float("nan"),
            }
            for sequence in sequences:
                entry[f"rank:{sequence}"] = ranks[method].get(sequence, float("nan"))
                entry[f"score:{sequence}"] = scores[method].get(sequence, float("nan"))
            entries.append(entry)
        entries.sort(key=lambda e: (np.inf if np.isnan(e["mean_rank"]) else e["mean_rank"], e["method"]))
        board.extend(entries)
    return board


def leaderboard_markdown(rows: list[dict[str, Any]]) -> str:
    """The leaderboard as a Markdown table per budget: rank (score) per sequence, then the mean rank."""
    board = leaderboard(rows)
    if not board:
        return ""
    sequences = list(dict.fromkeys(r["sequence"] for r in rows))
    label, unit, digits = METRICS[rows[0]["score_metric"]]
    unit = f"{label} ({unit})" if unit else label
    parts = []
    for budget in dict.fromkeys(e["evaluations_per_frame"] for e in board):
        lines = [
            f"Leaderboard at {budget} evaluations/frame (objective: {rows[0].get('objective', 'paper')}): rank per "
            f"sequence (score: {unit}, mean over seeds); "
            "methods ordered by mean rank.",
            "",
            "| # | method | mean rank | " + " | ".join(map(cell, sequences)) + " |",
            "| --- " * (3 + len(sequences)) + "|",
        ]
        entries = [e for e in board if e["evaluations_per_frame"] == budget]
        for place, e in enumerate(entries, start=1):
            cells = ["-" if np.isnan(e[f"rank:{s}"]) else f"{e[f'rank:{s}']:g} ({e[f'score:{s}']:.{digits}f})"
                     for s in sequences]
            lines.append(f"| {place} | {cell(e['method'])} | {e['mean_rank']:.2f} | " + " | ".join(cells) + " |")
        parts.append("\n".join(lines))
    return "\n\n".join(parts)


def csv_text(rows: list[dict[str, Any]]) -> str:
    buffer = io.StringIO()
    if rows:  # one scalar per cell: the keypoint curves (lists) are in summary.json
        fields = [k for k in rows[0] if k not in CURVE_FIELDS]
        writer = csv.DictWriter(buffer, fieldnames=fields, lineterminator="\n", extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
    return buffer.getvalue()


def markdown(rows: list[dict[str, Any]]) -> str:
    """A README-ready table: the mean with its 95 % confidence interval, std and max as mean ± spread
    across seeds, the paired comparison with the reference, and the paper's numbers where they exist;
    then the per-group table and the leaderboard."""
    reference = next((r["reference"] for r in rows if r.get("reference")), None)
    lines = [
        "| sequence | method | backend | evaluations/frame | seeds | joint error mean (deg) [95 % CI] | std (deg) "
        f"| max (deg) | mean E | vs {reference or 'reference'} [95 % CI] | Wilcoxon p | better on | s/frame "
        "| paper mean / std / max |",
        "| --- " * 14 + "|",
    ]
    for r in rows:
        paper = PAPER_TABLE_1.get(r["method"]) if r["evaluations_per_frame"] == 1800 else None
        paper_text = " / ".join(f"{v:.2f}" for v in paper) if paper else "-"
        seeds = r["seeds"]
        mean = _ci(r["joint_angle_error_deg_mean"], r["joint_angle_error_deg_mean_ci95"])
        spread = [_pm(r[s], r[f"{s}_spread"], seeds=seeds) for s in _STATS[1:3]]
        if np.isnan(r["vs_reference_mean"]):
            versus, p_value, better = "-", "-", "-"
        else:
            digits = METRICS[r["score_metric"]][2]
            versus = _ci(r["vs_reference_mean"], r["vs_reference_ci95"], digits, signed=True)
            p_value = f"{r['vs_reference_p']:.3g}"
            better = f"{r['vs_reference_better']}/{r['vs_reference_seeds']}"
        energy = _pm(r["matching_error_mean"], r["matching_error_mean_spread"], 3, seeds)
        lines.append(
            f"| {cell(r['sequence'])} | {cell(r['method'])} | {r['backend']} | {r['evaluations_per_frame']} | "
            f"{seeds} | {mean} | {' | '.join(spread)} | {energy} | {versus} | {p_value} | {better} | "
            f"{r['seconds_per_frame']:.2f} | {paper_text} |"
        )
    label, unit, _ = METRICS[rows[0]["score_metric"]] if rows else METRICS[DEFAULT_METRIC]
    notes = ["Confidence intervals: Student t across seeds; an error cannot be negative, so an interval's low end "
             "below 0 is shown as 0 (summary.json keeps the symmetric half-width)."]
    if reference:
        notes.append(f"vs {reference}: paired difference of the per-seed {label}{f' ({unit})' if unit else ''}, "
                     "negative is better; p: exact two-sided Wilcoxon signed-rank test on the same seeds.")
    parts = ["\n".join(lines + [""] + [" ".join(notes)])]
    for table in (keypoint_markdown(rows), per_keypoint_markdown(rows), group_markdown(rows)):
        if table:
            parts.append(table)
    board = leaderboard_markdown(rows)
    if board and len({r["sequence"] for r in rows}) > 1:
        parts.append(board)
    return "\n\n".join(parts)


def keypoint_markdown(rows: list[dict[str, Any]]) -> str:
    """The keypoint table, in mm (the field's units): per row the mean 3-D error over frames and keypoints
    with its 95 % interval, the fingertips' mean, each fingertip, the worst keypoint of the worst frame,
    and the fraction of frames whose worst keypoint is within 10, 20 and 40 mm; empty without keypoints."""
    keyed = [r for r in rows if not np.isnan(r.get("keypoint_error_mm_mean", np.nan))]
    if not keyed:
        return ""
    tips = [t for t in TIP_NAMES if any(not np.isnan(r.get(f"{t}_error_mm_mean", np.nan)) for r in keyed)]
    lines = [
        "Keypoints (mm, camera frame): mean 3-D error over frames and keypoints [95 % CI across seeds], the "
        "fingertips, the worst keypoint of the worst frame; frames whose worst keypoint is within x mm.",
        "",
        "| sequence | method | evaluations/frame | seeds | keypoints (mm) [95 % CI] | tips (mm) | "
        + " | ".join(t.replace("_", " ") for t in tips) + " | max (mm) | <= 10 mm | <= 20 mm | <= 40 mm |",
        "| --- " * (10 + len(tips)) + "|",
    ]
    for r in keyed:
        curve = r["within_mm"] or [float("nan")] * 81
        cells = [_ci(r["keypoint_error_mm_mean"], r["keypoint_error_mm_mean_ci95"], 1),
                 _pm(r["tip_error_mm_mean"], r["tip_error_mm_mean_spread"], 1, r["seeds"]),
                 *(_pm(r[f"{t}_error_mm_mean"], r[f"{t}_error_mm_mean_spread"], 1, r["seeds"]) for t in tips),
                 _pm(r["keypoint_error_mm_max"], r["keypoint_error_mm_max_spread"], 1, r["seeds"]),
                 *(f"{100 * curve[x]:.0f} %" for x in (10, 20, 40))]
        lines.append(f"| {cell(r['sequence'])} | {cell(r['method'])} | {r['evaluations_per_frame']} | {r['seeds']} | "
                     + " | ".join(cells) + " |")
    return "\n".join(lines)


def per_keypoint_markdown(rows: list[dict[str, Any]]) -> str:
    """Per keypoint: each one's mean 3-D error (mm) over frames, mean over seeds, one column a keypoint (``*``:
    in a dataset's standard evaluation subset, whose mean is the ``subset`` column); empty without keypoints."""
    keyed = [r for r in rows if r.get("per_keypoint_mm")]
    if not keyed:
        return ""
    names = [n for n in KEYPOINT_NAMES if any(n in r["per_keypoint_mm"] for r in keyed)]
    subset = {n for r in keyed for n in r.get("subset_keypoints", ())}
    lines = [
        "Per keypoint (mm): mean 3-D error over frames, mean over seeds; * marks a dataset's standard evaluation "
        "subset (the joints of it that have a counterpart of ours), whose mean is the subset column.",
        "",
        "| sequence | method | evaluations/frame | seeds | subset (mm) | "
        + " | ".join(n.replace("_", " ") + (" *" if n in subset else "") for n in names) + " |",
        "| --- " * (5 + len(names)) + "|",
    ]
    for r in keyed:
        values = r["per_keypoint_mm"]
        cells = [f"{values[n]:.1f}" if n in values else "-" for n in names]
        subset_cell = "-" if np.isnan(r.get("subset_error_mm_mean", np.nan)) else f"{r['subset_error_mm_mean']:.1f}"
        lines.append(f"| {cell(r['sequence'])} | {cell(r['method'])} | {r['evaluations_per_frame']} | {r['seeds']} | "
                     f"{subset_cell} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def group_markdown(rows: list[dict[str, Any]]) -> str:
    """The second ``summary.md`` table: per (sequence, method, backend, budget), each joint group's
    error, mean ± spread across seeds (``-`` without ground truth); empty when rows have no groups."""
    columns = [k for k in (rows[0] if rows else {}) if k.startswith("group_") and not k.endswith("_spread")]
    if not columns:
        return ""
    headings = []
    for column in columns:
        name, unit = column[len("group_"):].rsplit("_", 1)
        headings.append(f"{GROUP_LABELS.get(name, name)} ({unit})")
    lines = [
        "Per joint group: mean absolute error over the group's DOF, mean over frames; mean ± spread across seeds.",
        "",
        "| sequence | method | backend | evaluations/frame | seeds | " + " | ".join(headings) + " |",
        "| --- " * (5 + len(columns)) + "|",
    ]
    for r in rows:
        cells = [_pm(r[c], r[f"{c}_spread"], seeds=r["seeds"]) for c in columns]
        lines.append(f"| {cell(r['sequence'])} | {cell(r['method'])} | {r['backend']} | {r['evaluations_per_frame']} | "
                     f"{r['seeds']} | {' | '.join(cells)} |")
    return "\n".join(lines)


def _pm(mean: float, spread: float, digits: int = 2, seeds: int | None = None) -> str:
    """``mean ± spread``; ``mean ± n/a`` for one seed (no spread), ``-`` for NaN."""
    if np.isnan(mean):
        return "-"
    return f"{mean:.{digits}f} ± " + ("n/a" if seeds == 1 else f"{spread:.{digits}f}")


def _ci(mean: float, halfwidth: float, digits: int = 2, signed: bool = False) -> str:
    """``mean [low, high]``; ``mean [n/a]`` without an interval (one seed), ``-`` for NaN. An error (not
    ``signed``) cannot be negative, so its interval's low end is shown as at least 0 (the ``*_ci95``
    half-widths in the files are the symmetric t interval's)."""
    if np.isnan(mean):
        return "-"
    sign = "+" if signed else ""
    if np.isnan(halfwidth):
        return f"{mean:{sign}.{digits}f} [n/a]"
    low = mean - halfwidth if signed else max(mean - halfwidth, 0.0)
    return f"{mean:{sign}.{digits}f} [{low:{sign}.{digits}f}, {mean + halfwidth:{sign}.{digits}f}]"


def cell(text: object) -> str:
    """``text`` for a Markdown table cell: a ``|`` in a name (a recording's folder) escaped, not a new column."""
    return str(text).replace("|", "\\|")


def method_params_markdown(rows: list[dict[str, Any]]) -> str:
    """Below the tables of ``summary.md``: each method's keyword arguments (its own and ``--method-param``'s),
    one line per method that has any; ``""`` where none has."""
    given = {row["method"]: row.get("method_params", "{}") for row in rows}
    lines = [f"- `{method}`: `{params}`" for method, params in given.items() if params not in ("{}", None)]
    if not lines:
        return ""
    return "\n\nMethod parameters (keyword arguments the methods were made with):\n\n" + "\n".join(lines)


def write_summary(out: Path, rows: list[dict[str, Any]], header: dict[str, Any]) -> list[Path]:
    """Write ``summary.csv``, ``summary.json`` (``{"bench": header, "rows": rows, "leaderboard": ...}``,
    NaN as ``null``), ``summary.md`` and ``leaderboard.csv``."""
    paths = [out / "summary.csv", out / "summary.json", out / "summary.md", out / "leaderboard.csv"]
    board = leaderboard(rows)
    write_atomic(paths[0], csv_text(rows))

    def safe(records: list[dict[str, Any]]) -> list[dict[str, Any]]:
        return [{k: (None if isinstance(v, float) and np.isnan(v) else v) for k, v in r.items()} for r in records]

    document = {"bench": header, "rows": safe(rows), "leaderboard": safe(board)}
    write_atomic(paths[1], json.dumps(document, indent=1, allow_nan=False) + "\n")
    write_atomic(paths[2], markdown(rows) + method_params_markdown(rows) + "\n")
    write_atomic(paths[3], csv_text(board))
    return paths
