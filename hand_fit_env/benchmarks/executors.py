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

import logging
import multiprocessing
import os
import queue as queue_module
import threading
import time
from collections.abc import Callable, Iterator
from concurrent.futures import Executor, Future, ProcessPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass
from functools import partial
from multiprocessing.managers import SyncManager
from typing import Any

from hand_fit_env.benchmarks.jobs import FrameProgress

logger = logging.getLogger(__name__)


class ExecutorError(RuntimeError):
    """An executor could not start (Dask missing, scheduler unreachable)."""


class InlineExecutor(Executor):
    """Runs each submitted call at once in the calling thread (exceptions land in the future)."""

    #: the call runs inside ``submit`` (a time limit there is a signal, not a watch from outside)
    runs_inline = True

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
        fresh: makes a new executor in place of a broken one (:meth:`renew`; local pools), or ``None``.
        health: called by :meth:`poll` to check the workers (Dask: says when none is connected), or ``None``.
    """

    executor: Executor
    capacity: int
    progress: FrameProgress | None
    description: str
    queue: Any = None
    frame_progress: FrameProgress | None = None
    fresh: Callable[[], Executor] | None = None
    health: Callable[[], None] | None = None

    def kill(self) -> None:
        """Stop a local pool's worker processes now (a job that never returns holds one) and make a fresh pool;
        ``ExecutorError`` where this runner has no pool of its own."""
        if self.fresh is None:
            raise ExecutorError(f"{self.description} cannot be stopped")
        for process in list(getattr(self.executor, "_processes", {}).values()):  # the pool's own processes
            process.terminate()
        self.renew()

    def renew(self) -> None:
        """Replace a broken executor (a local pool whose worker died) by a fresh one; ``ExecutorError``
        where this runner cannot (only local process pools break that way)."""
        if self.fresh is None:
            raise ExecutorError(f"{self.description} cannot be renewed")
        self.executor.shutdown(wait=False, cancel_futures=True)
        self.executor = self.fresh()

    def poll(self) -> None:
        """Hand the frame reports that worker processes queued to ``frame_progress``; check the workers
        (a Dask cluster without workers says so)."""
        if self.health is not None:
            self.health()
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
    with _manager(context) if frame_progress is not None else _nothing() as manager:
        reports = manager.Queue() if manager is not None else None
        progress = partial(_put, reports) if reports is not None else None

        def fresh() -> ProcessPoolExecutor:
            return ProcessPoolExecutor(max_workers=jobs, mp_context=context, initializer=exit_with_parent,
                                       initargs=(os.getpid(),))

        runner = Runner(fresh(), jobs, progress, f"{jobs} local processes", reports, frame_progress, fresh)
        try:
            yield runner
        except BaseException:
            # interrupted or failed: stop the running jobs now rather than wait for them
            # (their results would be lost anyway); finished jobs are already on disk
            for process in list(getattr(runner.executor, "_processes", {}).values()):
                process.terminate()
            raise
        finally:
            runner.executor.shutdown(wait=True, cancel_futures=True)


def exit_with_parent(parent: int, every_s: float = 0.5) -> None:
    """In a worker process: a daemon thread that ends the process (exit status 1) once its parent ``parent``
    (a pid) is gone, so a bench killed with SIGKILL leaves no pool worker or Manager behind."""

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(every_s)
        os._exit(1)

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()


@contextmanager
def _manager(context: Any) -> Iterator[SyncManager]:
    """A started ``SyncManager`` (for the progress queue) that exits with this process."""
    manager = SyncManager(ctx=context)
    manager.start(initializer=exit_with_parent, initargs=(os.getpid(),))
    try:
        yield manager
    finally:
        manager.shutdown()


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
            _check_address(scheduler)  # before a Client exists: a half-made one prints a traceback when collected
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
            yield Runner(client.get_executor(pure=False), threads, None, where,
                         health=_WorkerWatch(client, where, scheduler))
    finally:
        if cluster is not None:
            cluster.close()


def _check_address(scheduler: str) -> None:
    """``ExecutorError`` for a scheduler address whose protocol Dask does not know (``foo://bar``)."""
    from distributed.comm import registry
    from distributed.comm.addressing import parse_address

    try:
        scheme, _ = parse_address(scheduler)
    except (TypeError, ValueError) as exc:
        raise ExecutorError(f"cannot read the Dask scheduler address {scheduler!r}: {exc}") from None
    if scheme not in registry.backends:
        raise ExecutorError(f"the Dask scheduler address {scheduler!r} has the protocol {scheme!r}; Dask knows "
                            f"{', '.join(sorted(registry.backends))} (e.g. tcp://host:8786)")


class _WorkerWatch:
    """Called from :meth:`Runner.poll`: warns when the Dask cluster has no worker left (its jobs then wait
    for one; Dask reruns them on the next worker that connects), again every ``repeat_s``, and says when
    workers are back."""

    def __init__(self, client: Any, where: str, scheduler: str | None, every_s: float = 2.0,
                 repeat_s: float = 60.0, clock: Callable[[], float] = time.monotonic) -> None:
        self._client, self._where, self._scheduler = client, where, scheduler
        self._every_s, self._repeat_s, self._clock = every_s, repeat_s, clock
        self._checked = self._warned = -float("inf")
        self._missing = False

    def __call__(self) -> None:
        now = self._clock()
        if now - self._checked < self._every_s:
            return
        self._checked = now
        try:
            workers = len(self._client.nthreads())
        except Exception as exc:  # noqa: BLE001  (the scheduler itself out of reach: say so, the futures decide)
            if now - self._warned >= self._repeat_s:
                logger.warning(f"cannot ask the {self._where} for its workers ({type(exc).__name__}: {exc})")
                self._warned = now
            return
        if workers == 0 and now - self._warned >= self._repeat_s:
            start = f" (start one: dask worker {self._scheduler})" if self._scheduler else ""
            logger.warning(f"no Dask worker is connected to the {self._where}; the jobs wait for one{start}. "
                           "Ctrl-C stops the bench; finished jobs are kept")
            self._warned, self._missing = now, True
        elif workers and self._missing:
            logger.info(f"{workers} Dask worker(s) connected again; the jobs go on")
            self._missing, self._warned = False, -float("inf")
