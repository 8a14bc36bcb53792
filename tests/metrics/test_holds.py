"""Hold accuracy of a block's rows at once, bit for bit the single-series code."""

import numpy as np
import pytest

from tests.metrics import baseline
from tests.metrics.same import same
from tiltlog.errors import DataError
from tiltlog.metrics.holds import Hold, hold_accuracy, hold_accuracy_rows


def staircase_rows(rng, k=4, rate_hz=100.0):
    levels = (0.0, 30.0, 178.0, -60.0)
    truth = np.concatenate([np.full(800, level) for level in levels])
    t = np.arange(truth.size) / rate_hz
    rows = truth + rng.normal(0, 0.2, (k, truth.size))
    rows[:, ::97] += 4.0  # outliers for the Tukey fences
    rows = np.mod(rows + 180, 360) - 180  # the hold at 178° wraps through ±180
    rows[-1] = np.round(rows[-1])  # ties
    return t, rows


HOLDS = [
    Hold(1.0, 7.0, 0.0),
    Hold(9.0, 15.5, 30.0),
    Hold(16.5, 23.0, -180.0),
    Hold(25.0, 31.0, None),
    Hold(31.99, 31.99, None),  # a single sample: too few
]


@pytest.mark.parametrize("exclude", [True, False])
def test_rows_are_the_single_series_figures(backend, exclude):
    t, rows = staircase_rows(np.random.default_rng(0))
    holds = HOLDS[:4]
    expected = [baseline.hold_accuracy(t, row, holds, exclude_outliers=exclude) for row in rows]
    assert same(hold_accuracy_rows(t, rows, holds, exclude_outliers=exclude), expected)
    assert same(hold_accuracy(t, rows[1], holds, exclude_outliers=exclude), expected[1])
    assert hold_accuracy_rows(t, rows, []) == [()] * len(rows)


def test_a_hold_with_too_few_samples_is_the_same_error():
    t, rows = staircase_rows(np.random.default_rng(1))
    with pytest.raises(DataError, match="holds fewer than 2 samples") as ours:
        hold_accuracy_rows(t, rows, HOLDS)
    with pytest.raises(DataError) as theirs:
        baseline.hold_accuracy(t, rows[0], HOLDS)
    assert str(ours.value) == str(theirs.value)
