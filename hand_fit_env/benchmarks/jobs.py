"""Benchmark jobs: one (method, sequence, budget, seed) tracking run, and its files.

A job is a small frozen dataclass, so it pickles to any executor (local processes,
Dask workers on other machines). :func:`run_job` builds its own environment and
renderer, checks that the sequence it loaded is the one planned, tracks, and returns the
result as bytes; the process that owns ``--out`` writes them (workers need no shared file
system). A job is a record (:meth:`BenchJob.record`): a canonical JSON of everything that
decides its result (the job file format :data:`JOB_FORMAT`, the method as written, the made
method's class and constructor arguments, the environment's identity, seed, budget, frames,
variant), and its file is named by the readable part and a digest of that record
(:attr:`BenchJob.key`). Per-job files:

- ``jobs/<key>.npz``: the result without wall times (:meth:`TrackResult.save` with
  ``timing=False``), byte-identical for the same job whatever ran it, with the record and the
  content digests (the sequence's data, the method's code) in its metadata under ``"bench_job"``;
- ``jobs/<key>.timing.json``: wall time per frame, host, process.

Both are written atomically (:func:`~hand_fit_env.files.write_atomic`), the timing first; a job
counts as finished when its ``.npz`` exists, reads whole and matches the job (:func:`finished`).
"""

from __future__ import annotations

import ast
import glob
import hashlib
import inspect
import json
import logging
import os
import platform
import re
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import lru_cache, partial
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

import optimizers
from hand_fit_env.files import read_json, write_atomic
from hand_fit_env.results import TrackResult
from hand_fit_env.sequences import is_foreign_name, is_suite_name
from hand_fit_env.settings import EnvSettings
from hand_fit_env.tracking import track
from optimizers.configuration import canonical_json, configuration

JOBS_FOLDER = "jobs"
#: the job file format this version writes and reads: 2 (a record keyed by its digest); files without a
#: ``"format"`` in their ``bench_job`` metadata are format 1 (before job records) and are refused
JOB_FORMAT = 2
#: ``BenchJob.reinitialise`` -> :func:`~hand_fit_env.tracking.track`'s ``reinitialise``
REINITIALISE = {"auto": "auto", "on": True, "off": False}
#: a format-2 file name ends with ``__`` and the record digest's first 10 hex digits
_KEYED = re.compile(r"__[0-9a-f]{10}$")
logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class BenchJob:
    """One tracking run: ``method`` (a method spec, ``"psopf-map"`` or ``"psopf-map(prior_weight=0)"``, the
    summary's name for it) made with ``params``, all its keyword arguments (``optimizers.make(method_name,
    **params)``, JSON values: the spec's own and ``hand-fit bench --method-param``'s) at
    ``evaluations_per_frame`` with ``seed`` on the environment ``env`` (whose ``sequence`` is a name: a suite
    name or a recording's path).
    ``frames=None`` tracks the whole sequence. ``variant`` ``"calibrated"``: ``env.shape`` is the shape
    :func:`~hand_fit_env.calibration.calibrate` found on the sequence (its own rows in the summary)."""

    method: str
    seed: int
    evaluations_per_frame: int
    env: EnvSettings
    frames: int | None = None
    params: dict[str, Any] = field(default_factory=dict, hash=False)
    variant: str = ""
    #: :func:`~hand_fit_env.tracking.track`'s ``reinitialise``: ``"auto"`` (the bench's), ``"on"`` or ``"off"``
    reinitialise: str = "auto"
    #: :func:`~hand_fit_env.tracking.track`'s ``start``: ``"auto"`` or ``"keypoints"`` (the first frame from the
    #: pose fitted to its annotated keypoints; in the record only then, so other jobs keep their keys)
    start: str = "auto"
    #: digests of what the job reads beyond its settings (``"sequence"``: :func:`sequence_digest`,
    #: ``"method"``: :func:`method_digest`), filled by :func:`~hand_fit_env.benchmarks.bench.plan`
    content: dict[str, str] = field(default_factory=dict, hash=False, compare=False)

    @property
    def label(self) -> str:
        """The sequence as the summary's rows name it: ``"<sequence> [calibrated]"`` for that variant,
        ``"<sequence> [keypoints start]"`` for jobs started from the annotated keypoints."""
        tags = [t for t in (self.variant, "keypoints start" if self.start == "keypoints" else "") if t]
        return f"{self.sequence} [{', '.join(tags)}]" if tags else self.sequence

    @property
    def sequence(self) -> str:
        """The sequence's name (``env.sequence``)."""
        return self.env.sequence

    @property
    def method_name(self) -> str:
        """The registry name of the method (``method`` without its own arguments)."""
        return self.method.partition("(")[0]

    @property
    def key(self) -> str:
        """File-name stem: the readable part (:func:`job_stem`: sequence, method, budget, seed, made
        portable) and the first 10 hex digits of SHA-256 over :meth:`record`, e.g.
        ``paper-synthetic__psopf-map_prior_weight_0___e1800__seed0__3f2a0c19be``. Two jobs whose records
        differ in anything (a constructor argument, a setting, a method name the portable part makes alike)
        have different files."""
        readable = job_stem(self.sequence, self.method, self.evaluations_per_frame, self.seed, self.variant)
        return f"{readable}__{record_digest(self.record())}"

    def record(self) -> dict[str, Any]:
        """Everything that decides the job's result, JSON data: ``format`` (:data:`JOB_FORMAT`), ``method``
        (the spec as the summary names it), ``configuration`` (the made method's class and constructor
        arguments with their defaults, :func:`optimizers.configuration.configuration`: an argument given as
        its default is the same job), ``seed``, ``evaluations_per_frame``, ``frames``, ``variant`` and the
        environment's :meth:`EnvSettings.identity` (what can change results: not the threads, nor how many
        jobs run at once), ``reinitialise``. ``hand-fit track`` writes the same record into its run's
        ``estimates.npz``: a run and a bench job share one format."""
        return {"format": JOB_FORMAT, "method": self.method,
                "configuration": method_configuration(self.method_name, self.params), "seed": self.seed,
                "evaluations_per_frame": self.evaluations_per_frame, "frames": self.frames,
                "variant": self.variant, "reinitialise": self.reinitialise, **self.env.identity(),
                **({"start": self.start} if self.start != "auto" else {})}

    def config(self) -> dict[str, Any]:
        """What the job file's metadata holds under ``"bench_job"``: :meth:`record`, ``params`` (the keyword
        arguments as given) and ``content`` (the digests of the sequence's data and the method's code,
        :attr:`content`)."""
        return {**self.record(), "params": dict(self.params), "content": dict(self.content)}


def record_digest(record: dict[str, Any]) -> str:
    """The first 10 hex digits of SHA-256 over ``record``'s canonical JSON (sorted keys, no spaces)."""
    return hashlib.sha256(canonical_json(record).encode()).hexdigest()[:10]


def method_configuration(method: str, params: dict[str, Any]) -> dict[str, Any]:
    """The class and constructor arguments of ``optimizers.make(method, **params)`` (made once per
    (method, parameters) in a process)."""
    return json.loads(_method_configuration_json(method, canonical_json(params)))


@lru_cache(maxsize=256)
def _method_configuration_json(method: str, params_json: str) -> str:
    return canonical_json(configuration(optimizers.make(method, **json.loads(params_json))))


def job_stem(sequence: str, method: str, evaluations_per_frame: int, seed: int, variant: str = "") -> str:
    """The readable part of a bench job's file name (:attr:`BenchJob.key` adds the record's digest),
    ``<sequence>[__<variant>]__<method>__e<budget>__seed<seed>`` made portable, e.g.
    ``fast-motion_shape1-noisy__prior_psopf-es__e1800__seed0``; :func:`job_files` finds a job's files by it."""
    variant = f"__{variant}" if variant else ""
    return f"{sequence_stem(sequence)}{variant}__{portable_name(method)}__e{evaluations_per_frame}__seed{seed}"


def job_files(folder: Path, readable: str) -> list[Path]:
    """The result files in ``folder`` (a bench's ``jobs/``) whose readable part is ``readable`` (a
    :func:`job_stem`): one per record that shares it (other method arguments, other settings), sorted."""
    return sorted(path for path in Path(folder).glob(f"{glob.escape(readable)}__*.npz")
                  if _KEYED.search(path.stem) and path.stem[: -len("__0123456789")] == readable)


def sequence_stem(sequence: str) -> str:
    """A sequence's part of file names: a suite name as it is; a recording's folder or file name and the
    first 10 hex digits of the SHA-256 of its path as given (``rec1-3f2a...``: two folders of one name
    stay apart); characters other than letters, digits, ``_ . -`` made ``_``."""
    if is_suite_name(sequence) or is_foreign_name(sequence):
        return portable_name(sequence)
    return f"{portable_name(Path(sequence).name or sequence)}-{hashlib.sha256(sequence.encode()).hexdigest()[:10]}"


def sequence_digest(sequence: Any) -> str:
    """16 hex digits of SHA-256 over what a loaded sequence holds: frames (a recording's, after its depth
    scale and mask), ground truth, keypoints, camera, masks, a synthetic sequence's noise model and shape.
    A recording changed in place gets another digest, so its finished jobs are run again."""
    digest = hashlib.sha256(type(sequence).__name__.encode())
    lazy = getattr(sequence, "lazy", False)
    for name in ("frames", "ground_truth", "keypoints", "masks"):
        if lazy and name in ("frames", "masks"):  # frame by frame: the same bytes as the whole stack's
            value = sequence.iter_frames() if name == "frames" else sequence.masks
            if value is not None:
                dtype = np.dtype(np.float32 if name == "frames" else bool)
                digest.update(f"{name}{dtype}{sequence.stack_shape}".encode())
                for frame in value:
                    digest.update(memoryview(np.ascontiguousarray(frame)).cast("B"))
            continue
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
    The source is read as code (:func:`code_digest`): a docstring, a comment or the layout changed does not
    change the digest, a statement does. A change to the method's own code gives another digest; a change
    elsewhere (the tracking loop, the renderer) does not: use a fresh ``--out`` after upgrading the package."""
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
            digest.update(code_digest(inspect.getsource(modules[name])).encode())
        except (OSError, TypeError):  # no source on disk: the name alone
            digest.update(name.encode())
    for library in libraries:
        digest.update(library.encode())
    return digest.hexdigest()[:16]


def code_digest(source: str) -> str:
    """SHA-256 hex of Python ``source`` as code: its syntax tree without docstrings (a module's, a class's,
    a function's first string statement), so comments, docstrings and layout do not count; the text
    itself where it does not parse."""
    try:
        tree = ast.parse(source)
    except SyntaxError:
        return hashlib.sha256(source.encode()).hexdigest()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(getattr(body[0], "value", None), ast.Constant) \
                    and isinstance(body[0].value.value, str):
                node.body = body[1:] or [ast.Pass()]
    return hashlib.sha256(ast.dump(tree, annotate_fields=False).encode()).hexdigest()


def portable_name(text: str) -> str:
    """``text`` for a file name: characters other than letters, digits, ``_ . -`` become ``_``."""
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
    ``progress(key, frames_done, frames)`` is called after each frame.

    Raises:
        ValueError: the sequence this process loads is not the planned one (its :func:`sequence_digest`
            differs from ``job.content["sequence"]``: a recording changed, or another on a worker's disk).
    """
    report = None if progress is None else partial(progress, job.key)
    env = job.env.make_env()
    try:
        planned = job.content.get("sequence")
        loaded = sequence_digest(env.unwrapped.sequence) if planned else None
        if planned and loaded != planned:
            raise ValueError(f"job {job.key}: the sequence {job.sequence} this worker loaded (digest {loaded}) is not "
                             f"the one planned ({planned}): its files differ on this machine")
        result = track(env, optimizers.make(job.method_name, **job.params), job.evaluations_per_frame,
                       seed=job.seed, max_frames=job.frames, progress=report,
                       reinitialise=REINITIALISE[job.reinitialise], start=job.start)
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
    """A file in ``--out`` that does not belong to this run: a job file whose record is not its name's (renamed
    or altered), a calibration made with other settings."""


class JobFormatError(ValueError):
    """A job file in ``--out`` of a format this version does not read."""


def finished(out: Path, job: BenchJob, frames: int | None = None) -> bool:
    """True if ``job``'s result file exists, reads whole, holds a whole result, and was made by the same record
    and content. ``frames``: the frames the job tracks (``job.frames``, else the sequence's length, which
    the plan knows).

    A result whose content digests (:attr:`BenchJob.content`: the sequence's data, the method's code) differ
    from the job's is not finished: the job runs again and its files are replaced (a warning says why). A
    result file or timing file that cannot be read whole (a damaged archive, bad JSON), or whose result is
    not whole (another number of frames than ``frames``, estimates or errors that are not finite, per-frame
    arrays of other lengths, a timing file with another number of frames) is renamed ``<name>.corrupt``
    (kept to look at) and the job runs again.

    Raises:
        JobFormatError: the file is of another job file format (:data:`JOB_FORMAT`).
        StaleResultError: the file's record is not the job's (the file was renamed or altered).
    """
    path = result_path(out, job)
    if not path.exists():
        return False
    meta = _readable_meta(path, timing_path(out, job), job.frames if frames is None else frames)
    if meta is None:
        return False
    then = dict(meta.get("bench_job") or {})
    check_format(path, then)
    then_content = then.pop("content", None) or {}
    then.pop("params", None)  # as given: the configuration is what counts
    now = job.record()
    if then != now:
        changed = ", ".join(_difference(k, then.get(k), now.get(k))
                            for k in sorted(set(then) | set(now)) if then.get(k) != now.get(k))
        raise StaleResultError(f"{path} holds another job's record ({changed}): it was renamed or altered; "
                               "remove it")
    changed = [k for k in sorted(job.content) if then_content.get(k) != job.content[k]]
    if changed:
        logger.warning(f"running {job.key} again: {' and '.join(f'the {k} changed' for k in changed)} since "
                       f"{path} was written")
        return False
    return True


def check_format(path: Path, bench_job: dict[str, Any]) -> None:
    """``JobFormatError`` naming the version unless ``bench_job`` (a job file's metadata) is of format
    :data:`JOB_FORMAT`."""
    version = bench_job.get("format", 1)
    if version != JOB_FORMAT:
        raise JobFormatError(f"{path} is a job file of format {version!r} ({_FORMAT_NAMES.get(version, 'unknown')}); "
                             f"this version reads format {JOB_FORMAT} only: use a fresh --out folder (that "
                             "folder's summary files stay as they are)")


_FORMAT_NAMES = {1: "written before job records, hand-fit-env 0.x", JOB_FORMAT: "job records keyed by digest"}


def check_folder_format(out: Path) -> None:
    """``JobFormatError`` where ``out/jobs/`` holds a job file of another format: a format-1 file is known by
    its name (no record digest at its end; nothing is read), a later one by its metadata."""
    folder = out / JOBS_FOLDER
    if not folder.is_dir():
        return
    for path in sorted(folder.glob("*.npz")):
        if path.name.startswith("."):  # a temporary file a stopped bench left (removed under the lock)
            continue
        if not _KEYED.search(path.stem):
            raise JobFormatError(f"{path} is a job file of format 1 ({_FORMAT_NAMES[1]}); this version reads "
                                 f"format {JOB_FORMAT} only: use a fresh --out folder (that folder's summary "
                                 "files stay as they are)")


def _difference(key: str, then: Any, now: Any) -> str:
    """``key=A there, B now``; for two dicts only the entries that differ (``params.particles=60 there, ...``)."""
    if isinstance(then, dict) and isinstance(now, dict):
        return ", ".join(_difference(f"{key}.{k}", then.get(k), now.get(k))
                         for k in sorted(set(then) | set(now)) if then.get(k) != now.get(k))
    return f"{key}={then!r} there, {now!r} now"


def _readable_meta(path: Path, timing: Path, frames: int | None) -> dict[str, Any] | None:
    """The metadata of the result at ``path`` after reading every array (checking each member's CRC), checking
    that it is whole (:func:`whole_result_problem`) and reading the timing file; ``None`` where one cannot be
    read or is not whole: then both files are renamed ``.corrupt`` (kept to look at, the job runs again) and a
    warning names the damaged one."""
    try:
        result, meta = TrackResult.load_with_meta(path)
        problem = whole_result_problem(result, frames)
        if problem:
            raise ValueError(problem)
    except DAMAGED as exc:  # damaged: keep it aside, never overwrite it unseen (an OSError is not damage: raised)
        return _set_aside(path, exc, (path, timing))
    if timing.exists():
        try:
            walls = [float(v) for v in read_json(timing)["wall_time_s"]]
            if len(walls) != result.num_frames:
                raise ValueError(f"{len(walls)} wall times for {result.num_frames} frames")
        except DAMAGED as exc:
            return _set_aside(timing, exc, (path, timing))
    return meta


def whole_result_problem(result: TrackResult, frames: int | None) -> str | None:
    """What makes ``result`` not a whole job result, or ``None``: another number of frames than ``frames``
    (where given), per-frame arrays of other lengths than its estimates ``(T, D)``, or estimates, matching
    errors or evaluations that are not finite (evaluations below 0)."""
    estimates = np.asarray(result.estimates)
    if estimates.ndim != 2 or estimates.shape[1] != len(result.dof_names):
        return f"estimates of shape {estimates.shape} for {len(result.dof_names)} DOF"
    count = estimates.shape[0]
    if frames is not None and count != frames:
        return f"{count} frames where the job tracks {frames}"
    for name in ("matching_error", "evaluations"):
        values = np.asarray(getattr(result, name))
        if values.shape != (count,):
            return f"{name} of shape {values.shape} for {count} frames"
        if not np.all(np.isfinite(values)) or (name == "evaluations" and np.any(values < 0)):
            return f"{name} holds values that are not finite (or below 0)"
    if not np.all(np.isfinite(estimates)):
        return "estimates hold values that are not finite"
    return None


#: what reading a damaged result or timing file raises: a ResultFileError or FileContentError (both ValueError,
#: whatever the content raised), or a timing record without its list of numbers
DAMAGED = (ValueError, KeyError, TypeError)


def _set_aside(damaged: Path, exc: Exception, files: tuple[Path, ...]) -> None:
    for file in files:
        if file.exists():
            os.replace(file, file.with_name(file.name + ".corrupt"))
    logger.warning(f"{damaged} cannot be read ({type(exc).__name__}: {exc}); kept as {damaged.name}.corrupt, "
                   "running the job again")


def load_result(out: Path, job: BenchJob):
    """The finished job's :class:`TrackResult`, with its wall times where the timing file exists."""
    result = TrackResult.load(result_path(out, job))
    timing = timing_path(out, job)
    if timing.exists():
        result.wall_time_s = np.asarray(json.loads(timing.read_text())["wall_time_s"], dtype=np.float64)
    return result
