"""Where the command's messages go: the ``hand_fit_env`` and ``optimizers`` loggers, to stderr."""

from __future__ import annotations

import logging
import sys
from collections.abc import Iterator
from contextlib import contextmanager

#: the loggers the command shows
LOGGERS = ("hand_fit_env", "optimizers")


class _MessageFormatter(logging.Formatter):
    """``text`` for progress, ``warning: text`` / ``error: text`` for the rest."""

    def format(self, record: logging.LogRecord) -> str:
        text = record.getMessage()
        return text if record.levelno < logging.WARNING else f"{record.levelname.lower()}: {text}"


@contextmanager
def messages_to_stderr(quiet: bool) -> Iterator[None]:
    """Show the :data:`LOGGERS`' messages on stderr for the duration of a command: INFO and up, or
    WARNING and up when ``quiet``; the loggers are as they were afterwards."""
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(_MessageFormatter())
    loggers = [logging.getLogger(name) for name in LOGGERS]
    before = [(logger.level, logger.propagate) for logger in loggers]
    for logger in loggers:
        logger.addHandler(handler)
        logger.setLevel(logging.WARNING if quiet else logging.INFO)
        logger.propagate = False
    try:
        yield
    finally:
        for logger, (level, propagate) in zip(loggers, before, strict=True):
            logger.removeHandler(handler)
            logger.setLevel(level)
            logger.propagate = propagate


class _TqdmHandler(logging.Handler):
    """Writes through ``tqdm.write``, so that messages do not break progress bars."""

    def emit(self, record: logging.LogRecord) -> None:
        from tqdm import tqdm

        tqdm.write(self.format(record), file=sys.stderr)


@contextmanager
def through_tqdm(active: bool) -> Iterator[None]:
    """While progress bars are shown (``active``), the :data:`LOGGERS`' stderr handlers write through tqdm."""
    if not active:
        yield
        return
    swapped = []
    for logger in (logging.getLogger(name) for name in LOGGERS):
        for handler in list(logger.handlers):
            if isinstance(handler, logging.StreamHandler) and handler.stream is sys.stderr:
                replacement = _TqdmHandler(handler.level)
                replacement.setFormatter(handler.formatter)
                logger.removeHandler(handler)
                logger.addHandler(replacement)
                swapped.append((logger, handler, replacement))
    try:
        yield
    finally:
        for logger, handler, replacement in swapped:
            logger.removeHandler(replacement)
            logger.addHandler(handler)
