"""The argument checks of optimizers and of hand_fit_env, which builds on it: each raises with a message
that names the argument and says what was expected ("NAME must be ..., got VALUE"). Imports numpy only."""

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


def number(name: str, value: object, minimum: float | None = None, maximum: float | None = None, *,
           exclusive_minimum: bool = False, exclusive_maximum: bool = False) -> float:
    """``value`` as a ``float``; ``ValueError`` unless a finite real number (not a bool) within the bounds.

    ``minimum`` / ``maximum`` (``None``: unbounded on that side) are included unless ``exclusive_minimum``
    / ``exclusive_maximum``. The message names the argument and the range, e.g. ``"alpha must be a finite
    number in (0, 1), got 1.0"`` or ``"lambda_e must be a finite number > 0, got 0"``.
    """
    ok = not isinstance(value, bool) and isinstance(value, (int, np.integer, float, np.floating))
    ok = ok and bool(np.isfinite(value))
    if ok and minimum is not None:
        ok = value > minimum if exclusive_minimum else value >= minimum
    if ok and maximum is not None:
        ok = value < maximum if exclusive_maximum else value <= maximum
    if not ok:
        expected = _range_text(minimum, maximum, exclusive_minimum, exclusive_maximum)
        raise ValueError(f"{name} must be a finite number{expected}, got {value!r}")
    return float(value)


def _range_text(minimum: float | None, maximum: float | None, exclusive_minimum: bool,
                exclusive_maximum: bool) -> str:
    """`` > 0``, `` <= 1``, `` in [0, 1)`` or nothing: the bounds of :func:`number` in its message."""
    if minimum is not None and maximum is not None:
        return f" in {'(' if exclusive_minimum else '['}{minimum:g}, {maximum:g}{')' if exclusive_maximum else ']'}"
    if minimum is not None:
        return f" {'>' if exclusive_minimum else '>='} {minimum:g}"
    if maximum is not None:
        return f" {'<' if exclusive_maximum else '<='} {maximum:g}"
    return ""


def positive_number(name: str, value: object) -> float:
    """``value`` as a ``float``; ``ValueError`` unless a finite number > 0."""
    return number(name, value, 0, exclusive_minimum=True)


# numpy's dtype kinds of real numbers: floating ("f"), signed and unsigned integers ("i", "u"); not bool ("b"),
# complex ("c") or object ("O"). The same test as np.issubdtype(dtype, np.floating or np.integer), cheaper per call.
REAL_KINDS = ("f", "i", "u")


def real_array(name: str, value: object) -> np.ndarray:
    """``np.asarray(value)``; ``TypeError`` unless its dtype is a real number type (float or int)."""
    array = np.asarray(value)
    if array.dtype.kind not in REAL_KINDS:
        raise TypeError(f"{name} must be a real numeric array (float or int), got dtype {array.dtype}")
    return array


def float_array(name: str, value: object, shape: str | None = None, *, nonnegative: bool = False) -> np.ndarray:
    """``value`` as a finite float64 array with as many dimensions as ``shape`` says (e.g. ``"(N, H, W)"``,
    ``"(D,)"``; ``None``: any); ``TypeError`` unless real numbers (:func:`real_array`), ``ValueError`` for
    another number of dimensions, NaN or infinite values, or (with ``nonnegative``) values below 0."""
    arr = real_array(name, value)
    if shape is not None and arr.ndim != shape.count(",") + (0 if shape.endswith(",)") else 1):
        raise ValueError(f"{name} must be {shape}, got shape {arr.shape}")
    arr = arr.astype(np.float64, copy=False)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or infinite values")
    if nonnegative and np.any(arr < 0):
        raise ValueError(f"{name} must be >= 0, got values down to {arr.min()}")
    return arr

