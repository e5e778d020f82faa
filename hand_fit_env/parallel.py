"""Scoring one batch across several processes, each with its own renderer.

:class:`ParallelEvaluator` has the interface of
:class:`~hand_fit_env.evaluation.FrameEvaluator`. It keeps one evaluator in this
process and starts ``eval_workers - 1`` more in ``spawn``-ed processes, each with its own
renderer (GL context or Warp device data). The observed frame goes to every worker
once, in :meth:`set_frame`; a batch is split into ``eval_workers`` contiguous parts, each
worker returns its part's pixel sums (six numbers per hypothesis), and the errors are
combined here. Poses travel, images do not.

Errors equal the single-process errors up to the renderer's tile rounding (EGL: a
hypothesis lands in another buffer tile; :mod:`hand_fit_env.render.egl` gives the bounds), and
are deterministic for a given number of workers.
"""

from __future__ import annotations

import multiprocessing
from typing import Any

import numpy as np

from hand_fit_env.camera import Camera
from hand_fit_env.evaluation import frame_evaluator
from hand_fit_env.model import HandModel
from hand_fit_env.objective import ErrorTerms, PixelSums, combine
from hand_fit_env.settings import EnvSettings
from optimizers.checks import integer


def _serve(connection, camera: Camera, settings: EnvSettings) -> None:
    """A worker: build an evaluator, then answer ("frame", ...), ("sums", poses), ("close",). A parent that
    went away (its end of the pipe closed: EOFError, ConnectionResetError, BrokenPipeError) ends the worker
    quietly, as ("close",) does."""
    try:
        evaluator = frame_evaluator(settings.tracked_model(), camera, settings)
    except Exception as exc:  # report why, then stop
        connection.send(("error", f"{type(exc).__name__}: {exc}"))
        return
    connection.send(("ready", None))
    try:
        while True:
            message = connection.recv()
            if message[0] == "close":
                break
            try:
                if message[0] == "frame":
                    evaluator.set_frame(message[1], message[2], message[3])
                    continue
                before = evaluator.full_frame_renders
                connection.send(("sums", (evaluator.sums(message[1]), evaluator.full_frame_renders - before)))
            except Exception as exc:
                connection.send(("error", f"{type(exc).__name__}: {exc}"))
    except (EOFError, ConnectionResetError, BrokenPipeError):  # the parent is gone: nothing to answer
        pass
    finally:
        evaluator.close()


class ParallelEvaluator:
    """A :class:`FrameEvaluator` spread over ``settings.eval_workers`` processes (this one included),
    scoring as ``settings`` say (backend, tessellation, threads, weights, region-of-interest margin).

    Raises:
        ValueError: ``eval_workers < 2``, or this process is daemonic (a daemonic process,
            such as an ``AsyncVectorEnv`` worker, may not start processes).
        RuntimeError: a worker could not build its renderer (the message says why).
    """

    def __init__(self, model: HandModel, camera: Camera, settings: EnvSettings) -> None:
        workers = integer("eval_workers", settings.eval_workers)
        if workers < 2:
            raise ValueError(f"ParallelEvaluator needs eval_workers >= 2, got {workers!r}")
        if multiprocessing.current_process().daemon:
            raise ValueError("evaluation workers cannot be started from a daemonic process (e.g. an AsyncVectorEnv "
                             "worker); use eval_workers=1 there")
        self.weights = settings.weights
        self.local = frame_evaluator(model, camera, settings)
        self._remote_full_frame_renders = 0
        self._workers: list[tuple[Any, Any]] = []
        # the workers score against frames sent to them: they need the scoring settings, not the sequence
        scoring = settings.replace(sequence="", mask=None, depth_scale=None, model_path=model.path,
                                   shape=model.shape)
        context = multiprocessing.get_context("spawn")
        try:
            for _ in range(workers - 1):
                mine, theirs = context.Pipe()
                process = context.Process(target=_serve, args=(theirs, camera, scoring), daemon=True)
                process.start()
                theirs.close()
                self._workers.append((process, mine))
            for _, connection in self._workers:
                kind, detail = connection.recv()
                if kind != "ready":
                    raise RuntimeError(f"an evaluation worker could not start: {detail}")
        except BaseException:
            self.close()
            raise

    # the FrameEvaluator interface ----------------------------------------------------
    @property
    def renderer(self):
        return self.local.renderer

    @property
    def region(self):
        return self.local.region

    @property
    def full_frame_renders(self) -> int:
        """Hypotheses re-rendered at full frame in this process and the workers (diagnostics)."""
        return self.local.full_frame_renders + self._remote_full_frame_renders

    def draw_observation(self, pose: np.ndarray) -> np.ndarray:
        return self.local.draw_observation(pose)

    def set_frame(self, observed_mm: np.ndarray, previous_estimate: np.ndarray | None,
                  one_sided: np.ndarray | None = None) -> None:
        self.local.set_frame(observed_mm, previous_estimate, one_sided)
        for _, connection in self._workers:
            connection.send(("frame", self.local.observed, self.local.previous_estimate, self.local.one_sided))

    def sums(self, poses: np.ndarray) -> PixelSums:
        parts = np.array_split(poses, len(self._workers) + 1)
        busy = [(connection, part) for (_, connection), part in zip(self._workers, parts[1:], strict=True)
                if part.shape[0]]
        for connection, part in busy:
            connection.send(("sums", part))
        results = [self.local.sums(parts[0])]
        for connection, _ in busy:
            kind, detail = connection.recv()
            if kind != "sums":
                raise RuntimeError(f"an evaluation worker failed: {detail}")
            sums, renders = detail
            results.append(sums)
            self._remote_full_frame_renders += renders
        return PixelSums.concatenate(results)

    def terms(self, poses: np.ndarray) -> ErrorTerms:
        return combine(self.sums(poses), poses, self.local.previous_estimate, self.weights)

    def close(self) -> None:
        """Stop the workers and close every renderer (idempotent)."""
        for _, connection in self._workers:
            try:
                connection.send(("close",))
            except OSError:
                pass
        for process, connection in self._workers:
            process.join(timeout=10)
            if process.is_alive():
                process.terminate()
                process.join(timeout=5)
            connection.close()
        self._workers = []
        if getattr(self, "local", None) is not None:
            self.local.close()
