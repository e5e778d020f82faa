"""Table 1 statistics over finished jobs: ``summary.csv``, ``summary.json``, ``summary.md``.

Per job (one seed) the per-frame joint-angle error is reduced as the paper does: its
mean, standard deviation and maximum over the sequence. Per (sequence, method,
budget) row, each statistic is then averaged over seeds, and its spread is the
standard deviation across seeds (population, ``ddof=0``). Rows are sorted by
sequence, budget, then the order the methods were asked for.

Wall times differ between identical runs; everything else in a row is determined by
the jobs' seeds. :data:`TIMING_FIELDS` names the fields that are not.
"""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from hand_fit_env.benchmarks.jobs import BenchJob

#: the paper's Table 1 (degrees): mean, std, max of the joint-angle error at 1800 evaluations per frame
PAPER_TABLE_1 = {"pf": (13.83, 10.77, 38.49), "pso": (5.30, 4.02, 13.98), "psopf": (2.29, 1.66, 5.93)}
TIMING_FIELDS = ("seconds_per_frame",)

_STATS = ("joint_error_mean", "joint_error_std", "joint_error_max", "mean_matching_error")


def summary_rows(results: Sequence[tuple[BenchJob, Any]], methods: Sequence[str]) -> list[dict[str, Any]]:
    """One row per (sequence, method, budget) from ``(job, TrackResult)`` pairs."""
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
