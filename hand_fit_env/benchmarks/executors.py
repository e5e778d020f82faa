"""Where benchmark jobs run, behind the ``concurrent.futures.Executor`` interface.

- :class:`InlineExecutor`: this process, one job at a time (``--jobs 1``);
- ``ProcessPoolExecutor`` with the ``spawn`` start method (``--jobs N``): each
  worker process makes its own EGL context;
- Dask (``--dask-local N`` starts a ``distributed.LocalCluster``; ``--scheduler
  ADDRESS`` joins a running cluster): ``Client.get_executor()``. Dask is the optional
  extra ``hand-fit-env[dask]``.

Frame-level progress reaches the caller through a queue for local processes; Dask
jobs report when they finish.
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Iterator
from concurrent.futures import Executor, Future, ProcessPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any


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
        progress: what to pass to ``run_job(job, progress)`` for frame progress, or ``None``.
        description: for logs, e.g. ``"2 local processes"``.
    """

    executor: Executor
    capacity: int
    progress: Any
    description: str


@contextmanager
def open_runner(workers: int = 1, scheduler: str | None = None, dask_local: int | None = None,
                frame_progress: Any = None) -> Iterator[Runner]:
    """Open the executor the options ask for; closes it (and any cluster it started) on exit.

    Args:
        workers: local processes (1 = this process).
        scheduler: address of a running Dask scheduler, e.g. ``tcp://host:8786``.
        dask_local: start a Dask ``LocalCluster`` with this many single-threaded workers.
        frame_progress: callable ``(key, done, frames)`` for per-frame progress, or ``None``.

    Raises:
        ExecutorError: Dask is not installed or the scheduler cannot be reached.
    """
    if scheduler is not None or dask_local is not None:
        with _dask_runner(scheduler, dask_local) as runner:
            yield runner
        return
    if workers == 1:
        yield Runner(InlineExecutor(), 1, frame_progress, "this process")
        return
    context = multiprocessing.get_context("spawn")
    with context.Manager() if frame_progress is not None else _nothing() as manager:
        queue = manager.Queue() if manager is not None else None
        pool = ProcessPoolExecutor(max_workers=workers, mp_context=context)
        try:
            yield Runner(pool, workers, queue, f"{workers} local processes")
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
