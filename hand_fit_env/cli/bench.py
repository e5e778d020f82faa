"""``hand-fit bench``: parse the options, call :mod:`hand_fit_env.benchmarks.bench` (plan, run,
summarise), show progress, and turn errors into messages."""

from __future__ import annotations

import argparse
import logging
import sys

import optimizers
from hand_fit_env.benchmarks import bench as library
from hand_fit_env.benchmarks import report
from hand_fit_env.benchmarks.executors import ExecutorError, open_runner
from hand_fit_env.benchmarks.jobs import result_path
from hand_fit_env.cli.messages import through_tqdm
from hand_fit_env.cli.options import (
    add_env_options,
    add_method_param_option,
    env_settings,
    given,
    method_params,
    parse_int_list,
    parse_seeds,
    positive_float,
    positive_int,
)
from hand_fit_env.sequences.suite import SUITE
from hand_fit_env.tracking import STARTS
from optimizers.configuration import split_methods

logger = logging.getLogger(__name__)

EPILOG = ("The defaults run 9 jobs (pf, pso, psopf x 3 seeds) of 150 frames at 1800 evaluations per frame, 2.4 "
          "million evaluations: about an hour with egl on 2 cores (58 minutes measured), under a minute with "
          "--backend raycast (50 s). The plan is printed before work starts, and an estimate of the time left "
          "after the first job.")


#: the families whose members ``--list <prefix>`` lists
LISTED_FAMILIES = ("ng",)


def add_bench(command) -> None:
    parser = command("bench", run_bench, help="compare search methods over seeds and budgets; Table 1, summaries, "
                                             "plots",
                     description="Search methods side by side on one objective and budget: every (sequence, "
                                 "method, evaluations per frame, seed) is a deterministic job whose result file "
                                 "in --out/jobs is reused when the same command runs again; then Table 1 "
                                 "statistics, the leaderboard and plots.", epilog=EPILOG)
    add = parser.add_argument
    add("--list", nargs="?", const="all", choices=("all", *LISTED_FAMILIES), default=None,
        help="list the registered optimizers (with plugins) and exit; '--list ng' lists every nevergrad optimizer "
             "usable as ng:NAME")
    add("--methods", default="pf,pso,psopf",
        help="comma-separated optimizer names (see --list), each optionally with its own keyword arguments "
             "(JSON values): 'psopf-map,psopf-map(prior_weight=0),cma(popsize=20)' puts both psopf-map "
             "variants on one leaderboard")
    add_method_param_option(parser, "every method (a method's own arguments win)")
    add("--sequence", default="paper-synthetic",
        help="comma-separated sequence names or recordings; 'suite' stands for the benchmark suite "
             f"({', '.join(SUITE)}), 'shapes', 'scenes', 'events' and 'foreign' for theirs (docs/scenes.md)")
    add("--seeds", type=parse_seeds, default=3,
        help="seeds per method: a count N (seeds 0 .. N-1), or the seeds themselves, e.g. 100,101 or 100-104 "
             "(tuning seeds kept apart from the reported 0 .. N-1)")
    add("--evaluations-per-frame", type=parse_int_list, default=[1800],
        help="budget per frame; a comma-separated list runs a budget sweep (default: 1800)")
    add("--frames", type=positive_int, default=None,
        help="track only the first N frames (default: every frame of each sequence)")
    add("--job-timeout", type=positive_float, default=None, metavar="SECONDS",
        help="a job running longer fails (its local pool is stopped and its other jobs run again; on Dask the "
             "task is cancelled but its worker stays busy); without it a job still running after 5 min (or 5 "
             "times its method's first job) is named in a warning (default: no limit)")
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--jobs", type=positive_int, default=1,
                       help="jobs run at once in local processes, each with its own renderer")
    where.add_argument("--dask-local", type=positive_int, default=None, metavar="N",
                       help="start a Dask LocalCluster of N workers (needs hand-fit-env[dask])")
    where.add_argument("--scheduler", default=None, metavar="ADDRESS",
                       help="run on a Dask cluster, e.g. tcp://host:8786 (needs hand-fit-env[dask])")
    add("--reference", default=None,
        help="method every other is compared with, seed by seed, in the summary (default: psopf when it is among "
             "--methods, else no comparison)")
    add("--start", default="auto", choices=STARTS,
        help="every job's first-frame start: auto (the ground truth where known, else a coarse search from the "
             "depth centroid) or keypoints (the pose fitted to frame 0's annotated keypoints: rows '<sequence> "
             "[keypoints start]')")
    add("--calibrate", action="store_true",
        help="also run every job at the hand shape calibrated on its sequence (hand-fit calibrate's defaults but on "
             "this bench's backend, seed 0; kept in --out/calibration/): rows '<sequence> [calibrated]' beside the "
             "default shape's")
    add("--rank-by", default=report.DEFAULT_METRIC, choices=tuple(report.METRICS),
        help="the one metric the comparison with --reference and the leaderboard use (a sequence without it is "
             "not ranked): joint angles (deg), keypoints or fingertips (mm), or E")
    add("--out", default="results", help="folder for per-job files, summaries and plots")
    add("--no-plots", action="store_true", help="skip the PNG plots (no matplotlib needed)")
    add("--quiet", action="store_true", help="print nothing but warnings and errors")
    add_env_options(parser, threads_help="threads per job (default: the machine's cores divided by the jobs run "
                                         "at once, at least 1)")


def describe_optimizers(which: str = "all") -> str:
    """One line per optimizer: name, one-line description, where it comes from; then one per family
    (``ng:<name>``). ``which="ng"``: every nevergrad name, one per line."""
    if which == "ng":
        from optimizers.nevergrad_family import nevergrad_names

        return "\n".join(f"ng:{name}" for name in nevergrad_names())
    lines = []
    for name in optimizers.available():
        text = ""
        try:
            text = optimizers.describe(name)
            optimizers.make(name)
        except optimizers.PluginLoadError as exc:  # a plugin whose module cannot be imported: listed with it
            text = f"cannot be loaded: {exc}"
        except ImportError as exc:  # a missing extra
            text += f" [unavailable: {exc}]"
        except Exception as exc:  # a broken plugin is worth showing, not hiding
            text = f"cannot be made: {type(exc).__name__}: {exc}"
        lines.append(f"{name:14s} {text}  [{optimizers.origin(name)}]")
    for prefix, description in optimizers.families().items():
        members = f"; list: hand-fit bench --list {prefix}" if prefix in LISTED_FAMILIES else ""
        lines.append(f"{prefix + ':<name>':14s} {description}  [family{members}]")
    return "\n".join(lines)


def _plan(parser: argparse.ArgumentParser, args: argparse.Namespace) -> library.BenchPlan:
    try:
        the_plan = library.plan(
            split_methods(args.methods), args.sequence.split(","), seeds=args.seeds,
            evaluations_per_frame=args.evaluations_per_frame, env=env_settings(args, "paper-synthetic"),
            frames=args.frames, params=method_params(args.method_param), out=args.out, reference=args.reference,
            plots=not args.no_plots, metric=args.rank_by, calibrate=args.calibrate,
            start=args.start)
    except (ValueError, ImportError) as exc:
        parser.error(str(exc))
    own = [name for name in the_plan.sequences if the_plan.job_env(name).camera is None]
    if given(args.scale) and own:  # recordings keep their own camera
        if len(own) == len(the_plan.sequences):
            parser.error(f"--scale {args.scale}: {', '.join(own)} keep their own camera; --scale applies to "
                         "synthetic sequences, leave it out")
        logger.warning(f"--scale {args.scale} applies to the synthetic sequences; {', '.join(own)} keep their own "
                       "camera")
    return the_plan


class _Bars:
    """tqdm bars over jobs and frames (where stderr is a terminal and tqdm is installed): the runner's
    frame progress. A job counts once its last frame is reported."""

    def __init__(self, total_jobs: int, done_jobs: int, frames_to_run: int) -> None:
        from tqdm import tqdm

        self._frames_seen: dict[str, int] = {}
        self.jobs = tqdm(total=total_jobs, initial=done_jobs, desc="jobs", unit="job", position=0)
        self.frames = tqdm(total=frames_to_run, desc="frames", unit="frame", position=1, smoothing=0.1)

    def __call__(self, key: str, done: int, frames: int) -> None:
        step = done - self._frames_seen.get(key, 0)
        self._frames_seen[key] = done
        if step > 0:
            self.frames.update(step)
            if done == frames:
                self.jobs.update(1)

    def close(self) -> None:
        self.jobs.close()
        self.frames.close()


def _bars(args: argparse.Namespace, the_plan: library.BenchPlan, pending) -> _Bars | None:
    if args.quiet or not sys.stderr.isatty():
        return None
    try:
        total = len(the_plan.all_jobs())
        return _Bars(total, total - len(pending),
                     sum(the_plan.frames[job.sequence] for job in pending))
    except ImportError:
        return None


def run_bench(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    if args.list:
        try:
            print(describe_optimizers(args.list))
        except ImportError as exc:
            parser.error(str(exc))
        return 0
    the_plan = _plan(parser, args)
    try:
        with library.folder_lock(the_plan.out):
            return _run_locked(parser, args, the_plan)
    except library.FolderBusyError as exc:
        parser.error(str(exc))


def _run_locked(parser: argparse.ArgumentParser, args: argparse.Namespace, the_plan: library.BenchPlan) -> int:
    """The bench's run and summary, with its ``--out`` folder locked (no other bench writes there meanwhile)."""
    try:
        if the_plan.calibrate:  # first, so that the progress bars count the calibrated jobs too
            library.calibrate_sequences(the_plan)
        pending = the_plan.pending()
    except (ValueError, OSError) as exc:  # StaleResultError is a ValueError
        parser.error(str(exc))
    except KeyboardInterrupt:
        print("\ninterrupted while calibrating; the shapes calibrated so far are kept in "
              f"{the_plan.out}/calibration", file=sys.stderr)
        return 130
    bars = _bars(args, the_plan, pending)
    try:
        with through_tqdm(bars is not None), open_runner(args.jobs, args.scheduler, args.dask_local,
                                                         frame_progress=bars) as runner:
            outcome = library.run(the_plan, runner, pending, job_timeout_s=args.job_timeout)
    except ExecutorError as exc:
        parser.error(str(exc))
    except library.ResultWriteError as exc:  # a full disk while writing a job's files
        _cannot_write(parser, exc)
    except KeyboardInterrupt:
        jobs = the_plan.all_jobs()
        saved = sum(result_path(the_plan.out, job).exists() for job in jobs)
        total = len(jobs)
        print(f"\ninterrupted: {saved} of {total} jobs are saved in {the_plan.out}/jobs; rerun the same "
              "command to finish the rest", file=sys.stderr)
        return 130
    finally:
        if bars is not None:
            bars.close()
    for job, exc in outcome.failures:
        logger.error(f"job {job.key} failed: {type(exc).__name__}: {exc}")
    if outcome.failures:
        log = library.write_failures(the_plan.out, outcome.failures)
        logger.error(f"{len(outcome.failures)} of {len(the_plan.all_jobs())} jobs failed (tracebacks in {log}); no "
                     "summary written. Fix the cause and rerun: finished jobs are kept.")
        return 1
    try:
        rows, written = library.summarise(the_plan, outcome)
    except library.ResultWriteError as exc:
        _cannot_write(parser, exc)
    if not args.quiet:
        print(report.markdown(rows))
    logger.info(f"wrote {', '.join(str(p) for p in written)}")
    return 0


def _cannot_write(parser: argparse.ArgumentParser, exc: Exception) -> None:
    """Exit 1 with what could not be written and why; the jobs finished until then are on disk."""
    parser.exit(1, f"{parser.prog}: error: {exc}; the jobs finished until then are kept, rerun the same command "
                   "once the cause is fixed\n")
