"""Benchmark commands: ``hand-fit speed`` (objective throughput) and ``hand-fit bench`` (Table 1, the suite),
and the argument types every ``hand-fit`` command shares."""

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


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Every option's default in ``--help``: appended as ``(default: X)`` unless the help text
    already states it; flags (``store_true``) and options without a default show none."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        default = action.default
        if "(default" in text or default is None or default is False or default == argparse.SUPPRESS or \
                not action.option_strings:
            return text
        return super()._get_help_string(action)


def positive_int(text: str) -> int:
    """An integer >= 1 (argparse type)."""
    return _bounded_int(text, 1)


def non_negative_int(text: str) -> int:
    """An integer >= 0 (argparse type)."""
    return _bounded_int(text, 0)


def _bounded_int(text: str, minimum: int) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= {minimum}, got {text!r}") from None
    if value < minimum:
        raise argparse.ArgumentTypeError(f"expected an integer >= {minimum}, got {value}")
    return value


def parse_method_param(text: str) -> tuple[str, object]:
    """``"particles=30"`` -> ``("particles", 30)``: the value is read as JSON (numbers, ``true``,
    ``null``, lists such as ``[1,2]``) and kept as a string where it is not JSON."""
    import json

    key, sep, value = text.partition("=")
    if not sep or not key.strip().isidentifier():
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE such as particles=30, got {text!r}")
    try:
        parsed = json.loads(value)
    except json.JSONDecodeError:
        parsed = value
    return key.strip(), parsed


def method_params(pairs: list[tuple[str, object]] | None) -> dict[str, object]:
    """The ``--method-param`` pairs as keyword arguments; a name given twice is an error."""
    params: dict[str, object] = {}
    for key, value in pairs or []:
        if key in params:
            raise ValueError(f"--method-param {key} is given twice")
        params[key] = value
    return params
