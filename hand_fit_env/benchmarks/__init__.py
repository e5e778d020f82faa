"""Benchmark commands: ``hand-fit speed`` (objective throughput) and ``hand-fit track`` (Table 1)."""

from __future__ import annotations

import argparse


def parse_tessellation(text: str) -> tuple[int, int] | None:
    """``"12x6"`` -> ``(12, 6)``; ``"default"`` -> ``None`` (the model's own meshes)."""
    if text in ("", "default", "none"):
        return None
    try:
        slices, stacks = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected SLICESxSTACKS such as 12x6, or 'default'; got {text!r}") from None
    return slices, stacks


def parse_int_list(text: str) -> list[int]:
    """``"300,900,1800"`` -> ``[300, 900, 1800]``; at least one integer."""
    try:
        values = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers such as 300,900,1800; got {text!r}") \
            from None
    if not values:
        raise argparse.ArgumentTypeError("expected at least one integer")
    return values


def check_threads_option(parser: argparse.ArgumentParser, threads: int | None, backend: str) -> None:
    """``parser.error`` unless ``--threads`` is unset, or >= 1 with ``--backend raycast``."""
    if threads is not None and (threads < 1 or backend != "raycast"):
        parser.error("--threads must be >= 1 and applies to --backend raycast only")
