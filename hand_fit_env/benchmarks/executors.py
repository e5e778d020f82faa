"""Where benchmark jobs run, behind the ``concurrent.futures.Executor`` interface.

- :class:`InlineExecutor`: this process, one job at a time (``--jobs 1``);
- ``ProcessPoolExecutor`` with the ``spawn`` start method (``--jobs N``): each
  worker process makes its own EGL context;
- Dask (``--dask-local N`` starts a ``distributed.LocalCluster``; ``--scheduler
  ADDRESS`` joins a running cluster): ``Client.get_executor()``. Dask is the optional
  extra ``hand-fit-env[dask]``.

Frame-level progress reaches the caller's callable: directly in this process, through a queue
that :meth:`Runner.poll` empties for local processes; Dask jobs report when they finish.
"""

from __future__ import annotations

import multiprocessing
import queue as queue_module
from collections.abc import Iterator
from concurrent.futures import Executor, Future, ProcessPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass
from functools import partial
from typing import Any

from hand_fit_env.benchmarks.jobs import FrameProgress


class ExecutorError(RuntimeError):
    """An executor could not start (Dask missing, scheduler unreachable)."""


class InlineExecutor(Executor):
    """Runs each submitted call at once in the calling thread (exceptions land in the future)."""

    def submit(self, fn, /, *args, **kwargs) -> Future:
        future: Future = Future()
        try:
            future.set_result(fn(*args, **kwargs))
        except KeyboardInterrupt:
            raise
        except BaseException as exc:
            future.set_exception(exc)
        return future


@dataclass
class Runner:
    """An open executor and how to use it.

    Attributes:
        executor: submit jobs here.
        capacity: jobs worth keeping in flight (workers, or Dask worker threads).
        progress: the picklable ``progress(key, frames_done, frames)`` to pass to
            :func:`~hand_fit_env.benchmarks.jobs.run_job`, or ``None``.
        description: for logs, e.g. ``"2 local processes"``.
        queue: where worker processes put their frame reports (``None``: reported directly).
        frame_progress: the caller's callable that :meth:`poll` hands the queued reports to.
    """

    executor: Executor
    capacity: int
    progress: FrameProgress | None
    description: str
    queue: Any = None
    frame_progress: FrameProgress | None = None

    def poll(self) -> None:
        """Hand the frame reports that worker processes queued to ``frame_progress``."""
        if self.queue is None or self.frame_progress is None:
            return
        while True:
            try:
                key, done, frames = self.queue.get_nowait()
            except queue_module.Empty:
                return
            self.frame_progress(key, done, frames)


def _put(queue: Any, key: str, done: int, frames: int) -> None:
    queue.put((key, done, frames))


@contextmanager
def open_runner(jobs: int = 1, scheduler: str | None = None, dask_local: int | None = None,
                frame_progress: FrameProgress | None = None) -> Iterator[Runner]:
    """Open the executor the options ask for; closes it (and any cluster it started) on exit.

    Args:
        jobs: jobs run at once in local processes (1 = in this process).
        scheduler: address of a running Dask scheduler, e.g. ``tcp://host:8786``.
        dask_local: start a Dask ``LocalCluster`` with this many single-threaded workers.
        frame_progress: ``frame_progress(key, frames_done, frames)`` per frame, or ``None``.

    Raises:
        ExecutorError: Dask is not installed or the scheduler cannot be reached.
    """
    if scheduler is not None or dask_local is not None:
        with _dask_runner(scheduler, dask_local) as runner:
            yield runner
        return
    if jobs == 1:
        yield Runner(InlineExecutor(), 1, frame_progress, "this process")
        return
    context = multiprocessing.get_context("spawn")
    with context.Manager() if frame_progress is not None else _nothing() as manager:
        reports = manager.Queue() if manager is not None else None
        progress = partial(_put, reports) if reports is not None else None
        pool = ProcessPoolExecutor(max_workers=jobs, mp_context=context)
        try:
            yield Runner(pool, jobs, progress, f"{jobs} local processes", reports, frame_progress)
        except BaseException:
            # interrupted or failed: stop the running jobs now rather than wait for them
            # (their results would be lost anyway); finished jobs are already on disk
            for process in list(getattr(pool, "_processes", {}).values()):
                process.terminate()
            raise
        finally:
            pool.shutdown(wait=True, cancel_futures=True)


@contextmanager
def _nothing() -> Iterator[None]:
    yield None


@contextmanager
def _dask_runner(scheduler: str | None, dask_local: int | None) -> Iterator[Runner]:
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise ExecutorError(
            "--scheduler and --dask-local need Dask: pip install 'hand-fit-env[dask]' (dask[distributed])"
        ) from None
    cluster = None
    try:
        if scheduler is not None:
            try:
                client = Client(scheduler, timeout=5, set_as_default=False)
            except (OSError, TimeoutError, ValueError) as exc:
                raise ExecutorError(f"cannot reach the Dask scheduler at {scheduler!r}: {exc}") from None
            where = f"Dask scheduler {scheduler}"
        else:
            cluster = LocalCluster(n_workers=dask_local, threads_per_worker=1, processes=True,
                                   dashboard_address=None)
            client = Client(cluster, set_as_default=False)
            where = f"Dask LocalCluster of {dask_local} workers"
        with client:
            threads = sum(client.nthreads().values())
            if threads < 1:
                raise ExecutorError(f"the {where} has no workers")
            yield Runner(client.get_executor(pure=False), threads, None, where)
    finally:
        if cluster is not None:
            cluster.close()
