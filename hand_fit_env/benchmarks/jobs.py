"""Benchmark jobs: one (method, sequence, budget, seed) tracking run, and its files.

A job is a small frozen dataclass, so it pickles to any executor (local processes,
Dask workers on other machines). :func:`run_job` builds its own environment and
renderer, tracks, and returns the result as bytes; the process that owns ``--out``
writes them (workers need no shared file system). Per-job files:

- ``jobs/<key>.npz``: the result without wall times (:meth:`TrackResult.save` with
  ``timing=False``), byte-identical for the same job whatever ran it, with the job's
  settings in its metadata under ``"bench_job"``;
- ``jobs/<key>.timing.json``: wall time per frame, host, process.

Both are written atomically (:func:`~hand_fit_env.files.write_atomic`), the timing first; a job
counts as finished when its ``.npz`` exists, reads whole and matches the job (:func:`finished`).
"""

from __future__ import annotations

import hashlib
import inspect
import json
import logging
import os
import platform
import re
import sys
import zipfile
import zlib
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import lru_cache, partial
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

import optimizers
from hand_fit_env.files import write_atomic
from hand_fit_env.results import TrackResult
from hand_fit_env.sequences import is_foreign_name, is_suite_name
from hand_fit_env.settings import EnvSettings
from hand_fit_env.tracking import track

JOBS_FOLDER = "jobs"
logger = logging.getLogger(__name__)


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
    #: digests of what the job reads beyond its settings (``"sequence"``: :func:`sequence_digest`,
    #: ``"method"``: :func:`method_digest`), filled by :func:`~hand_fit_env.benchmarks.bench.plan`
    content: dict[str, str] = field(default_factory=dict, hash=False, compare=False)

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
        letters, digits, ``_ . -`` become ``_`` (``ng:NGOpt`` -> ``ng_NGOpt``); a recording's part is its
        name and a digest of its whole path (:func:`sequence_stem`). Two method names that differ only in
        those characters share a file, and :func:`finished` then refuses the other's settings."""
        return job_stem(self.sequence, self.method, self.evaluations_per_frame, self.seed, self.variant)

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
        if self.content:
            config["content"] = dict(self.content)
        return config


def job_stem(sequence: str, method: str, evaluations_per_frame: int, seed: int, variant: str = "") -> str:
    """The file-name stem of a bench job (:attr:`BenchJob.key`),
    ``<sequence>[__<variant>]__<method>__e<budget>__seed<seed>`` made portable, e.g.
    ``fast-motion_shape1-noisy__prior_psopf-es__e1800__seed0`` (its ``.npz`` holds the result)."""
    variant = f"__{variant}" if variant else ""
    return f"{sequence_stem(sequence)}{variant}__{_portable(method)}__e{evaluations_per_frame}__seed{seed}"


def sequence_stem(sequence: str) -> str:
    """A sequence's part of file names: a suite name as it is; a recording's folder or file name and the
    first 10 hex digits of the SHA-256 of its path as given (``rec1-3f2a...``: two folders of one name
    stay apart); characters other than letters, digits, ``_ . -`` made ``_``."""
    if is_suite_name(sequence) or is_foreign_name(sequence):
        return _portable(sequence)
    return f"{_portable(Path(sequence).name or sequence)}-{hashlib.sha256(sequence.encode()).hexdigest()[:10]}"


def sequence_digest(sequence: Any) -> str:
    """16 hex digits of SHA-256 over what a loaded sequence holds: frames (a recording's, after its depth
    scale and mask), ground truth, keypoints, camera, masks, a synthetic sequence's noise model and shape.
    A recording changed in place gets another digest, so its finished jobs are run again."""
    digest = hashlib.sha256(type(sequence).__name__.encode())
    for name in ("frames", "ground_truth", "keypoints", "masks"):
        value = getattr(sequence, name, None)
        if value is not None:
            array = np.ascontiguousarray(value)
            digest.update(f"{name}{array.dtype}{array.shape}".encode())
            digest.update(memoryview(array).cast("B"))  # no copy of a large recording
    for name in ("camera", "noise", "shape", "keypoint_names"):
        digest.update(f"{name}={getattr(sequence, name, None)!r}".encode())
    scene = getattr(sequence, "scene", None)
    if scene is not None:  # absent for the hand alone, so those digests are what they were
        digest.update(f"scene={scene!r}".encode())
    return digest.hexdigest()[:16]


def method_digest(method: str, params: dict[str, Any]) -> str:
    """16 hex digits of SHA-256 over the source of the modules that define ``optimizers.make(method, **params)``'s
    class and its bases (and the modules of their own package they take names from), the same for every
    optimizer it wraps (a family's inner method, e.g. ``psopf-es`` in ``prior:psopf-es``), and the
    ``__version__`` of each library module these optimizers hold (pycma, nevergrad), as this process has them.
    A change to the method's own code gives another digest; a change elsewhere (the tracking loop, the
    renderer) does not: use a fresh ``--out`` after upgrading the package."""
    modules: dict[str, ModuleType] = {}
    libraries: list[str] = []
    pending = [optimizers.make(method, **params)]
    while pending:
        optimizer = pending.pop()
        for cls in type(optimizer).__mro__:
            module = sys.modules.get(cls.__module__)
            if module is None or cls.__module__ in ("builtins", "abc", "typing"):
                continue
            modules[module.__name__] = module
            package = module.__name__.split(".")[0]
            for value in vars(module).values():  # the helpers it imports from its own package
                home = sys.modules.get(getattr(value, "__module__", "") or "")
                if home is not None and home.__name__.split(".")[0] == package:
                    modules[home.__name__] = home
        for value in vars(optimizer).values():
            if isinstance(value, ModuleType):
                libraries.append(f"{value.__name__}={getattr(value, '__version__', '?')}")
            elif isinstance(value, optimizers.Optimizer):  # a wrapped method
                pending.append(value)
    digest = hashlib.sha256()
    for name in sorted(modules):
        try:
            digest.update(inspect.getsource(modules[name]).encode())
        except (OSError, TypeError):  # no source on disk: the name alone
            digest.update(name.encode())
    for library in libraries:
        digest.update(library.encode())
    return digest.hexdigest()[:16]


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
    report = None if progress is None else partial(progress, job.key)
    env = job.env.make_env()
    try:
        result = track(env, optimizers.make(job.method, **job.params), job.evaluations_per_frame,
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
    """True if ``job``'s result file exists, reads whole, and was made with the same settings and content.

    A result whose content digests (:attr:`BenchJob.content`: the sequence's data, the method's code) differ
    from the job's, or that has none (written before jobs recorded them), is not finished: the job runs
    again and its files are replaced (a warning says why). A result file or timing file that cannot be read
    whole (a damaged archive, bad JSON) is renamed ``<name>.corrupt`` (kept to look at) and the job runs
    again.

    Raises:
        StaleResultError: the file was made with other settings (another ``--out`` is wanted).
    """
    path = result_path(out, job)
    if not path.exists():
        return False
    meta = _readable_meta(path, timing_path(out, job))
    if meta is None:
        return False
    then, now = dict(meta.get("bench_job") or {}), job.config()
    then_content, now_content = then.pop("content", None), now.pop("content", None)
    for config in (then, now):  # parameters given as their defaults are the same method
        config["params"] = _effective_params(config.get("method"), config.get("params") or {})
    then.setdefault("backend", "egl")  # files written before the backend was a setting were all EGL
    if now.get("scale") is None and then.get("scale") is not None and not _is_named(now.get("sequence", "")):
        then["scale"] = None  # a recording keeps its own camera; files written before stored the unused --scale
    if then != now:
        changed = ", ".join(_difference(k, then.get(k), now.get(k))
                            for k in sorted(set(then) | set(now)) if then.get(k) != now.get(k))
        raise StaleResultError(f"{path} was made with other settings ({changed}); "
                               "use another --out folder or the same settings")
    changed = [k for k in sorted(now_content or {}) if (then_content or {}).get(k) != now_content[k]]
    if changed:
        what = (" and ".join(f"the {k} changed" for k in changed) if then_content
                else "it was written before jobs recorded their content")
        logger.warning(f"running {job.key} again: {what} since {path} was written")
        return False
    return True


def _difference(key: str, then: Any, now: Any) -> str:
    """``key=A there, B now``; for two dicts only the entries that differ (``params.particles=60 there, ...``)."""
    if isinstance(then, dict) and isinstance(now, dict):
        return ", ".join(_difference(f"{key}.{k}", then.get(k), now.get(k))
                         for k in sorted(set(then) | set(now)) if then.get(k) != now.get(k))
    return f"{key}={then!r} there, {now!r} now"


def _effective_params(method: Any, params: dict[str, Any]) -> Any:
    """``method``'s full parameters (:meth:`Optimizer.params`, defaults included) when made with ``params``,
    JSON-normalised; ``params`` as they are where the method cannot be made so. Made once per (method,
    parameters) in a process, not for every job file read."""
    try:
        return json.loads(_effective_params_json(method, json.dumps(params, sort_keys=True)))
    except Exception:  # an old file's method or parameters that no longer exist: compare them as written
        return params


@lru_cache(maxsize=256)
def _effective_params_json(method: str, params_json: str) -> str:
    return json.dumps(optimizers.make(method, **json.loads(params_json)).params(), sort_keys=True)


def _readable_meta(path: Path, timing: Path) -> dict[str, Any] | None:
    """The metadata of the result at ``path`` after reading every array (checking each member's CRC) and the
    timing file; ``None`` where one cannot be read: then both files are renamed ``.corrupt`` (kept to look
    at, the job runs again) and a warning names the damaged one."""
    try:
        TrackResult.load(path)
        meta = TrackResult.load_meta(path)
    except DAMAGED as exc:  # damaged: keep it aside, never overwrite it unseen (an OSError is not damage: raised)
        return _set_aside(path, exc, (path, timing))
    if timing.exists():
        try:
            [float(v) for v in json.loads(timing.read_text())["wall_time_s"]]
        except DAMAGED as exc:
            return _set_aside(timing, exc, (path, timing))
    return meta


#: what reading a damaged result or timing file raises (a truncated or altered archive, bad JSON, missing keys)
DAMAGED = (zipfile.BadZipFile, zlib.error, EOFError, ValueError, KeyError, TypeError, IndexError)


def _set_aside(damaged: Path, exc: Exception, files: tuple[Path, ...]) -> None:
    for file in files:
        if file.exists():
            os.replace(file, file.with_name(file.name + ".corrupt"))
    logger.warning(f"{damaged} cannot be read ({type(exc).__name__}: {exc}); kept as {damaged.name}.corrupt, "
                   "running the job again")


def _is_named(sequence: str) -> bool:
    return is_suite_name(sequence) or is_foreign_name(sequence)


def load_result(out: Path, job: BenchJob):
    """The finished job's :class:`TrackResult`, with its wall times where the timing file exists."""
    result = TrackResult.load(result_path(out, job))
    timing = timing_path(out, job)
    if timing.exists():
        result.wall_time_s = np.asarray(json.loads(timing.read_text())["wall_time_s"], dtype=np.float64)
    return result
