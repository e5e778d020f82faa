"""The argument checks the package repeats: each raises with a message that says what was expected."""

from __future__ import annotations

import numpy as np


def integer(name: str, value: object, minimum: int = 1, *, allow_none: bool = False, none_means: str = "",
            whole_floats: bool = False) -> int | None:
    """``value`` as an ``int`` (``None`` passes where ``allow_none``); ``ValueError`` unless an integer
    ``>= minimum``. Booleans are not integers; floats such as ``2.0`` count only with ``whole_floats``.
    ``none_means`` explains ``None`` in the message."""
    if value is None and allow_none:
        return None
    types = (int, np.integer, float, np.floating) if whole_floats else (int, np.integer)
    ok = not isinstance(value, bool) and isinstance(value, types)
    if not ok or not np.isfinite(value) or int(value) != value or value < minimum:
        also = f" or None{f' ({none_means})' if none_means else ''}" if allow_none else ""
        raise ValueError(f"{name} must be an integer >= {minimum}{also}, got {value!r}")
    return int(value)


def positive_number(name: str, value: object) -> float:
    """``value`` as a ``float``; ``ValueError`` unless a finite number > 0."""
    ok = not isinstance(value, bool) and isinstance(value, (int, np.integer, float, np.floating))
    if not ok or not np.isfinite(value) or value <= 0:
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    return float(value)


def real_array(name: str, value: object) -> np.ndarray:
    """``np.asarray(value)``; ``TypeError`` unless its dtype is a real number type (float or int)."""
    array = np.asarray(value)
    if array.dtype == object or array.dtype == bool or not (
            np.issubdtype(array.dtype, np.floating) or np.issubdtype(array.dtype, np.integer)):
        raise TypeError(f"{name} must be a real numeric array (float or int), got dtype {array.dtype}")
    return array
