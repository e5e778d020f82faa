"""Statistics across seeds: Student-t confidence intervals, the exact Wilcoxon signed-rank test, ranks.

Written out rather than taken from SciPy (the package's core does not depend on it):
each is a few lines, exact for the small seed counts of a benchmark, and tested
against hand computations.

- :func:`t_halfwidth`: the half-width of the two-sided Student-t confidence interval of
  a mean, ``t_{(1+level)/2, n-1} * s / sqrt(n)`` with ``s`` the sample standard deviation
  (``ddof=1``). The t distribution function for integer degrees of freedom is the finite
  series of Abramowitz & Stegun 26.7.3-26.7.4; its quantile is found by bisection.
- :func:`wilcoxon_signed_rank`: the two-sided exact p-value of Wilcoxon's signed-rank test
  of paired differences. Zero differences are dropped (Wilcoxon's rule), tied absolute
  differences get their average rank, and the null distribution of ``W+`` is enumerated
  exactly over all ``2^n`` sign patterns (by dynamic programming on doubled ranks).
  With ``n`` non-zero differences the smallest possible p-value is ``2 / 2^n`` (0.0625 for
  5 seeds, 0.002 for 10).
- :func:`average_ranks`: ranks 1..n, ties sharing their average rank.
"""

from __future__ import annotations

import math

import numpy as np


def student_t_central(t: float, df: int) -> float:
    """``P(|T| <= t)`` for Student's t with integer ``df >= 1`` (Abramowitz & Stegun 26.7.3-4)."""
    if df < 1 or int(df) != df:
        raise ValueError(f"degrees of freedom must be an integer >= 1, got {df!r}")
    t = abs(float(t))
    theta = math.atan(t / math.sqrt(df))
    c2 = math.cos(theta) ** 2
    if df % 2 == 1:
        term, total = math.cos(theta), 0.0
        if df > 1:
            total = term
            for k in range(1, (df - 3) // 2 + 1):  # cos, (2/3) cos^3, (2*4)/(3*5) cos^5, ...
                term *= c2 * (2 * k) / (2 * k + 1)
                total += term
        return min(1.0, 2.0 / math.pi * (theta + math.sin(theta) * total))
    term, total = 1.0, 1.0
    for k in range(1, (df - 2) // 2 + 1):  # 1, (1/2) cos^2, (1*3)/(2*4) cos^4, ...
        term *= c2 * (2 * k - 1) / (2 * k)
        total += term
    return min(1.0, math.sin(theta) * total)


def t_quantile(level: float, df: int) -> float:
    """The ``t`` with ``P(|T| <= t) = level`` (two-sided), e.g. 2.776 for ``level=0.95, df=4``."""
    if not 0.0 < level < 1.0:
        raise ValueError(f"level must lie in (0, 1), got {level!r}")
    low, high = 0.0, 1.0
    while student_t_central(high, df) < level:
        high *= 2.0
    for _ in range(200):
        middle = 0.5 * (low + high)
        if student_t_central(middle, df) < level:
            low = middle
        else:
            high = middle
        if high - low < 1e-12 * max(1.0, high):
            break
    return 0.5 * (low + high)


def t_halfwidth(values: np.ndarray, level: float = 0.95) -> float:
    """Half-width of the Student-t confidence interval of the mean of ``values`` ``(n,)``; NaN for ``n < 2``
    or where a value is NaN."""
    values = np.asarray(values, dtype=np.float64)
    if values.ndim != 1:
        raise ValueError(f"values must be 1-D, got shape {values.shape}")
    n = values.shape[0]
    if n < 2 or np.any(np.isnan(values)):
        return float("nan")
    return float(t_quantile(level, n - 1) * np.std(values, ddof=1) / math.sqrt(n))


def average_ranks(values: np.ndarray) -> np.ndarray:
    """``(n,)`` ranks 1..n of ``values`` (smallest first), tied values sharing their average rank."""
    values = np.asarray(values, dtype=np.float64)
    order = np.argsort(values, kind="stable")
    ranks = np.empty(values.shape[0], dtype=np.float64)
    sorted_values = values[order]
    start = 0
    while start < values.shape[0]:
        stop = start + 1
        while stop < values.shape[0] and sorted_values[stop] == sorted_values[start]:
            stop += 1
        ranks[order[start:stop]] = 0.5 * (start + 1 + stop)  # mean of ranks start+1 .. stop
        start = stop
    return ranks


def wilcoxon_signed_rank(differences: np.ndarray) -> tuple[float, float, int]:
    """Exact two-sided Wilcoxon signed-rank test of paired ``differences`` ``(n,)`` against a zero median.

    Returns:
        ``(w_plus, p_value, n_used)``: the sum of the ranks of the positive differences, the
        two-sided p-value ``min(1, 2 min(P(W+ <= w), P(W+ >= w)))`` under the exact null
        distribution, and the number of non-zero differences used. With none, ``(0, 1, 0)``.
    """
    d = np.asarray(differences, dtype=np.float64)
    if d.ndim != 1 or np.any(np.isnan(d)):
        raise ValueError(f"differences must be a 1-D array without NaN, got {differences!r}")
    d = d[d != 0.0]
    n = d.shape[0]
    if n == 0:
        return 0.0, 1.0, 0
    ranks = average_ranks(np.abs(d))
    doubled = np.rint(2.0 * ranks).astype(np.int64)  # average ranks are multiples of 1/2
    w_plus_doubled = int(doubled[d > 0].sum())
    # counts[s] = number of sign patterns whose positive doubled ranks sum to s
    counts = np.zeros(int(doubled.sum()) + 1, dtype=np.float64)
    counts[0] = 1.0
    for r in doubled:
        shifted = np.zeros_like(counts)
        shifted[r:] = counts[:-r] if r > 0 else counts
        counts = counts + shifted
    total = 2.0 ** n
    lower = counts[: w_plus_doubled + 1].sum() / total
    upper = counts[w_plus_doubled:].sum() / total
    return w_plus_doubled / 2.0, float(min(1.0, 2.0 * min(lower, upper))), n
