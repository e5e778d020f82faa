"""``hand-fit export``: a bench folder's anytime data in another tool's format (IOHprofiler)."""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

logger = logging.getLogger("hand_fit_env")


def add_export(command) -> argparse.ArgumentParser:
    parser = command("export", func=run_export,
                     help="write a bench folder's anytime data in the IOHprofiler format (IOHanalyzer, iohinspector)",
                     description="Write the anytime data of a bench folder's jobs (the best E after each improving "
                                 "evaluation, per frame) as IOHprofiler files: one folder per method, one function "
                                 "per (sequence, frame), the seed as the instance (docs/bench.md).")
    parser.add_argument("folder", help="a bench folder (hand-fit bench --out)")
    parser.add_argument("--format", default="ioh", choices=("ioh",), help="the format")
    parser.add_argument("--out", default="ioh-export", help="the folder to write (made if missing)")
    parser.add_argument("--quiet", action="store_true", help="hide progress messages")
    return parser


def run_export(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    from hand_fit_env.benchmarks.ioh_export import export
    from hand_fit_env.results import ResultFileError

    try:
        written, without = export(Path(args.folder), Path(args.out))
    except (FileNotFoundError, ResultFileError) as exc:
        parser.error(str(exc))
    except OSError as exc:
        parser.exit(1, f"{parser.prog}: error: could not write to {args.out}: {exc.strerror or exc}\n")
    if without:
        logger.warning(f"{without} job files hold no anytime data (written before it) and were left out")
    if not written:
        parser.exit(1, f"{parser.prog}: error: {args.folder}: no job with anytime data to export\n")
    logger.info(f"wrote {len(written)} files in {args.out}")
    return 0
