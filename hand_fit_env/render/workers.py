"""A few long-lived threads that run the parts of one batch at once, for the ray caster.

:class:`PartWorkers` hands each of its threads one part per call through a ``queue.SimpleQueue`` (C code, one
lock handoff each way), which costs a fraction of ``concurrent.futures``' submit-and-wait per call: with
batches of 60 hypotheses, as the swarms ask, that per-call cost is a visible part of a frame. The work itself
must release the GIL (the numba kernels do), else the threads take turns.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable, Sequence

_STOP = None  # what a thread's queue receives to end it


class PartWorkers:
    """``count`` threads (named ``{name}-1`` ...) that each run one part per :meth:`run`; :meth:`close` ends them.

    Not thread-safe: one :meth:`run` at a time (the renderer that owns the workers is not shared either).
    Threads are daemons blocked on their queue while idle, so they cost no CPU and never keep the
    interpreter alive; a forked child has none of them (its owner makes new ones there).
    """

    def __init__(self, count: int, name: str) -> None:
        if count < 1:
            raise ValueError(f"PartWorkers needs at least one thread, got {count}")
        self._tasks: list[queue.SimpleQueue] = [queue.SimpleQueue() for _ in range(count)]
        self._done: queue.SimpleQueue = queue.SimpleQueue()
        self._threads = [threading.Thread(target=self._serve, args=(k, tasks), name=f"{name}-{k + 1}", daemon=True)
                         for k, tasks in enumerate(self._tasks)]
        for thread in self._threads:
            thread.start()

    @property
    def count(self) -> int:
        return len(self._threads)

    def _serve(self, k: int, tasks: queue.SimpleQueue) -> None:
        while (task := tasks.get()) is not _STOP:
            function, args = task
            try:
                function(*args)
                self._done.put((k, None))
            except BaseException as exc:  # handed to the caller, who raises it
                self._done.put((k, exc))

    def run(self, first: Callable[[], object], parts: Sequence[tuple[Callable, tuple]]) -> None:
        """Run ``parts[k] = (function, args)`` on thread ``k`` and ``first()`` in the calling thread, and return
        once every part has finished, even through Ctrl-C (parts write into the caller's arrays: one still
        running would race the next call). Then raise the calling thread's exception, else the lowest part's,
        else the interruption."""
        if len(parts) > self.count:
            raise ValueError(f"{len(parts)} parts for {self.count} threads")
        for tasks, part in zip(self._tasks, parts, strict=False):
            tasks.put(part)
        error: BaseException | None = None
        try:
            first()
        except BaseException as exc:  # raised below, once the parts are done
            error = exc
        failures: dict[int, BaseException] = {}
        interrupted: BaseException | None = None
        pending = len(parts)
        while pending:
            try:
                k, failure = self._done.get()
            except KeyboardInterrupt as exc:  # the parts take milliseconds: finish them, then stop
                interrupted = exc
                continue
            pending -= 1
            if failure is not None:
                failures[k] = failure
        if error is None and failures:
            error = failures[min(failures)]
        if error is None:
            error = interrupted
        if error is not None:
            raise error

    def close(self) -> None:
        """End the threads (each finishes what it runs first). Safe to call twice."""
        for tasks in self._tasks:
            tasks.put(_STOP)
        for thread in self._threads:
            thread.join()
        self._tasks = []
        self._threads = []
