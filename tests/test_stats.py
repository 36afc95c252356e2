"""Mean and standard error over runs (sb3_dbc.common.stats), against hand-computed values."""

import math

import numpy as np
import pytest

from sb3_dbc.common.stats import (
    NOT_AVAILABLE,
    format_mean_sem,
    format_sem,
    mean_and_sem,
    mean_and_sem_along,
    ratio_and_sem,
)


def test_mean_and_sem_of_one_to_four():
    mean, sem = mean_and_sem([1, 2, 3, 4])
    assert mean == 2.5
    # sample variance: ((1.5^2 + 0.5^2) * 2) / 3 = 5/3; sem = sqrt(5/3) / sqrt(4) = sqrt(5/3 / 4)
    assert math.isclose(sem, math.sqrt((5 / 3) / 4))
    assert math.isclose(sem, math.sqrt(1.6667 / 4), rel_tol=1e-4)


def test_a_single_value_has_an_undefined_standard_error():
    mean, sem = mean_and_sem([7.0])
    assert mean == 7.0 and math.isnan(sem)
    assert format_mean_sem(mean, sem) == "7.0 ± n/a"
    assert format_sem(sem) == NOT_AVAILABLE == "n/a"


def test_no_value_is_refused():
    with pytest.raises(ValueError, match="at least one value"):
        mean_and_sem([])
    with pytest.raises(ValueError, match="at least one entry"):
        mean_and_sem_along(np.zeros((0, 3)))


def test_mean_and_sem_along_the_runs_axis():
    runs = np.array([[1.0, 2.0, 3.0], [3.0, 4.0, 9.0]])  # 2 runs x 3 steps
    mean, sem = mean_and_sem_along(runs, axis=0)
    np.testing.assert_allclose(mean, [2.0, 3.0, 6.0])
    np.testing.assert_allclose(sem, [1.0, 1.0, 3.0])  # two values a, b: |a - b| / 2
    one_mean, one_sem = mean_and_sem_along(runs[:1], axis=0)
    np.testing.assert_allclose(one_mean, [1.0, 2.0, 3.0])
    assert np.isnan(one_sem).all() and one_sem.shape == (3,)


def test_format_mean_sem():
    assert format_mean_sem(2.5, 0.6455, ".3f") == "2.500 ± 0.645"
    assert format_mean_sem(12.0, 1.25, ".1f", separator=" +- ") == "12.0 +- 1.2"


def test_ratio_and_sem_by_the_delta_method():
    # [1, 3]: mean 2, sem 1; [3, 5]: mean 4, sem 1. Ratio 0.5; sem = sqrt(1/16 + 4 * 1/256) = sqrt(0.078125).
    ratio, sem = ratio_and_sem([1, 3], [3, 5])
    assert ratio == 0.5
    assert math.isclose(sem, 0.279508, rel_tol=1e-5)
    # A numerator of mean 0 still has a spread: sem = se_a / b = 1 / 4.
    assert ratio_and_sem([-1, 1], [3, 5]) == (0.0, 0.25)


def test_ratio_and_sem_with_a_single_run_or_a_zero_denominator():
    ratio, sem = ratio_and_sem([2.0], [3, 5])
    assert ratio == 0.5 and math.isnan(sem)
    with pytest.raises(ValueError, match=r"denominator's mean is 0 \(values \[-1.0, 1.0\]\)"):
        ratio_and_sem([1, 2], [-1.0, 1.0])
    with pytest.raises(ValueError, match="at least one value"):
        ratio_and_sem([], [1.0])
