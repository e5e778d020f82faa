"""Benchmark jobs: one (method, sequence, budget, seed) tracking run, and its files.

A job is a small frozen dataclass, so it pickles to any executor (local processes,
Dask workers on other machines). :func:`run_job` builds its own environment and
renderer, tracks, and returns the result as bytes; the process that owns ``--out``
writes them (workers need no shared file system). Per-job files:

- ``jobs/<key>.npz``: the result without wall times (:meth:`TrackResult.save` with
  ``timing=False``), byte-identical for the same job whatever ran it, with the job's
  settings in its metadata under ``"bench_job"``;
- ``jobs/<key>.timing.json``: wall time per frame, host, process.

Both are written atomically (temporary file, then rename), the timing first, so a
job counts as finished exactly when its ``.npz`` exists.
"""

from __future__ import annotations

import json
import os
import platform
import re
import tempfile
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

JOBS_FOLDER = "jobs"


@dataclass(frozen=True)
class BenchJob:
    """One tracking run. ``frames=None`` tracks the whole sequence; ``tessellation=None``
    keeps the model's own primitive meshes (always ``None`` for the ray-tracing backends);
    ``scale`` scales the 640x480 Kinect camera; ``backend`` is the renderer. ``threads``
    (raycast only) changes the speed, not the result, so it is not part of the job's
    identity (:meth:`config`). ``params`` are the optimizer's keyword arguments
    (``optimizers.make(method, **params)``, JSON values; ``hand-fit bench --method-param``)."""

    method: str
    sequence: str
    seed: int
    evaluations_per_frame: int
    frames: int | None = None
    scale: float = 0.5
    tessellation: tuple[int, int] | None = (12, 6)
    backend: str = "egl"
    threads: int | None = field(default=None, compare=False)
    params: dict[str, Any] = field(default_factory=dict, hash=False)

    @property
    def key(self) -> str:
        """File-name stem per (sequence, method, budget, seed), portable: characters other than
        letters, digits, ``_ . -`` become ``_`` (``ng:NGOpt`` -> ``ng_NGOpt``). Two names that differ
        only there share a file, and :func:`finished` then refuses the other's settings."""
        sequence = re.sub(r"[^A-Za-z0-9_.-]+", "_", Path(self.sequence).name or self.sequence)
        method = re.sub(r"[^A-Za-z0-9_.-]+", "_", self.method)
        return f"{sequence}__{method}__e{self.evaluations_per_frame}__seed{self.seed}"

    def env_settings(self):
        """The job's :class:`~hand_fit_env.settings.EnvSettings` (a recording brings its own camera;
        a synthetic sequence uses the Kinect camera at ``scale``)."""
        from hand_fit_env.settings import EnvSettings

        return EnvSettings(sequence=self.sequence, scale=self.scale, backend=self.backend,
                           tessellation=self.tessellation, threads=self.threads)

    def config(self) -> dict[str, Any]:
        """JSON-friendly settings; a finished job is reused only when these are equal."""
        config = asdict(self)
        del config["threads"]
        if not self.params:
            del config["params"]  # as in files written before jobs had parameters
        config["tessellation"] = list(self.tessellation) if self.tessellation else None
        return config


@dataclass(frozen=True)
class JobOutput:
    """What a worker sends back: the job, its ``.npz`` bytes and its timing record."""

    job: BenchJob
    result_npz: bytes
    timing: dict[str, Any]


def run_job(job: BenchJob, progress: Any = None) -> JobOutput:
    """Track ``job`` in this process with a fresh environment; deterministic for its seed.

    Args:
        progress: ``None``, a callable ``progress(key, frames_done, frames)``, or a queue
            whose ``put((key, frames_done, frames))`` reports each frame.
    """
    os.environ.setdefault("MUJOCO_GL", "egl")
    import optimizers

    report = _progress_reporter(job.key, progress)
    env = job.env_settings().make_env()
    try:
        result = optimizers.track(env, optimizers.make(job.method, **job.params), job.evaluations_per_frame,
                                  seed=job.seed, max_frames=job.frames, progress=report or False)
    finally:
        env.close()
    with tempfile.TemporaryDirectory() as folder:
        path = result.save(Path(folder) / "result.npz", timing=False, extra_meta={"bench_job": job.config()})
        data = path.read_bytes()
    timing = {
        "wall_time_s": [float(v) for v in result.wall_time_s],
        "host": platform.node(),
        "pid": os.getpid(),
    }
    return JobOutput(job, data, timing)


def _progress_reporter(key: str, progress: Any) -> Callable[[int, int], None] | None:
    if progress is None:
        return None
    if callable(progress):
        return lambda done, frames: progress(key, done, frames)
    return lambda done, frames: progress.put((key, done, frames))


def result_path(out: Path, job: BenchJob) -> Path:
    return out / JOBS_FOLDER / f"{job.key}.npz"


def timing_path(out: Path, job: BenchJob) -> Path:
    return out / JOBS_FOLDER / f"{job.key}.timing.json"


def write_output(out: Path, output: JobOutput) -> Path:
    """Write a finished job's files under ``out/jobs/`` atomically; returns the ``.npz`` path."""
    folder = out / JOBS_FOLDER
    folder.mkdir(parents=True, exist_ok=True)
    _atomic_write(timing_path(out, output.job), json.dumps(output.timing, indent=1).encode())
    return _atomic_write(result_path(out, output.job), output.result_npz)


def _atomic_write(path: Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` through a temporary file and a rename, with the mode a plain
    ``open()`` would give (``0o666`` less the umask; ``mkstemp`` alone makes ``0o600``)."""
    fd, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".part")
    try:
        os.chmod(temporary, 0o666 & ~_umask())
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise
    return path


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


class StaleResultError(ValueError):
    """A file in ``--out`` was made by a job with other settings."""


def finished(out: Path, job: BenchJob) -> bool:
    """True if ``job``'s result file exists with the same settings.

    Raises:
        StaleResultError: the file exists but was made with other settings, or cannot be read.
    """
    from optimizers.results import TrackResult

    path = result_path(out, job)
    if not path.exists():
        return False
    try:
        meta = TrackResult.load_meta(path)
    except Exception as exc:  # a truncated or foreign file: say which, never overwrite it silently
        raise StaleResultError(f"{path} is not a readable result file ({exc}); delete it to rerun that job") from exc
    then, now = dict(meta.get("bench_job") or {}), job.config()
    then.setdefault("backend", "egl")  # files written before the backend was a setting were all EGL
    if then != now:
        changed = ", ".join(f"{k}={then.get(k)!r} there, {now.get(k)!r} now"
                            for k in sorted(set(then) | set(now)) if then.get(k) != now.get(k))
        raise StaleResultError(f"{path} was made with other settings ({changed}); "
                               "use another --out folder or the same settings")
    return True


def load_result(out: Path, job: BenchJob):
    """The finished job's :class:`TrackResult`, with its wall times where the timing file exists."""
    import numpy as np

    from optimizers.results import TrackResult

    result = TrackResult.load(result_path(out, job))
    timing = timing_path(out, job)
    if timing.exists():
        result.wall_time_s = np.asarray(json.loads(timing.read_text())["wall_time_s"], dtype=np.float64)
    return result
