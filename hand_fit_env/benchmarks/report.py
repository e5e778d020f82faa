"""Table 1 statistics over finished jobs: ``summary.csv``, ``summary.json``, ``summary.md``.

Per job (one seed) the per-frame joint-angle error is reduced as the paper does: its
mean, standard deviation and maximum over the sequence. Per (sequence, method,
budget) row, each statistic is then averaged over seeds, and its spread is the
standard deviation across seeds (population, ``ddof=0``). Rows are sorted by
sequence, budget, then the order the methods were asked for.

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

#: the paper's Table 1 (degrees): mean, std, max of the joint-angle error at 1800 evaluations per frame
PAPER_TABLE_1 = {"pf": (13.83, 10.77, 38.49), "pso": (5.30, 4.02, 13.98), "psopf": (2.29, 1.66, 5.93)}
TIMING_FIELDS = ("seconds_per_frame",)

_STATS = ("joint_error_mean", "joint_error_std", "joint_error_max", "mean_matching_error")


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


def summary_rows(results: Sequence[tuple[BenchJob, Any]], methods: Sequence[str],
                 ground_truth: Mapping[str, np.ndarray | None] | None = None,
                 model: Any = None) -> list[dict[str, Any]]:
    """One row per (sequence, method, budget) from ``(job, TrackResult)`` pairs.

    Args:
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
    ground_truth = ground_truth or {}
    groups: dict[tuple[str, int, str], list[tuple[BenchJob, Any]]] = {}
    for job, result in results:
        groups.setdefault((job.sequence, job.evaluations_per_frame, job.method), []).append((job, result))
    order = {m: i for i, m in enumerate(methods)}
    rows = []
    for (sequence, budget, method), members in sorted(groups.items(),
                                                      key=lambda kv: (kv[0][0], kv[0][1], order.get(kv[0][2], 0))):
        members.sort(key=lambda jr: jr[0].seed)
        summaries = [r.summary() for _, r in members]
        row: dict[str, Any] = {
            "sequence": sequence, "method": method, "backend": members[0][0].backend, "evaluations_per_frame": budget,
            "seeds": len(members), "frames": members[0][1].num_frames,
        }
        for stat in _STATS:
            values = np.array([s.get(stat, np.nan) for s in summaries], dtype=np.float64)
            row[stat] = float(np.mean(values))
            row[f"{stat}_spread"] = float(np.std(values))
        used = np.concatenate([r.evaluations for _, r in members])
        row["evaluations_used_per_frame"] = float(np.mean(used))
        row["evaluations_total"] = int(np.sum(used))
        walls = [r.wall_time_s for _, r in members if r.wall_time_s is not None]
        row["seconds_per_frame"] = float(np.mean(np.concatenate(walls))) if walls else float("nan")
        for job, result in members:
            if list(result.dof_names) != list(model.dof_names):
                raise ValueError(f"job {job.key} was tracked with DOF {list(result.dof_names)}, not the model's "
                                 f"{list(model.dof_names)}; pass the model it was tracked with")
        per_job = [job_group_errors(r, ground_truth.get(sequence), columns) for _, r in members]
        for column in columns:
            values = np.array([errors[column] for errors in per_job], dtype=np.float64)
            row[column] = float(np.mean(values))
            row[f"{column}_spread"] = float(np.std(values))
        rows.append(row)
    return rows


def csv_text(rows: list[dict[str, Any]]) -> str:
    buffer = io.StringIO()
    if rows:
        writer = csv.DictWriter(buffer, fieldnames=list(rows[0]), lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)
    return buffer.getvalue()


def markdown(rows: list[dict[str, Any]]) -> str:
    """A README-ready table: mean ± spread across seeds; the paper's numbers where they exist."""
    lines = [
        "| sequence | method | backend | evaluations/frame | seeds | joint error mean (deg) | std (deg) | max (deg) "
        "| mean E | s/frame | paper mean / std / max |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in rows:
        paper = PAPER_TABLE_1.get(r["method"]) if r["evaluations_per_frame"] == 1800 else None
        paper_text = " / ".join(f"{v:.2f}" for v in paper) if paper else "-"
        joint = [_pm(r[s], r[f"{s}_spread"]) for s in _STATS[:3]]
        lines.append(
            f"| {r['sequence']} | {r['method']} | {r['backend']} | {r['evaluations_per_frame']} | {r['seeds']} | "
            f"{' | '.join(joint)} | {_pm(r['mean_matching_error'], r['mean_matching_error_spread'], 3)} | "
            f"{r['seconds_per_frame']:.2f} | {paper_text} |"
        )
    groups = group_markdown(rows)
    return "\n".join(lines) + ("\n\n" + groups if groups else "")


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
        cells = [_pm(r[c], r[f"{c}_spread"]) for c in columns]
        lines.append(f"| {r['sequence']} | {r['method']} | {r['backend']} | {r['evaluations_per_frame']} | "
                     f"{r['seeds']} | {' | '.join(cells)} |")
    return "\n".join(lines)


def _pm(mean: float, spread: float, digits: int = 2) -> str:
    return "-" if np.isnan(mean) else f"{mean:.{digits}f} ± {spread:.{digits}f}"


def write_summary(out: Path, rows: list[dict[str, Any]], header: dict[str, Any]) -> list[Path]:
    """Write ``summary.csv``, ``summary.json`` (``{"bench": header, "rows": rows}``, NaN as ``null``)
    and ``summary.md``."""
    paths = [out / "summary.csv", out / "summary.json", out / "summary.md"]
    paths[0].write_text(csv_text(rows))
    safe_rows = [{k: (None if isinstance(v, float) and np.isnan(v) else v) for k, v in r.items()} for r in rows]
    paths[1].write_text(json.dumps({"bench": header, "rows": safe_rows}, indent=1, allow_nan=False) + "\n")
    paths[2].write_text(markdown(rows) + "\n")
    return paths
