"""The ``hand-fit`` command: ``demo``, ``track``, ``show``, ``bench``, ``calibrate``, ``speed`` and ``export`` (also
``python -m hand_fit_env``).

Each subcommand lives in its own module and only parses, calls the library, and turns its errors into
``parser.error`` messages. Messages go through :mod:`logging` (the ``hand_fit_env`` and ``optimizers``
loggers) to stderr: progress at INFO, which ``--quiet`` hides, warnings and errors always; results
(tables, summaries) go to stdout.
"""

from __future__ import annotations

import argparse
import os
import sys

from hand_fit_env.cli import bench, calibrate, export, speed, track
from hand_fit_env.cli.messages import messages_to_stderr
from hand_fit_env.cli.options import HelpFormatter


class Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line (and a pointer to ``--help``), not the usage text
    first; the usage is shown where no command was given at all."""

    def error(self, message: str) -> None:  # type: ignore[override]
        if "the following arguments are required: command" in message:
            super().error(message)
        self.exit(2, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


def build_parser() -> argparse.ArgumentParser:
    """The ``hand-fit`` parser; each subcommand's ``func(parser, args)`` is in its defaults."""
    parser = Parser(prog="hand-fit", description="hand-fit-env: hand tracking from depth",
                    formatter_class=HelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)

    def command(name: str, func, **kwargs) -> argparse.ArgumentParser:
        child = sub.add_parser(name, formatter_class=HelpFormatter, **kwargs)
        child.set_defaults(func=func, command_parser=child)
        return child

    track_parser = track.add_track(command)
    track.add_demo(command, track_parser)
    track.add_show(command)
    bench.add_bench(command)
    calibrate.add_calibrate(command)
    speed.add_speed(command)
    export.add_export(command)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        with messages_to_stderr(getattr(args, "quiet", False)):
            return args.func(args.command_parser, args)
    except BrokenPipeError:  # the reader went away (e.g. `hand-fit bench --list ng | head`): stop quietly
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 1
