"""A bench folder's anytime data in the IOHprofiler format, which IOHanalyzer and iohinspector read.

The layout is the one the ``ioh`` package's ``Analyzer`` logger writes (IOHexperimenter's documentation,
"Logging": one folder per algorithm, in it per function a meta file ``IOHprofiler_f<id>_<name>.json`` and
``data_f<id>_<name>/IOHprofiler_f<id>_DIM<d>.dat``; each run a header line ``evaluations raw_y`` then one line
``<evaluations> <best y>`` at each evaluation that improved the best, and at the run's last evaluation). The
mapping:

- **algorithm**: a method as the summary names it (``psopf-map(prior_weight=0)``);
- **function**: one frame of one sequence (``<sequence>_f<frame>``, the variant in brackets kept), numbered
  1, 2, ... in the order of the sorted (sequence, frame) pairs of the export; dimension 26; minimisation of
  ``E``;
- **instance**: the job's seed;
- **run**: one job's search of that frame, its best ``E`` after each improving evaluation
  (:attr:`~hand_fit_env.results.TrackResult.anytime`); ``evals`` the evaluations the frame had; ``best.x``
  the committed pose.

Jobs without anytime data (files written before it) are left out and counted.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from hand_fit_env.benchmarks.jobs import portable_name
from hand_fit_env.files import write_atomic
from hand_fit_env.results import ResultFileError, TrackResult

#: the ``version`` the meta files carry: the ``ioh`` logger's format version this export follows
IOH_FORMAT_VERSION = "0.4.2"
SUITE = "hand-fit-env"


def read_jobs(folder: Path) -> tuple[list[tuple[dict[str, Any], TrackResult]], int]:
    """The jobs in ``folder/jobs`` with anytime data, as (record, result), and how many lacked it.

    Raises:
        ResultFileError: a job file is damaged (named).
        FileNotFoundError: ``folder`` holds no ``jobs`` folder.
    """
    jobs = Path(folder) / "jobs"
    if not jobs.is_dir():
        raise FileNotFoundError(f"{folder}: not a bench folder (no jobs/ in it)")
    found, without = [], 0
    for path in sorted(jobs.glob("*.npz")):
        result, meta = TrackResult.load_with_meta(path)
        record = meta.get("bench_job")
        if not isinstance(record, dict):
            raise ResultFileError(f"{path}: a job file without its record (bench_job)")
        if result.anytime is None:
            without += 1
            continue
        found.append((record, result))
    return found, without


def export(folder: str | Path, out: str | Path) -> tuple[list[Path], int]:
    """Write the IOHprofiler files of bench ``folder``'s jobs into ``out``; returns the files and the number of
    jobs left out for lack of anytime data."""
    jobs, without = read_jobs(Path(folder))
    out = Path(out)
    functions = _function_ids((_label(record), t) for record, result in jobs for t in range(result.num_frames))
    runs: dict[tuple[str, int], list[dict[str, Any]]] = {}
    for record, result in jobs:
        for t in range(result.num_frames):
            rows = result.anytime[result.anytime[:, 0] == t]
            runs.setdefault((record["method"], functions[(_label(record), t)]), []).append(
                {"instance": int(record["seed"]), "evals": int(result.evaluations[t]), "rows": rows,
                 "x": result.estimates[t]})
    names = {number: f"{portable_name(label)}_f{t}" for (label, t), number in functions.items()}
    named = {(method, number, names[number]): method_runs for (method, number), method_runs in runs.items()}
    return write_runs(out, named, "hand-fit bench"), without


def write_runs(out: str | Path, runs: dict[tuple[str, int, str], list[dict[str, Any]]], info: str) -> list[Path]:
    """Write ``runs`` into ``out`` in the IOHprofiler layout (module docstring); returns the files written.

    ``runs`` maps (algorithm, function number, function name) to that function's runs, each a dict of
    ``instance`` (int), ``evals`` (the evaluations the run had), ``rows`` (``(M, 3)``: any first column, then
    the evaluation count and the best value after it, at each improvement, in order) and ``x`` (``(D,)`` the
    run's best point); ``info`` is the algorithm's ``info`` in the meta files."""
    written = []
    for (method, number, name), method_runs in sorted(runs.items()):
        written += _write_function(Path(out) / portable_name(method), method, number, name, method_runs, info)
    return written


def _write_function(folder: Path, method: str, number: int, name: str, runs: list[dict[str, Any]],
                    info: str) -> list[Path]:
    folder.mkdir(parents=True, exist_ok=True)
    dimension = len(runs[0]["x"])
    data = f"data_f{number}_{name}/IOHprofiler_f{number}_DIM{dimension}.dat"
    lines = []
    entries = []
    for run in runs:
        lines.append("evaluations raw_y")
        lines += [f"{int(e)} {y:.10f}" for e, y in run["rows"][:, 1:]]
        best_evals, best_y = (int(run["rows"][-1, 1]), float(run["rows"][-1, 2])) if len(run["rows"]) else (0, np.inf)
        if len(run["rows"]) and best_evals < run["evals"]:  # the logger also writes a run's last evaluation
            lines.append(f"{run['evals']} {best_y:.10f}")
        x = ", ".join(_number(v) for v in run["x"])
        entries.append(f'\t\t\t{{"instance": {run["instance"]}, "evals": {run["evals"]}, "best": {{"evals": '
                       f'{best_evals}, "y": {_number(best_y)}, "x": [{x}]}}}}')
    meta = (f'{{\n\t"version": "{IOH_FORMAT_VERSION}", \n\t"suite": "{SUITE}", \n\t"function_id": {number}, \n\t'
            f'"function_name": "{name}", \n\t"maximization": false, \n\t"algorithm": {{"name": {json.dumps(method)}, '
            f'"info": {json.dumps(info)}}},\n\t"attributes": ["evaluations", "raw_y"],\n\t"scenarios": [\n\t\t'
            f'{{"dimension": {dimension},\n\t\t"path": "{data}",\n\t\t"runs": [\n' + ",\n".join(entries)
            + "\n\t\t]}\n\t]\n}\n")
    meta_path = folder / f"IOHprofiler_f{number}_{name}.json"
    (folder / data).parent.mkdir(parents=True, exist_ok=True)
    return [write_atomic(meta_path, meta), write_atomic(folder / data, "\n".join(lines) + "\n")]


def _function_ids(pairs: Iterable[tuple[str, int]]) -> dict[tuple[str, int], int]:
    return {pair: number for number, pair in enumerate(sorted(set(pairs)), start=1)}


def _label(record: dict[str, Any]) -> str:
    sequence = Path(str(record.get("sequence", "sequence"))).name or "sequence"
    variant = record.get("variant") or ""
    return f"{sequence}[{variant}]" if variant else sequence


def _number(value: float) -> str:
    """A float as the ioh logger's JSON prints it: 10 decimals, trailing zeros (and a bare point) dropped."""
    text = f"{float(value):.10f}".rstrip("0").rstrip(".")
    return "0" if text in ("-0", "") else text
