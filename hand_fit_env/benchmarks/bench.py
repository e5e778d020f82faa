"""Search methods side by side on one objective and budget, as a library: :func:`plan`, :func:`run`,
:func:`summarise` (``hand-fit bench`` parses its options and calls these).

Every (sequence, method, evaluations-per-frame, seed) is an independent, deterministic job
(:mod:`hand_fit_env.benchmarks.jobs`). Finished jobs are files in ``out/jobs/``; running the same plan
again skips them, so an interrupted bench resumes where it stopped. :func:`summarise` writes
``summary.csv``, ``summary.json``, ``summary.md`` (Table 1 statistics per method,
:mod:`~hand_fit_env.benchmarks.report`) and PNG plots (:mod:`~hand_fit_env.benchmarks.plots`)::

    from hand_fit_env.benchmarks import bench
    from hand_fit_env.benchmarks.executors import open_runner
    from hand_fit_env.settings import CLI_DEFAULTS

    the_plan = bench.plan(["pso", "psopf"], ["paper-synthetic"], seeds=3,
                          env=CLI_DEFAULTS.replace(backend="raycast", tessellation=None), out="results")
    with open_runner(jobs=2) as runner:
        outcome = bench.run(the_plan, runner)
    if not outcome.failures:
        rows, written = bench.summarise(the_plan, outcome)
"""

from __future__ import annotations

import dataclasses
import json
import logging
import os
import platform
import signal
import threading
import time
import traceback
from collections.abc import Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, BrokenExecutor, Future, wait
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

import optimizers
from hand_fit_env.benchmarks import anytime, report
from hand_fit_env.benchmarks.executors import Runner
from hand_fit_env.benchmarks.jobs import (
    BenchJob,
    JobOutput,
    StaleResultError,
    check_folder_format,
    finished,
    load_result,
    method_digest,
    run_job,
    sequence_digest,
    sequence_stem,
    write_output,
)
from hand_fit_env.calibration import calibrate
from hand_fit_env.files import ResultWriteError, writable_folder, write_atomic
from hand_fit_env.model import HandModel
from hand_fit_env.sequences import absolute_sequence_name
from hand_fit_env.sequences.suite import SEQUENCE_GROUPS
from hand_fit_env.settings import CLI_DEFAULTS, EnvSettings
from hand_fit_env.shape import HandShape
from hand_fit_env.tracking import check_start
from optimizers.checks import integer
from optimizers.configuration import method_label, parse_method_spec

logger = logging.getLogger(__name__)

CALIBRATION_FOLDER = "calibration"
CALIBRATED = "calibrated"
#: the key of a calibration's ``.settings.json`` that holds the digest of the sequence's data it was made on
SEQUENCE_DIGEST_KEY = "sequence_digest"


@dataclass(frozen=True)
class BenchPlan:
    """The checked jobs of a bench and where they go.

    Attributes:
        jobs: every job, in order (sequence, budget, seed, method).
        frames: frames each sequence's jobs track.
        out: the results folder.
        methods, sequences, budgets: as asked (``suite`` expanded).
        seeds: the seeds each method runs with, sorted (``plan(seeds=3)``: ``[0, 1, 2]``).
        env: the environment of every job, but for its sequence.
        reference: the method others are compared with in the summary, or ``None``.
        plots: whether :func:`summarise` draws the plots.
        metric: what the comparison and the leaderboard rank by (:data:`~hand_fit_env.benchmarks.report.METRICS`).
        calibrate: whether every job also runs at the shape :func:`~hand_fit_env.calibration.calibrate` finds on
            its sequence (the ``"calibrated"`` variant, rows of their own).
        truths: each sequence's ground-truth poses ``(T, D)`` (``None`` without), read once by :func:`plan`
            for the summary's per-group errors.
    """

    jobs: list[BenchJob]
    frames: dict[str, int]
    out: Path
    methods: list[str]
    sequences: list[str]
    seeds: list[int]
    budgets: list[int]
    env: EnvSettings
    reference: str | None
    plots: bool
    metric: str = report.DEFAULT_METRIC
    calibrate: bool = False
    truths: dict[str, np.ndarray | None] = field(default_factory=dict, compare=False, repr=False)

    def calibration_path(self, sequence: str) -> Path:
        """Where the shape calibrated on ``sequence`` is kept: ``out/calibration/<sequence>.json`` for a suite
        name, with a digest of the whole path for a recording (two folders of one name stay apart); the
        settings it was calibrated with are beside it (``.settings.json``)."""
        return self.out / CALIBRATION_FOLDER / f"{sequence_stem(sequence)}.json"

    def sequence_digest(self, sequence: str) -> str:
        """:func:`~hand_fit_env.benchmarks.jobs.sequence_digest` of ``sequence``'s data, as its jobs carry it."""
        return next(job.content.get("sequence", "") for job in self.jobs if job.sequence == sequence)

    def job_env(self, sequence: str) -> EnvSettings:
        """The environment of ``sequence``'s jobs (``camera`` ``None`` where the sequence brings its own)."""
        return next(job.env for job in self.jobs if job.sequence == sequence)

    def all_jobs(self) -> list[BenchJob]:
        """:attr:`jobs`, then, with :attr:`calibrate`, each again at its sequence's calibrated shape, for the
        sequences calibrated so far (:func:`run` calibrates the others first)."""
        calibrated = []
        if self.calibrate:
            kept = {name: _load_calibration(self, name) for name in self.sequences
                    if self.calibration_path(name).exists()}
            shapes = {name: shape for name, shape in kept.items() if shape is not None}
            calibrated = [dataclasses.replace(job, env=job.env.replace(shape=shapes[job.sequence]),
                                              variant=CALIBRATED) for job in self.jobs if job.sequence in shapes]
        return self.jobs + calibrated

    def pending(self) -> list[BenchJob]:
        """The jobs without a finished result file in :attr:`out`.

        Raises:
            StaleResultError: a result file there holds another job's record. (A folder of job files of
                another format was refused by :func:`plan`.)
        """
        return [job for job in self.all_jobs() if not finished(self.out, job, self.frames[job.sequence])]


@dataclass
class BenchOutcome:
    """What :func:`run` did: the jobs it ran, where, how long, and the failures (job, exception)."""

    ran: int
    where: str
    seconds: float
    failures: list[tuple[BenchJob, BaseException]] = field(default_factory=list)


def plan(methods: Sequence[str], sequences: Sequence[str] = ("paper-synthetic",), *, seeds: int | Sequence[int] = 3,
         evaluations_per_frame: Sequence[int] = (1800,), env: EnvSettings = CLI_DEFAULTS, frames: int | None = None,
         params: dict[str, Any] | None = None, out: str | os.PathLike[str] = "results", reference: str | None = None,
         plots: bool = True, metric: str = report.DEFAULT_METRIC, calibrate: bool = False,
         start: str = "auto") -> BenchPlan:
    """Check everything that can fail before work starts and list the jobs.

    Args:
        methods: method specs: optimizer names (``optimizers.available()``, families such as ``ng:NGOpt``),
            each optionally with its own keyword arguments, ``"psopf-map(prior_weight=0)"``
            (:func:`optimizers.configuration.parse_method_spec`); one name may appear with several argument
            sets, each its own rows (named by its canonical spec, :func:`~optimizers.configuration.method_label`).
        sequences: suite names or recordings; ``"suite"`` stands for the whole suite, ``"shapes"`` for
            the shape-mismatch suite.
        seeds: a count ``N`` (seeds ``0 .. N - 1`` per method) or the seeds themselves (``[100, 101]``:
            tuning seeds kept apart from the reported ones; distinct integers >= 0).
        evaluations_per_frame: budgets per frame (several: a budget sweep).
        env: the environment (its ``sequence`` is replaced by each of ``sequences``). A raycast
            environment without ``threads`` gets none here: :func:`run` leaves that to the runner.
        frames: track only the first ``frames`` frames of each sequence.
        params: keyword arguments for every method (a spec's own win where both name one).
        out: the results folder (made if missing; must be writable).
        reference: the method the summary compares every other with (default: ``psopf`` where present).
        plots: whether :func:`summarise` draws PNG plots (needs matplotlib).
        metric: what the comparison and the leaderboard rank by, one of
            :data:`~hand_fit_env.benchmarks.report.METRICS` (one metric for every sequence).
        start: :func:`~hand_fit_env.tracking.track`'s ``start`` for every job (``"keypoints"``: from the pose
            fitted to frame 0's annotated keypoints; such rows are labelled ``[keypoints start]``).
        calibrate: also run every job at the shape calibrated on its sequence (:func:`run` calibrates each
            sequence once, seed 0, with :func:`~hand_fit_env.calibration.calibrate`'s defaults, and keeps the
            shape in ``out/calibration/``).

    Raises:
        ValueError: with a message that says what was wrong and what was expected.
    """
    specs = _check_methods(methods, reference, dict(params or {}))
    methods = list(specs)
    if metric not in report.METRICS:
        raise ValueError(f"metric {metric!r}: expected one of {', '.join(report.METRICS)}")
    seeds = seed_list(seeds)
    budgets = [integer("evaluations_per_frame", b) for b in evaluations_per_frame]
    if not budgets or len(set(budgets)) != len(budgets):
        raise ValueError(f"evaluations_per_frame must be distinct integers >= 1, got {list(evaluations_per_frame)}")
    integer("frames", frames, allow_none=True, none_means="every frame")
    params = dict(params or {})
    # a recording by its absolute path: its job files are keyed by it, the same from any folder
    names = list(dict.fromkeys(absolute_sequence_name(n) for s in sequences for n in SEQUENCE_GROUPS.get(s, (s,))))
    if not names:
        raise ValueError("sequences: none given")
    model = HandModel(env.model_path, env.shape)
    envs, lengths, truths, data = {}, {}, {}, {}
    for name in names:
        envs[name], lengths[name], truths[name], data[name] = _sequence_env(env.replace(sequence=name), model,
                                                                            frames)
    _check_budgets(specs, budgets, model)
    code = {label: method_digest(name, kwargs) for label, (name, kwargs) in specs.items()}
    folder = _writable_folder(out)
    check_folder_format(folder)
    if plots:
        from hand_fit_env.benchmarks.plots import check_available

        check_available()
    reference = (method_label(*parse_method_spec(reference)) if reference
                 else report.DEFAULT_REFERENCE if report.DEFAULT_REFERENCE in methods else None)
    check_start(start)
    jobs = [BenchJob(m, seed, b, envs[name], frames, specs[m][1], start=start,
                     content={"sequence": data[name], "method": code[m]})
            for name in names for b in budgets for seed in seeds for m in methods]
    return BenchPlan(jobs, lengths, folder, methods, names, seeds, budgets, env, reference, plots, metric,
                     bool(calibrate), truths)


def seed_list(seeds: int | Sequence[int]) -> list[int]:
    """``3`` -> ``[0, 1, 2]``; a list of distinct integers >= 0 -> sorted; ``ValueError`` otherwise."""
    if isinstance(seeds, (int, np.integer)) and not isinstance(seeds, bool):
        return list(range(integer("seeds", seeds)))
    values = [integer("seed", s, minimum=0) for s in seeds]
    if not values or len(set(values)) != len(values):
        raise ValueError(f"seeds must be a count >= 1 or distinct integers >= 0, got {list(seeds)}")
    return sorted(values)


def _check_methods(methods: Sequence[str], reference: str | None,
                   params: dict[str, Any]) -> dict[str, tuple[str, dict[str, Any]]]:
    """Each method spec's canonical label -> (registry name, every keyword argument: ``params`` and the
    spec's own, the spec's winning); ``ValueError`` for an unknown name, a spec that does not parse, a
    method given twice, or a reference not among them."""
    specs: dict[str, tuple[str, dict[str, Any]]] = {}
    unknown, twice = [], []
    for text in (m.strip() for m in methods):
        if not text:
            continue
        name, own = parse_method_spec(text)
        if not optimizers.is_known(name):
            unknown.append(name)
        label = method_label(name, own)
        if label in specs:
            twice.append(label)
        specs[label] = (name, {**params, **own})
    if not specs or unknown:
        names = optimizers.available() + [f"{prefix}:<name>" for prefix in optimizers.families()]
        raise ValueError(f"methods: unknown {unknown or 'empty list'}; available: {', '.join(names)}")
    if twice:
        raise ValueError(f"methods lists a method twice: {twice}")
    if reference is not None:
        reference_label = method_label(*parse_method_spec(reference))
        if reference_label not in specs:
            raise ValueError(f"reference {reference}: not among the methods {','.join(specs)}")
    return specs


def _sequence_env(settings: EnvSettings, model: HandModel, frames: int | None):
    """The settings of the jobs on ``settings``' sequence (without a camera where the sequence brings its
    own), the frames they track, its ground truth (``None`` without) and :func:`sequence_digest`;
    ``ValueError`` naming the sequence."""
    name = settings.sequence
    try:
        sequence = settings.load_sequence(model)
    except (ValueError, OSError) as exc:
        raise ValueError(f"sequence {name}: {exc}") from exc
    length = len(sequence)
    if length == 0:
        raise ValueError(f"sequence {name}: the sequence has no frames")
    if frames is not None and frames > length:
        raise ValueError(f"frames {frames}: sequence {name} has only {length} frames")
    return settings.for_sequence(sequence), frames or length, sequence.ground_truth, sequence_digest(sequence)


def _check_budgets(specs: dict[str, tuple[str, dict[str, Any]]], budgets: list[int], model: HandModel) -> None:
    """Each method must be made with its parameters and run at each budget (:func:`optimizers.check_budget`)."""
    space = optimizers.SearchSpace.of(model)
    for label, (method, params) in specs.items():
        with_params = f" with parameters {params}" if params else ""
        try:
            optimizers.make(method, **params)
        except ImportError as exc:
            raise ValueError(f"method {label}: {exc}") from exc
        except (ValueError, TypeError) as exc:
            raise ValueError(f"method {label}{with_params}: {exc}") from exc
        for budget in budgets:
            try:
                optimizers.check_budget(lambda m=method, p=params: optimizers.make(m, **p), space, budget,
                                        model.rest_pose)
            except ValueError as exc:
                raise ValueError(f"method {exc}") from exc


def _writable_folder(out: str | os.PathLike[str]) -> Path:
    try:
        return writable_folder(out)
    except OSError as exc:
        raise ValueError(f"out {out}: not a writable folder ({exc.strerror or exc})") from exc


# ----------------------------------------------------------------------------- running
#: the signals that stop a bench as Ctrl-C does (SIGTERM: ``kill``, a batch system; SIGHUP: the terminal closed)
STOP_SIGNALS = tuple(getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, name))


class _Interrupts:
    """Remembers a Ctrl-C (SIGINT), SIGTERM or SIGHUP, each raised as ``KeyboardInterrupt``, even where library
    code turns the KeyboardInterrupt into another error (ctypes does), so a job that failed that way counts
    as interrupted, not as failed."""

    def __init__(self) -> None:
        self.seen = False

    @contextmanager
    def watching(self):
        if threading.current_thread() is not threading.main_thread():
            yield self
            return

        def handler(signum, frame):
            self.seen = True
            signal.default_int_handler(signum, frame)

        # a signal ignored on purpose (nohup's SIGHUP, a background job's SIGINT) stays ignored
        previous = {signum: signal.signal(signum, handler) for signum in STOP_SIGNALS
                    if signal.getsignal(signum) is not signal.SIG_IGN}
        try:
            yield self
        finally:
            for signum, action in previous.items():
                signal.signal(signum, action)


def threads_per_job(env: EnvSettings, runner: Runner) -> EnvSettings:
    """A raycast environment without ``threads``: the machine's cores shared among the jobs run at
    once (at least 1); other settings as they are."""
    if env.backend != "raycast" or env.threads is not None:
        return env
    return env.replace(threads=max(1, (os.cpu_count() or 1) // runner.capacity))


def run(plan: BenchPlan, runner: Runner, pending: list[BenchJob] | None = None,
        job_timeout_s: float | None = None) -> BenchOutcome:
    """Run the plan's pending jobs on ``runner``, ``runner.capacity`` at a time, writing each as it finishes;
    frame progress goes to the runner's ``frame_progress``, and one line per job, the estimates of the time
    left and each failure to this module's logger (INFO, ERROR).

    With ``plan.calibrate``, each sequence without a calibrated shape in ``out/calibration/`` is calibrated
    first, in this process. ``pending``: :meth:`BenchPlan.pending` where the caller has it already (each
    call reads every finished file whole).

    A job still running after :data:`STALL_WARNING_S` seconds, or after 5 times what its method's first
    finished job took (whichever is longer), is named in a warning (once): a method that never returns would
    otherwise hang the bench without a word. ``job_timeout_s``: a job running longer fails with
    :class:`JobTimeout`; in this process it is interrupted by ``SIGALRM`` (in the main thread), in local
    processes its pool is stopped (the other jobs of the pool run again, not counted as failed), on Dask its
    future is cancelled (Dask cannot stop a task that runs: the worker stays busy with it).

    Raises:
        KeyboardInterrupt: Ctrl-C, SIGTERM or SIGHUP; the jobs finished until then are saved.
        JobFormatError: a job file in ``out`` is of another format.
        StaleResultError: a result file in ``out`` holds another job's record.
        ResultWriteError: a job's files could not be written (a full disk).
    """
    if plan.calibrate:
        calibrate_sequences(plan)
    if pending is None:
        pending = plan.pending()
    frames_to_run = sum(plan.frames[job.sequence] for job in pending)
    evaluations = sum(plan.frames[job.sequence] * job.evaluations_per_frame for job in pending)
    total = len(plan.all_jobs())
    logger.info(f"{total} jobs: {total - len(pending)} already finished in {plan.out}, "
                f"{len(pending)} to run ({frames_to_run:,} frames, {evaluations:,} evaluations) on "
                f"{runner.description}")
    started = time.perf_counter()
    interrupts = _Interrupts()
    with interrupts.watching():
        failures = _run_pending(runner, pending, plan, interrupts, job_timeout_s)
    return BenchOutcome(len(pending), runner.description, time.perf_counter() - started, failures)


def calibrate_sequences(plan: BenchPlan) -> dict[str, HandShape]:
    """The calibrated shape of each of the plan's sequences: read from ``out/calibration/`` where it is,
    else calibrated now (seed 0) and written there."""
    shapes = {}
    for name in plan.sequences:
        path = plan.calibration_path(name)
        kept = _load_calibration(plan, name) if path.exists() else None
        if kept is not None:
            shapes[name] = kept
            continue
        settings = plan.job_env(name)
        result = calibrate(settings, seed=0)
        path.parent.mkdir(parents=True, exist_ok=True)
        written = settings.identity() | {SEQUENCE_DIGEST_KEY: plan.sequence_digest(name)}
        write_atomic(_calibration_settings_path(path), json.dumps(written, indent=1, sort_keys=True))
        shapes[name] = result.shape
        result.shape.save(path)
        logger.info(f"calibrated {name}: summed E {result.error_before:.3f} -> {result.error_after:.3f} in "
                    f"{result.seconds:.1f} s ({path})")
    return shapes


def _calibration_settings_path(path: Path) -> Path:
    return path.with_suffix(".settings.json")


def _load_calibration(plan: BenchPlan, sequence: str) -> HandShape | None:
    """The shape kept for ``sequence``; ``None`` (a warning says so) where the sequence's data changed since it
    was calibrated, or the file predates the data's digest: then it is calibrated again.

    Raises:
        StaleResultError: it was calibrated with other settings, or cannot be read.
    """
    path = plan.calibration_path(sequence)
    try:
        then = json.loads(_calibration_settings_path(path).read_text())
        shape = HandShape.load(path)
    except (OSError, ValueError) as exc:
        raise StaleResultError(f"{path}: not a readable calibration ({exc}); delete it to calibrate again") from exc
    digest = then.pop(SEQUENCE_DIGEST_KEY, None)
    now = json.loads(json.dumps(plan.job_env(sequence).identity(), sort_keys=True))
    if then != now:
        raise StaleResultError(f"{path} was calibrated with other settings; use another --out folder or delete "
                               "the calibration folder")
    if digest != plan.sequence_digest(sequence):
        logger.warning(f"calibrating {sequence} again: its data changed since {path} was written")
        return None
    return shape


def _run_pending(runner: Runner, pending: list[BenchJob], plan: BenchPlan, interrupts: _Interrupts,
                 job_timeout_s: float | None = None):
    """Keep ``runner.capacity`` jobs in flight; write each as it finishes; returns the failures."""
    queue = list(pending)
    in_flight: dict[Future, BenchJob] = {}
    watch = _JobWatch(plan, job_timeout_s)
    failures: list[tuple[BenchJob, BaseException]] = []
    losses: dict[str, int] = {}  # how often each job's worker died under it
    alone: set[str] = set()  # jobs lost twice: run one at a time, so the one that kills its worker is found
    timed: dict[tuple[str, int], float] = {}  # seconds per frame of the first finished job per (method, budget)
    while queue or in_flight:
        if interrupts.seen:
            raise KeyboardInterrupt
        broken = _submit(runner, queue, in_flight, alone, watch)
        finished_now = [] if broken else wait(list(in_flight), timeout=0.25, return_when=FIRST_COMPLETED)[0]
        overdue = watch.overdue(in_flight, finished_now, timed)
        if overdue:
            _stop_overdue(runner, overdue, in_flight, queue, failures, job_timeout_s)
        runner.poll()
        lost: list[BenchJob] = []
        for future in finished_now:
            job = in_flight.pop(future)
            try:
                output = future.result()
            except BrokenExecutor:  # a worker process died: this job and every other in its pool are lost
                lost.append(job)
                continue
            except Exception as exc:
                if interrupts.seen:
                    raise KeyboardInterrupt from exc
                failures.append((job, exc))
                logger.error(f"job {job.key} failed: {type(exc).__name__}: {exc}")
                continue
            refused = _not_its_output(job, output)
            if refused is not None:
                failures.append((job, refused))
                logger.error(f"job {job.key} failed: {refused}")
                continue
            _write(plan, output)
            walls = output.timing["wall_time_s"]
            per_frame = sum(walls) / max(len(walls), 1)
            if runner.frame_progress is not None:
                runner.frame_progress(job.key, len(walls), len(walls))
            logger.info(f"done {job.key}: {per_frame:.2f} s/frame")
            if (job.method, job.evaluations_per_frame) not in timed:
                timed[job.method, job.evaluations_per_frame] = per_frame
                _log_time_left(plan, runner, queue + list(in_flight.values()), timed)
        if lost or broken:
            if interrupts.seen:
                raise KeyboardInterrupt
            _retry_lost(runner, lost + [in_flight.pop(f) for f in list(in_flight)], queue, losses, alone, failures)
    return failures


class JobTimeout(TimeoutError):
    """A job ran longer than ``--job-timeout``."""


#: a job still running after this many seconds (or 5 times its method's first job, if longer) is named
STALL_WARNING_S = 300.0


class _JobWatch:
    """When each job in flight started; which ran past ``timeout_s`` (to stop) or past the stall warning."""

    def __init__(self, plan: BenchPlan, timeout_s: float | None) -> None:
        self.plan, self.timeout_s = plan, timeout_s
        self._started: dict[Future, float] = {}
        self._warned: set[Future] = set()

    def started(self, future: Future) -> None:
        self._started[future] = time.monotonic()

    def overdue(self, in_flight: dict[Future, BenchJob], finished_now: Any,
                timed: dict[tuple[str, int], float]) -> list[Future]:
        """The futures in flight past the timeout (to stop); a warning for each past the stall line."""
        now, late = time.monotonic(), []
        for future, job in in_flight.items():
            if future in finished_now or future not in self._started:
                continue
            ran = now - self._started[future]
            if self.timeout_s is not None and ran > self.timeout_s:
                late.append(future)
                continue
            per_frame = timed.get((job.method, job.evaluations_per_frame))
            line = max(STALL_WARNING_S, 5 * per_frame * self.plan.frames[job.sequence] if per_frame else 0.0)
            if ran > line and future not in self._warned:
                self._warned.add(future)
                logger.warning(f"job {job.key} has run for {_duration(ran)} without finishing; a method that never "
                               "returns holds the bench: Ctrl-C keeps the finished jobs, --job-timeout stops such "
                               "a job")
        return late


def _stop_overdue(runner: Runner, overdue: list[Future], in_flight: dict[Future, BenchJob], queue: list[BenchJob],
                  failures: list[tuple[BenchJob, BaseException]], seconds: float) -> None:
    """Fail the overdue jobs (:class:`JobTimeout`); a local pool is stopped and made anew, its other jobs queued
    again first; a Dask future is cancelled."""
    for future in overdue:
        job = in_flight.pop(future)
        error = JobTimeout(f"it ran longer than --job-timeout ({seconds:g} s)")
        failures.append((job, error))
        logger.error(f"job {job.key} failed: {error}")
        future.cancel()
    if runner.fresh is not None:  # a local pool: its stuck process is stopped with the pool
        queue[:0] = list(in_flight.values())
        in_flight.clear()
        runner.kill()


@contextmanager
def _alarm(seconds: float | None, job: BenchJob) -> Iterator[None]:
    """In the main thread, ``SIGALRM`` after ``seconds`` raises :class:`JobTimeout` in the job running in this
    process; nothing where ``seconds`` is ``None`` or this is not the main thread."""
    if seconds is None or threading.current_thread() is not threading.main_thread():
        yield
        return

    def expire(number, frame):
        raise JobTimeout(f"job {job.key} ran longer than --job-timeout ({seconds:g} s)")

    before = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, before)


#: where :func:`write_failures` puts the tracebacks of the jobs that failed
FAILURES_FILE = "failures.log"


def write_failures(out: Path, failures: list[tuple[BenchJob, BaseException]]) -> Path:
    """Write each failed job's key and whole traceback (a worker process's included) to ``out/failures.log``
    (replaced at each run that has failures); returns its path."""
    blocks = []
    for job, exc in failures:
        trace = "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))
        blocks.append(f"job {job.key} ({job.method}, {job.sequence}, seed {job.seed}):\n{trace}")
    return write_atomic(Path(out) / FAILURES_FILE, "\n".join(blocks))


class FolderBusyError(RuntimeError):
    """Another bench holds the lock on ``--out``."""


#: the lock file a running bench holds in its ``--out`` folder (:func:`folder_lock`)
LOCK_FILE = ".bench.lock"
#: names the job running in the bench's own process (``--jobs 1``) while it runs; left behind if the process dies
RUNNING_FILE = ".bench-running"


@contextmanager
def folder_lock(out: Path) -> Iterator[None]:
    """Hold ``out/.bench.lock`` (an exclusive ``flock``, released when the process ends, however it ends) while
    the block runs, so that two benches never write one folder at once; the file names the holder (process,
    host, start time) for the message the other one gets. Once it is held, the temporary ``.part`` files a
    killed bench left in ``out/jobs/`` are removed (no writer can be using them).

    Raises:
        FolderBusyError: another process holds it (the message names that process).
    """
    import fcntl

    path = Path(out) / LOCK_FILE
    descriptor = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
    try:
        try:
            fcntl.flock(descriptor, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(descriptor, 512, 0).decode(errors="replace").strip() or "a process"
            raise FolderBusyError(f"{out} is in use by another hand-fit bench ({holder}); wait for it to end, or "
                                  "give this one another --out") from None
        os.ftruncate(descriptor, 0)
        os.pwrite(descriptor, f"pid {os.getpid()} on {platform.node()}, since "
                              f"{time.strftime('%Y-%m-%d %H:%M:%S')}\n".encode(), 0)
        running = Path(out) / RUNNING_FILE
        if running.exists():  # a bench in this folder ended while a job ran in its own process
            logger.warning(f"the last bench on {out} ended while it ran {running.read_text().strip()} in its own "
                           "process (killed, or the method ended the process); if it happens again, that method "
                           "kills its process: run it with --jobs 2 to have it named as a failure")
            running.unlink()
        left = sorted((Path(out) / "jobs").glob(".*.part*"))
        for part in left:
            part.unlink(missing_ok=True)
        if left:
            logger.info(f"removed {len(left)} temporary files a stopped bench left in {Path(out) / 'jobs'}")
        yield
    finally:
        os.close(descriptor)


def _not_its_output(job: BenchJob, output: Any) -> ValueError | None:
    """Why ``output`` (what a worker sent back) is not ``job``'s result, or ``None`` where it is: a
    :class:`JobOutput` of this very job, its ``.npz`` as bytes, its timing with one wall time per frame."""
    if not isinstance(output, JobOutput):
        return ValueError(f"its worker returned a {type(output).__name__}, not the job's result")
    if not isinstance(output.job, BenchJob) or output.job.key != job.key:
        return ValueError(f"its worker returned the result of another job "
                          f"({getattr(output.job, 'key', type(output.job).__name__)})")
    timing = output.timing if isinstance(output.timing, dict) else {}
    walls = timing.get("wall_time_s")
    if not isinstance(output.result_npz, bytes) or not isinstance(walls, list) or \
            not all(isinstance(v, float) for v in walls):
        return ValueError("its worker returned a result whose files are not bytes and a list of wall times")
    return None


def _submit(runner: Runner, queue: list[BenchJob], in_flight: dict[Future, BenchJob], alone: set[str],
            watch: _JobWatch | None = None) -> bool:
    """Submit queued jobs up to the runner's capacity (a job in ``alone`` only into an empty pool, and nothing
    beside it); True where the pool turned out broken (the job stays queued)."""
    inline = getattr(runner.executor, "runs_inline", False)
    while queue and len(in_flight) < runner.capacity:
        if any(job.key in alone for job in in_flight.values()) or (queue[0].key in alone and in_flight):
            return False
        job = queue.pop(0)
        logger.info(f"start {job.key}")  # a job that kills the process it runs in is named before it does
        running = watch.plan.out / RUNNING_FILE if inline and watch is not None else None
        if running is not None:  # if the job ends this process, the next bench here names it
            running.write_text(f"job {job.key}\n")
        try:
            with _alarm(watch.timeout_s if inline and watch is not None else None, job):
                future = runner.executor.submit(run_job, dataclasses.replace(job, env=threads_per_job(job.env, runner)),
                                                runner.progress)
        except BrokenExecutor:  # its worker died just now, before the futures said so
            queue.insert(0, job)
            return True
        finally:
            if running is not None:
                running.unlink(missing_ok=True)
        in_flight[future] = job
        if watch is not None:
            watch.started(future)
    return False


def _write(plan: BenchPlan, output: JobOutput) -> None:
    try:
        write_output(plan.out, output)
    except OSError as exc:
        raise ResultWriteError(plan.out, exc) from exc


def _log_time_left(plan: BenchPlan, runner: Runner, left: list[BenchJob], timed: dict[tuple[str, int], float]) -> None:
    """Log the time left, from each (method, budget)'s first finished job; one not yet timed counts at the
    slowest seen so far (an estimate that grows rather than one that is 6 times short, as nevergrad's jobs
    made the first-job estimate). Logged again when another (method, budget) is first timed."""
    if not left:
        return
    slowest = max(timed.values())
    seconds = sum(plan.frames[j.sequence] * timed.get((j.method, j.evaluations_per_frame), slowest)
                  for j in left) / runner.capacity
    untimed = sorted({f"{j.method}@{j.evaluations_per_frame}" for j in left
                      if (j.method, j.evaluations_per_frame) not in timed})
    guess = f"; not yet timed, counted at the slowest: {', '.join(untimed)}" if untimed else ""
    logger.info(f"about {_duration(seconds)} left for {len(left)} jobs, {runner.capacity} at a time (from the first "
                f"job of each method and budget{guess})")


def _retry_lost(runner: Runner, lost: list[BenchJob], queue: list[BenchJob], losses: dict[str, int],
                alone: set[str], failures: list[tuple[BenchJob, BaseException]]) -> None:
    """After a worker process died, the jobs of its pool (``lost``) run again, first, on a fresh pool
    (:meth:`Runner.renew`). A job lost a second time runs again alone; one lost while it ran alone is the
    one that kills its worker, a failure (the others are not blamed)."""
    for job in lost:
        losses[job.key] = losses.get(job.key, 0) + 1
    if not lost:
        logger.warning("a worker process died before its job started; starting a fresh pool")
    elif len(lost) == 1 and lost[0].key in alone:
        failures.append((lost[0], BrokenExecutor("its worker process died while it ran alone")))
        logger.error(f"job {lost[0].key} failed: its worker process died while it ran alone (and twice before)")
    else:
        alone.update(job.key for job in lost if losses[job.key] >= 2)
        queue[:0] = lost
        again = [job for job in lost if job.key in alone]
        one_at_a_time = f", {len(again)} of them one at a time (lost before)" if again else ""
        logger.warning(f"a worker process died; running its {len(lost)} lost jobs again on a fresh pool{one_at_a_time}")
    runner.renew()


def _duration(seconds: float) -> str:
    """``42 s``, ``12 min``, ``3.4 h``."""
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"


# ----------------------------------------------------------------------------- summarising
def summarise(plan: BenchPlan, outcome: BenchOutcome | None = None) -> tuple[list[dict[str, Any]], list[Path]]:
    """Read every finished job of ``plan`` and write the summaries (and plots, where the plan says);
    returns the summary rows and the files written. ``outcome``: the last :func:`run`, for the header.

    Raises:
        ResultWriteError: a summary or plot could not be written.
    """
    results = [(job, load_result(plan.out, job)) for job in plan.all_jobs()]
    model = HandModel(plan.env.model_path, plan.env.shape)
    rows = report.summary_rows(results, plan.methods, ground_truth=plan.truths, model=model, reference=plan.reference,
                               metric=plan.metric)
    entries = _anytime_entries(plan, results)
    try:
        written = report.write_summary(plan.out, rows, _header(plan, outcome))
        written += anytime.write_anytime(plan.out, entries, plan.plots)
        if plan.plots:
            from hand_fit_env.benchmarks.plots import write_plots

            written += write_plots(plan.out, results, rows, plan.methods)
    except OSError as exc:
        raise ResultWriteError(plan.out, exc) from exc
    return rows, written


def _anytime_entries(plan: BenchPlan, results: list[tuple[BenchJob, Any]]) -> list[dict[str, Any]]:
    """:func:`~hand_fit_env.benchmarks.anytime.summarise_anytime` of the jobs with anytime data, the truth's E
    scored once per (sequence label, seed) where the sequence has ground truth, from one environment per
    sequence label."""
    with_data = [(job, r) for job, r in results if getattr(r, "anytime", None) is not None]
    seeds: dict[str, list[int]] = {}
    first: dict[str, BenchJob] = {}
    for job, _ in with_data:
        first.setdefault(job.label, job)
        if job.seed not in seeds.setdefault(job.label, []):
            seeds[job.label].append(job.seed)
    references: dict[tuple[str, int], Any] = {}
    for label, job in first.items():
        known = plan.truths.get(job.sequence) is not None
        values = (anytime.references_by_seed(job.env, job.frames, seeds[label]) if known
                  else dict.fromkeys(seeds[label]))
        references.update({(label, seed): value for seed, value in values.items()})
    return anytime.summarise_anytime(with_data, references)


def _header(plan: BenchPlan, outcome: BenchOutcome | None) -> dict[str, Any]:
    env = plan.env
    camera = env.camera
    return {
        "methods": plan.methods,
        "sequences": plan.sequences,
        "seeds": plan.seeds,
        "evaluations_per_frame": plan.budgets,
        "frames": plan.jobs[0].frames,
        "image": f"{camera.width}x{camera.height}" if camera is not None else "the sequences' own",
        "backend": env.backend,
        "reference": plan.reference,
        "metric": plan.metric,
        "calibrated": plan.calibrate,
        "tessellation": ("x".join(map(str, env.tessellation)) if env.tessellation
                         else "default" if env.backend == "egl" else "none (exact primitives)"),
        "threads_per_job": env.threads,
        "environment": env.replace(sequence="").identity(),
        "timing": {"executor": outcome.where if outcome else "nothing (all jobs finished before)",
                   "machine": platform.machine(), "cpus": os.cpu_count(),
                   "jobs_run_now": outcome.ran if outcome else 0,
                   "seconds_now": round(outcome.seconds, 1) if outcome else 0.0},
    }
