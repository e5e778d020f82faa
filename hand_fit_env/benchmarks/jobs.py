"""Benchmark jobs: one (method, sequence, budget, seed) tracking run, and its files.

A job is a small frozen dataclass, so it pickles to any executor (local processes,
Dask workers on other machines). :func:`run_job` builds its own environment and
renderer, tracks, and returns the result as bytes; the process that owns ``--out``
writes them (workers need no shared file system). Per-job files:

- ``jobs/<key>.npz``: the result without wall times (:meth:`TrackResult.save` with
  ``timing=False``), byte-identical for the same job whatever ran it, with the job's
  settings in its metadata under ``"bench_job"``;
- ``jobs/<key>.timing.json``: wall time per frame, host, process.

Both are written atomically (:func:`~hand_fit_env.files.write_atomic`), the timing first, so a
job counts as finished exactly when its ``.npz`` exists.
"""

from __future__ import annotations

import json
import os
import platform
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

import optimizers
from hand_fit_env.files import write_atomic
from hand_fit_env.sequences import is_foreign_name, is_suite_name
from hand_fit_env.settings import EnvSettings
from optimizers.results import TrackResult

JOBS_FOLDER = "jobs"


@dataclass(frozen=True)
class BenchJob:
    """One tracking run: ``method`` (with ``params``, its keyword arguments: ``optimizers.make(method,
    **params)``, JSON values; ``hand-fit bench --method-param``) at ``evaluations_per_frame`` with ``seed``
    on the environment ``env`` (whose ``sequence`` is a name: a suite name or a recording's path).
    ``frames=None`` tracks the whole sequence. ``variant`` ``"calibrated"``: ``env.shape`` is the shape
    :func:`~hand_fit_env.calibration.calibrate` found on the sequence (its own rows in the summary)."""

    method: str
    seed: int
    evaluations_per_frame: int
    env: EnvSettings
    frames: int | None = None
    params: dict[str, Any] = field(default_factory=dict, hash=False)
    variant: str = ""

    @property
    def label(self) -> str:
        """The sequence as the summary's rows name it: ``"<sequence> [calibrated]"`` for that variant."""
        return f"{self.sequence} [{self.variant}]" if self.variant else self.sequence

    @property
    def sequence(self) -> str:
        """The sequence's name (``env.sequence``)."""
        return self.env.sequence

    @property
    def key(self) -> str:
        """File-name stem per (sequence, method, budget, seed), portable: characters other than
        letters, digits, ``_ . -`` become ``_`` (``ng:NGOpt`` -> ``ng_NGOpt``). Two names that differ
        only there share a file, and :func:`finished` then refuses the other's settings."""
        method, budget = _portable(self.method), self.evaluations_per_frame
        variant = f"__{self.variant}" if self.variant else ""
        return f"{sequence_stem(self.sequence)}{variant}__{method}__e{budget}__seed{self.seed}"

    def config(self) -> dict[str, Any]:
        """The job's identity, JSON-friendly: a finished job is reused only when these are equal. The
        environment's part is :meth:`EnvSettings.identity` (what can change results: not the threads,
        nor how many jobs run at once)."""
        config = {"method": self.method, "seed": self.seed, "evaluations_per_frame": self.evaluations_per_frame,
                  "frames": self.frames, **self.env.identity()}
        if self.params:  # absent, as in files written before jobs had parameters
            config["params"] = self.params
        if self.variant:
            config["variant"] = self.variant
        return config


def sequence_stem(sequence: str) -> str:
    """A sequence's part of file names: a recording's folder or file name, a suite name as it is, with
    characters other than letters, digits, ``_ . -`` made ``_``."""
    return _portable(Path(sequence).name or sequence)


def _portable(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", text)


@dataclass(frozen=True)
class JobOutput:
    """What a worker sends back: the job, its ``.npz`` bytes and its timing record."""

    job: BenchJob
    result_npz: bytes
    timing: dict[str, Any]


FrameProgress = Callable[[str, int, int], None]
"""``progress(job_key, frames_done, frames)``, called after each frame of a job."""


def run_job(job: BenchJob, progress: FrameProgress | None = None) -> JobOutput:
    """Track ``job`` in this process with a fresh environment; deterministic for its seed.
    ``progress(key, frames_done, frames)`` is called after each frame."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    report = None if progress is None else partial(progress, job.key)
    env = job.env.make_env()
    try:
        result = optimizers.track(env, optimizers.make(job.method, **job.params), job.evaluations_per_frame,
                                  seed=job.seed, max_frames=job.frames, progress=report)
    finally:
        env.close()
    data = result.npz_bytes(timing=False, extra_meta={"bench_job": job.config()})
    timing = {
        "wall_time_s": [float(v) for v in result.wall_time_s],
        "host": platform.node(),
        "pid": os.getpid(),
    }
    return JobOutput(job, data, timing)


def result_path(out: Path, job: BenchJob) -> Path:
    return out / JOBS_FOLDER / f"{job.key}.npz"


def timing_path(out: Path, job: BenchJob) -> Path:
    return out / JOBS_FOLDER / f"{job.key}.timing.json"


def write_output(out: Path, output: JobOutput) -> Path:
    """Write a finished job's files under ``out/jobs/`` atomically; returns the ``.npz`` path."""
    folder = out / JOBS_FOLDER
    folder.mkdir(parents=True, exist_ok=True)
    write_atomic(timing_path(out, output.job), json.dumps(output.timing, indent=1))
    return write_atomic(result_path(out, output.job), output.result_npz)


class StaleResultError(ValueError):
    """A file in ``--out`` was made by a job with other settings."""


def finished(out: Path, job: BenchJob) -> bool:
    """True if ``job``'s result file exists with the same settings.

    Raises:
        StaleResultError: the file exists but was made with other settings, or cannot be read.
    """
    path = result_path(out, job)
    if not path.exists():
        return False
    try:
        meta = TrackResult.load_meta(path)
    except Exception as exc:  # a truncated or foreign file: say which, never overwrite it silently
        raise StaleResultError(f"{path} is not a readable result file ({exc}); delete it to rerun that job") from exc
    then, now = dict(meta.get("bench_job") or {}), job.config()
    then.setdefault("backend", "egl")  # files written before the backend was a setting were all EGL
    if now.get("scale") is None and then.get("scale") is not None and not _is_named(now.get("sequence", "")):
        then["scale"] = None  # a recording keeps its own camera; files written before stored the unused --scale
    if then != now:
        changed = ", ".join(f"{k}={then.get(k)!r} there, {now.get(k)!r} now"
                            for k in sorted(set(then) | set(now)) if then.get(k) != now.get(k))
        raise StaleResultError(f"{path} was made with other settings ({changed}); "
                               "use another --out folder or the same settings")
    return True


def _is_named(sequence: str) -> bool:
    return is_suite_name(sequence) or is_foreign_name(sequence)


def load_result(out: Path, job: BenchJob):
    """The finished job's :class:`TrackResult`, with its wall times where the timing file exists."""
    result = TrackResult.load(result_path(out, job))
    timing = timing_path(out, job)
    if timing.exists():
        result.wall_time_s = np.asarray(json.loads(timing.read_text())["wall_time_s"], dtype=np.float64)
    return result
