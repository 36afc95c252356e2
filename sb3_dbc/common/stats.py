"""Mean and standard error of the mean over runs (seeds): the one implementation for benchmarks and plots.

The standard error is the sample standard deviation (``ddof=1``) divided by ``sqrt(n)``. With a single value it is
undefined: it is ``nan`` (never 0.0, which would claim a perfectly reproducible result), and :func:`format_mean_sem`
shows it as ``"n/a"``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

__all__ = ["NOT_AVAILABLE", "format_mean_sem", "format_sem", "mean_and_sem", "mean_and_sem_along", "ratio_and_sem"]

#: How an undefined standard error (a single run) is displayed.
NOT_AVAILABLE = "n/a"


def mean_and_sem(values: Sequence[float] | np.ndarray) -> tuple[float, float]:
    """Mean and standard error of the mean of ``values``.

    :param values: one value per run (at least one).
    :return: ``(mean, sem)``; ``sem`` is ``nan`` for a single value.
    :raises ValueError: ``values`` is empty.
    """
    array = np.asarray(values, dtype=np.float64).ravel()
    if array.size == 0:
        raise ValueError("mean_and_sem needs at least one value, got none")
    mean = float(array.mean())
    if array.size == 1:
        return mean, math.nan
    return mean, float(array.std(ddof=1) / math.sqrt(array.size))


def mean_and_sem_along(values: np.ndarray, axis: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Elementwise mean and standard error over ``axis`` (e.g. runs x evaluation steps -> one value per step).

    :param values: an array with at least one entry along ``axis``.
    :param axis: the axis of the runs.
    :return: ``(mean, sem)`` arrays without ``axis``; ``sem`` is ``nan`` everywhere when there is a single run.
    :raises ValueError: no entry along ``axis``.
    """
    array = np.asarray(values, dtype=np.float64)
    n = array.shape[axis]
    if n == 0:
        raise ValueError("mean_and_sem_along needs at least one entry along the axis, got none")
    mean = array.mean(axis=axis)
    if n == 1:
        return mean, np.full_like(mean, math.nan)
    return mean, array.std(axis=axis, ddof=1) / math.sqrt(n)


def ratio_and_sem(numerator: Sequence[float] | np.ndarray, denominator: Sequence[float] | np.ndarray) -> tuple[float, float]:
    """The ratio of two means over independent runs (e.g. the return kept under a distractor: the runs trained with
    it over the runs trained without) and its standard error by the delta method,
    ``sqrt(se_a**2 / b**2 + a**2 * se_b**2 / b**4)`` for the means ``a``, ``b`` and their standard errors.

    :param numerator: one value per run of the numerator (at least one).
    :param denominator: one value per run of the denominator (at least one); its mean must not be 0.
    :return: ``(ratio, sem)``; ``sem`` is ``nan`` when either side has a single run.
    :raises ValueError: either side is empty, or the denominator's mean is 0 (the ratio is undefined).
    """
    top, top_sem = mean_and_sem(numerator)
    bottom, bottom_sem = mean_and_sem(denominator)
    if bottom == 0:
        values = [float(value) for value in np.ravel(denominator)]
        raise ValueError(f"ratio_and_sem: the denominator's mean is 0 (values {values}), no ratio")
    sem = math.sqrt(top_sem**2 / bottom**2 + top**2 * bottom_sem**2 / bottom**4)
    return top / bottom, sem


def format_sem(sem: float, spec: str = ".1f") -> str:
    """``format(sem, spec)``, or ``"n/a"`` for an undefined (``nan``) standard error."""
    return NOT_AVAILABLE if math.isnan(sem) else format(sem, spec)


def format_mean_sem(mean: float, sem: float, spec: str = ".1f", separator: str = " ± ") -> str:
    """``"<mean><separator><sem>"`` with both formatted by ``spec``, the standard error as ``"n/a"`` when undefined."""
    return f"{format(mean, spec)}{separator}{format_sem(sem, spec)}"
