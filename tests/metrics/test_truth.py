"""Estimates against a truth, for a block's rows at once, bit for bit the single-series code."""

import math

import numpy as np
import pytest

from tests.metrics import baseline
from tests.metrics.same import same
from tiltlog.errors import DataError
from tiltlog.metrics.truth import against_truth, against_truth_rows

RATE_HZ = 100.0


def estimates_of(truth, rng, k=3):
    """Filter-like estimates of a truth: delayed a little, offset, noisy, one wrapped."""
    n = truth.size
    rows = np.array([np.roll(truth, 3 * i) + 0.1 * i + rng.normal(0, 0.2, n) for i in range(k)])
    rows[-1] = np.mod(rows[-1] + 180, 360) - 180
    return rows


@pytest.mark.parametrize(
    "truth_of",
    [
        lambda t: np.full(t.size, 12.0),  # static: every lag NaN
        lambda t: 30.0 * np.sin(2 * np.pi * 0.4 * t),  # moving
        lambda t: np.mod(150.0 + 40.0 * t + 10 * np.sin(t) + 180, 360) - 180,  # through ±180
        lambda t: np.mod(150.0 + 40.0 * t + 180, 360) - 180,  # a steady rotation: no shape
    ],
)
def test_rows_are_the_single_series_figures(backend, truth_of):
    rng = np.random.default_rng(0)
    t = np.arange(2000) / RATE_HZ
    truth = truth_of(t)
    rows = estimates_of(truth, rng)
    expected = [baseline.against_truth(t, row, truth) for row in rows]
    assert same(against_truth_rows(t, rows, truth), expected)
    assert same(against_truth(t, rows[0], truth), expected[0])
    short = [baseline.against_truth(t, row, truth, max_lag_s=0.05) for row in rows]
    assert same(against_truth_rows(t, rows, truth, max_lag_s=0.05), short)


def test_a_static_truth_needs_no_estimate_detrended():
    t = np.arange(500) / RATE_HZ
    result = against_truth(t, np.full(500, 1.0), np.zeros(500))
    assert math.isnan(result.lag_s) and result.rmse_deg == 1.0


def test_lengths_must_agree():
    with pytest.raises(DataError, match="of one length"):
        against_truth_rows(np.arange(5.0), np.zeros((2, 4)), np.zeros(5))
