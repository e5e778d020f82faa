"""Search methods side by side on one objective and budget: ``hand-fit bench``.

Every (sequence, method, evaluations-per-frame, seed) is an independent,
deterministic job (:mod:`hand_fit_env.benchmarks.jobs`). Finished jobs are files in
``--out/jobs/``; rerunning the same command skips them, so an interrupted bench
resumes where it stopped. When all jobs are done the command writes
``summary.csv``, ``summary.json``, ``summary.md`` (Table 1 statistics per method,
:mod:`~hand_fit_env.benchmarks.report`) and PNG plots
(:mod:`~hand_fit_env.benchmarks.plots`).
"""

from __future__ import annotations

import argparse
import os
import platform
import signal
import sys
import threading
import time
from concurrent.futures import FIRST_COMPLETED, Future, wait
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from hand_fit_env.benchmarks import (
    check_threads_option,
    method_params,
    parse_int_list,
    parse_method_param,
    parse_tessellation,
    positive_int,
)
from hand_fit_env.benchmarks.executors import ExecutorError, open_runner
from hand_fit_env.benchmarks.jobs import BenchJob, StaleResultError, finished, load_result, run_job, write_output
from hand_fit_env.render import BACKENDS
from hand_fit_env.sequences.suite import SUITE


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--list", nargs="?", const="all", choices=("all", "ng"), default=None,
                        help="list the registered optimizers (with plugins) and exit; '--list ng' lists every "
                             "nevergrad optimizer usable as ng:NAME")
    parser.add_argument("--methods", default="pf,pso,psopf", help="comma-separated optimizer names (see --list)")
    parser.add_argument("--method-param", type=parse_method_param, action="append", default=None,
                        metavar="NAME=VALUE",
                        help="keyword argument for every method, e.g. particles=30 (JSON values); repeatable "
                             "(default: none, the methods' defaults)")
    parser.add_argument("--sequence", default="paper-synthetic",
                        help="comma-separated sequence names or recordings; 'suite' stands for the benchmark suite "
                             f"({', '.join(SUITE)})")
    parser.add_argument("--seeds", type=positive_int, default=3, help="number of seeds per method (0 .. N-1)")
    parser.add_argument("--evaluations-per-frame", type=parse_int_list, default=[1800],
                        help="budget per frame; a comma-separated list runs a budget sweep (default: 1800)")
    parser.add_argument("--frames", type=positive_int, default=None,
                        help="track only the first N frames (default: every frame of each sequence)")
    parser.add_argument("--scale", type=float, default=0.5, help="image scale of the 640x480 Kinect camera")
    parser.add_argument("--tessellation", type=parse_tessellation, default=(12, 6),
                        help="egl only: primitive meshes SLICESxSTACKS, or 'default' for MuJoCo's 28x16 "
                             "(default: 12x6)")
    parser.add_argument("--backend", default="egl", choices=BACKENDS,
                        help="renderer: egl (MuJoCo's OpenGL renderer, the reference), warp, or raycast (analytic "
                             "ray casting, the [raycast] extra; much the fastest on a CPU)")
    parser.add_argument("--threads", type=positive_int, default=None,
                        help="raycast only: threads per job (default: the machine's cores divided by --jobs, at "
                             "least 1)")
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--jobs", type=positive_int, default=1,
                       help="jobs run at once in local processes, each with its own renderer")
    where.add_argument("--dask-local", type=positive_int, default=None, metavar="N",
                       help="start a Dask LocalCluster of N workers (needs hand-fit-env[dask])")
    where.add_argument("--scheduler", default=None, metavar="ADDRESS",
                       help="run on a Dask cluster, e.g. tcp://host:8786 (needs hand-fit-env[dask])")
    parser.add_argument("--reference", default=None,
                        help="method every other is compared with, seed by seed, in the summary (default: psopf "
                             "when it is among --methods, else no comparison)")
    parser.add_argument("--out", default="results", help="folder for per-job files, summaries and plots")
    parser.add_argument("--no-plots", action="store_true", help="skip the PNG plots (no matplotlib needed)")
    parser.add_argument("--quiet", action="store_true", help="print nothing but errors")
    parser.epilog = ("The defaults run 9 jobs (pf, pso, psopf x 3 seeds) of 150 frames at 1800 evaluations per "
                     "frame, 2.4 million evaluations: about an hour with egl on 2 cores (58 minutes measured), "
                     "under a minute with --backend raycast (50 s). The plan is printed before work starts, and "
                     "an estimate of the time left after the first job.")


def describe_optimizers(which: str = "all") -> str:
    """One line per optimizer: name, one-line description, where it comes from; then one per family
    (``ng:<name>``). ``which="ng"``: every nevergrad name, one per line."""
    import optimizers

    if which == "ng":
        from optimizers.nevergrad_family import nevergrad_names

        return "\n".join(f"ng:{name}" for name in nevergrad_names())
    lines = []
    for name in optimizers.available():
        try:
            text = optimizers.describe(name)
            optimizers.make(name)
        except ImportError as exc:  # a missing extra
            text += f" [unavailable: {exc}]"
        except Exception as exc:  # a broken plugin is worth showing, not hiding
            text = f"cannot be made: {type(exc).__name__}: {exc}"
        lines.append(f"{name:14s} {text}  [{optimizers.origin(name)}]")
    for prefix, description in optimizers.families().items():
        lines.append(f"{prefix + ':<name>':14s} {description}  [family; list: hand-fit bench --list {prefix}]")
    return "\n".join(lines)


def _validate(parser: argparse.ArgumentParser, args: argparse.Namespace) -> tuple[list[BenchJob], dict[str, int]]:
    """Every check that can fail before work starts; returns the jobs and the frames each sequence's jobs track."""
    import numpy as np

    import optimizers
    from hand_fit_env.model import HandModel
    from hand_fit_env.sequences import make_sequence

    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    unknown = [m for m in methods if not optimizers.is_known(m)]
    if not methods or unknown:
        names = optimizers.available() + [f"{prefix}:<name>" for prefix in optimizers.families()]
        parser.error(f"--methods: unknown {unknown or 'empty list'}; available: {', '.join(names)}")
    if len(set(methods)) != len(methods):
        parser.error(f"--methods lists a method twice: {methods}")
    if args.reference is not None and args.reference not in methods:
        parser.error(f"--reference {args.reference}: not among --methods {','.join(methods)}")
    if args.seeds < 1:
        parser.error(f"--seeds must be >= 1, got {args.seeds}")
    budgets = args.evaluations_per_frame
    if any(b < 1 for b in budgets) or len(set(budgets)) != len(budgets):
        parser.error(f"--evaluations-per-frame must be distinct integers >= 1, got {budgets}")
    if args.jobs < 1 or (args.dask_local is not None and args.dask_local < 1):
        parser.error("--jobs and --dask-local must be >= 1")
    if args.frames is not None and args.frames < 1:
        parser.error(f"--frames must be >= 1, got {args.frames}")
    check_threads_option(parser, args.threads, args.backend)
    tessellation = args.tessellation if args.backend == "egl" else None  # warp and raycast: exact primitives
    threads = args.threads
    if args.backend == "raycast" and threads is None:
        threads = max(1, (os.cpu_count() or 1) // (args.dask_local or args.jobs))

    model = HandModel()
    sequences = [s.strip() for s in args.sequence.split(",") if s.strip()]
    sequences = list(dict.fromkeys(name for s in sequences for name in (SUITE if s == "suite" else (s,))))
    if not sequences:
        parser.error("--sequence: empty")
    frames: dict[str, int] = {}
    for name in sequences:
        try:
            length = len(make_sequence(name, model))
        except (ValueError, OSError) as exc:
            parser.error(f"--sequence {name}: {exc}")
        if length == 0:
            parser.error(f"--sequence {name}: the sequence has no frames")
        if args.frames is not None and args.frames > length:
            parser.error(f"--frames {args.frames}: sequence {name} has only {length} frames")
        frames[name] = args.frames or length

    # each method must be able to run at each budget: make it and ask once
    try:
        params = method_params(args.method_param)
    except ValueError as exc:
        parser.error(str(exc))
    rng = np.random.default_rng(0)
    for method in methods:
        try:
            optimizers.make(method, **params)
        except ImportError as exc:
            parser.error(f"method {method}: {exc}")
        except (ValueError, TypeError) as exc:
            parser.error(f"method {method}{' with --method-param ' + str(params) if params else ''}: {exc}")
        for budget in budgets:
            try:
                optimizer = optimizers.make(method, **params)
                optimizer.start(optimizers.SearchSpace.of(model), model.rest_pose, budget, rng)
                optimizer.begin_frame()
                asked = np.asarray(optimizer.ask())
            except (ValueError, TypeError) as exc:
                parser.error(f"method {method} cannot run at {budget} evaluations per frame: {exc}")
            if asked.ndim != 2 or asked.shape[0] > budget:
                parser.error(f"method {method} asks for {asked.shape[0]} hypotheses at once, more than the budget "
                             f"of {budget} evaluations per frame")

    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".write-test"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        parser.error(f"--out {args.out}: not a writable folder ({exc.strerror or exc})")
    if not args.no_plots:
        from hand_fit_env.benchmarks.plots import check_available

        try:
            check_available()
        except ImportError as exc:
            parser.error(str(exc))

    jobs = [BenchJob(m, s, seed, b, args.frames, args.scale, tessellation, args.backend, threads, params)
            for s in sequences for b in budgets for seed in range(args.seeds) for m in methods]
    return jobs, frames


class _Progress:
    """tqdm bars over jobs and frames where stderr is a terminal; otherwise a line per finished job
    (no escape codes in logs); nothing when quiet."""

    def __init__(self, total_jobs: int, done_jobs: int, frames_to_run: int, quiet: bool) -> None:
        self.quiet = quiet
        self._frames_seen: dict[str, int] = {}
        self._bars = None
        if quiet or not sys.stderr.isatty():
            return
        try:
            from tqdm import tqdm
        except ImportError:
            return
        self._bars = (tqdm(total=total_jobs, initial=done_jobs, desc="jobs", unit="job", position=0),
                      tqdm(total=frames_to_run, desc="frames", unit="frame", position=1, smoothing=0.1))

    def frame(self, key: str, done: int, frames: int) -> None:
        step = done - self._frames_seen.get(key, 0)
        self._frames_seen[key] = done
        if self._bars is not None and step > 0:
            self._bars[1].update(step)

    def job_done(self, job: BenchJob, frames: int, seconds_per_frame: float) -> None:
        self.frame(job.key, frames, frames)
        if self._bars is not None:
            self._bars[0].update(1)
        elif not self.quiet:
            print(f"done {job.key}: {seconds_per_frame:.2f} s/frame", file=sys.stderr, flush=True)

    def message(self, text: str) -> None:
        if self.quiet:
            return
        if self._bars is not None:
            self._bars[0].write(text, file=sys.stderr)
        else:
            print(text, file=sys.stderr, flush=True)

    def close(self) -> None:
        if self._bars is not None:
            for bar in self._bars:
                bar.close()


class _Interrupts:
    """Remembers a Ctrl-C (SIGINT) even where library code turns the KeyboardInterrupt into another
    error (ctypes does), so a job that failed that way counts as interrupted, not as failed."""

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

        previous = signal.signal(signal.SIGINT, handler)
        try:
            yield self
        finally:
            signal.signal(signal.SIGINT, previous)


def run(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    if args.list:
        try:
            print(describe_optimizers(args.list))
        except ImportError as exc:
            parser.error(str(exc))
        return 0
    jobs, frames = _validate(parser, args)
    out = Path(args.out)
    try:
        done = [job for job in jobs if finished(out, job)]
    except StaleResultError as exc:
        parser.error(str(exc))
    pending = [job for job in jobs if job not in done]
    say = (lambda text: None) if args.quiet else (lambda text: print(text, file=sys.stderr, flush=True))
    frames_to_run = sum(frames[job.sequence] for job in pending)
    evaluations = sum(frames[job.sequence] * job.evaluations_per_frame for job in pending)
    say(f"{len(jobs)} jobs: {len(done)} already finished in {out}, {len(pending)} to run "
        f"({frames_to_run:,} frames, {evaluations:,} evaluations)")

    started = time.perf_counter()
    progress = _Progress(len(jobs), len(done), frames_to_run, args.quiet)
    failures: list[tuple[BenchJob, BaseException]] = []
    where = "nothing (all jobs finished before)"
    interrupts = _Interrupts()
    try:
        with interrupts.watching(), open_runner(args.jobs, args.scheduler, args.dask_local,
                                                frame_progress=progress.frame) as runner:
            where = runner.description
            progress.message(f"running on {where}")
            failures = _run_pending(runner, pending, out, progress, interrupts, frames)
    except ExecutorError as exc:
        progress.close()
        parser.error(str(exc))
    except KeyboardInterrupt:
        progress.close()
        finished_now = sum(finished(out, job) for job in jobs)
        print(f"\ninterrupted: {finished_now} of {len(jobs)} jobs are saved in {out}/jobs; "
              "rerun the same command to finish the rest", file=sys.stderr)
        return 130
    progress.close()
    for job, exc in failures:
        print(f"error: job {job.key} failed: {type(exc).__name__}: {exc}", file=sys.stderr)
    if failures:
        print(f"{len(failures)} of {len(jobs)} jobs failed; no summary written. Fix the cause and rerun: finished "
              "jobs are kept.", file=sys.stderr)
        return 1
    return _report(args, jobs, out, where, time.perf_counter() - started, len(pending))


def _run_pending(runner, pending: list[BenchJob], out: Path, progress: _Progress, interrupts: _Interrupts,
                 frames: dict[str, int]):
    """Keep ``runner.capacity`` jobs in flight; write each as it finishes; returns the failures.
    After the first job, prints an estimate of the time left (its seconds per frame times the
    frames left, over the jobs run at once)."""
    queue = list(pending)
    in_flight: dict[Future, BenchJob] = {}
    failures = []
    estimated = False
    while queue or in_flight:
        if interrupts.seen:
            raise KeyboardInterrupt
        while queue and len(in_flight) < runner.capacity:
            job = queue.pop(0)
            in_flight[runner.executor.submit(run_job, job, runner.progress)] = job
        finished_now, _ = wait(list(in_flight), timeout=0.25, return_when=FIRST_COMPLETED)
        _drain(runner.progress, progress)
        for future in finished_now:
            job = in_flight.pop(future)
            try:
                output = future.result()
            except Exception as exc:
                if interrupts.seen:
                    raise KeyboardInterrupt from exc
                failures.append((job, exc))
                progress.message(f"job {job.key} failed: {type(exc).__name__}: {exc}")
                continue
            write_output(out, output)
            walls = output.timing["wall_time_s"]
            progress.job_done(job, len(walls), sum(walls) / max(len(walls), 1))
            left = queue + list(in_flight.values())
            if not estimated and left:
                estimated = True
                per_frame = sum(walls) / max(len(walls), 1)
                seconds = per_frame * sum(frames[j.sequence] for j in left) / runner.capacity
                progress.message(f"first job: {sum(walls):.0f} s ({per_frame:.2f} s/frame); about "
                                 f"{_duration(seconds)} left for {len(left)} jobs, {runner.capacity} at a time "
                                 "(jobs of other methods or budgets may run faster or slower)")
    return failures


def _duration(seconds: float) -> str:
    """``42 s``, ``12 min``, ``3.4 h``."""
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"


def _drain(source: Any, progress: _Progress) -> None:
    """Move frame reports from a worker queue to the progress bars."""
    if source is None or callable(source):
        return
    import queue as queue_module

    while True:
        try:
            key, done, frames = source.get_nowait()
        except queue_module.Empty:
            return
        progress.frame(key, done, frames)


def _report(args: argparse.Namespace, jobs: list[BenchJob], out: Path, where: str, seconds: float, ran: int) -> int:
    from hand_fit_env.benchmarks import report
    from hand_fit_env.model import HandModel
    from hand_fit_env.sequences import make_sequence

    methods = list(dict.fromkeys(job.method for job in jobs))
    sequences = list(dict.fromkeys(job.sequence for job in jobs))
    results = [(job, load_result(out, job)) for job in jobs]
    model = HandModel()  # the jobs' environments use the bundled hand (runs.make_env)
    truths = {name: make_sequence(name, model).ground_truth for name in sequences}  # per-group errors
    reference = args.reference or (report.DEFAULT_REFERENCE if report.DEFAULT_REFERENCE in methods else None)
    rows = report.summary_rows(results, methods, ground_truth=truths, model=model, reference=reference)
    header = {
        "methods": methods,
        "sequences": sequences,
        "seeds": args.seeds,
        "evaluations_per_frame": args.evaluations_per_frame,
        "frames": args.frames,
        "image": f"{int(round(640 * args.scale))}x{int(round(480 * args.scale))}",
        "backend": jobs[0].backend,
        "reference": reference,
        "tessellation": ("x".join(map(str, jobs[0].tessellation)) if jobs[0].tessellation
                         else "default" if jobs[0].backend == "egl" else "none (exact primitives)"),
        "threads_per_job": jobs[0].threads,
        "timing": {"executor": where, "machine": platform.machine(), "cpus": os.cpu_count(),
                   "jobs_run_now": ran, "seconds_now": round(seconds, 1)},
    }
    written = report.write_summary(out, rows, header)
    if not args.no_plots:
        from hand_fit_env.benchmarks.plots import write_plots

        written += write_plots(out, results, rows, methods)
    if not args.quiet:
        print(report.markdown(rows))
        print(f"wrote {', '.join(str(p) for p in written)}", file=sys.stderr)
    return 0


def main(argv: list[str] | None = None) -> int:
    """``python -m hand_fit_env.benchmarks.bench``: the same command as ``hand-fit bench``."""
    from hand_fit_env.cli import main as hand_fit

    return hand_fit(["bench", *(sys.argv[1:] if argv is None else argv)])


if __name__ == "__main__":
    sys.exit(main())
