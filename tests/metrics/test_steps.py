"""Step responses of a block's rows at once, bit for bit the single-series code."""

import numpy as np
import pytest

from tests.metrics import baseline
from tests.metrics.same import same
from tiltlog.errors import DataError
from tiltlog.metrics.holds import Hold
from tiltlog.metrics.steps import step_response, step_responses, step_responses_rows

RATE_HZ = 100.0


def responses(rng, k=4):
    """A staircase through ±180 (0 → 30 → 30 → 170 → -170) followed by first- and second-order
    responses of different speeds, noisy; one row never settles, one barely moves."""
    levels = (0.0, 30.0, 30.0, 170.0, 190.0)
    truth = np.concatenate([np.full(600, level) for level in levels])
    t = np.arange(truth.size) / RATE_HZ
    rows = []
    for i in range(k):
        tau = 0.05 + 0.1 * i
        kernel = np.exp(-np.arange(300) / RATE_HZ / tau)
        smooth = np.convolve(truth - truth[0], kernel / kernel.sum())[: truth.size] + truth[0]
        rows.append(smooth + rng.normal(0, 0.05 * i, truth.size))
    rows[-1] = rows[-1] + 3.0 * np.sin(20 * t) * (t > 12)  # never settles
    rows[-2] = np.full(truth.size, 5.0) + rng.normal(0, 0.01, truth.size)  # no step at all
    rows = np.mod(np.array(rows) + 180, 360) - 180
    holds = [Hold(0.5, 6.0), Hold(6.5, 12.0), Hold(12.5, 18.0), Hold(18.5, 24.0), Hold(24.5, 29.9)]
    return t, rows, truth, holds


def test_rows_are_the_single_series_figures(backend):
    t, rows, truth, holds = responses(np.random.default_rng(0))
    for reference in (None, truth, rows[0]):
        expected = [baseline.step_responses(t, row, holds, reference=reference) for row in rows]
        assert same(step_responses_rows(t, rows, holds, reference=reference), expected)
        assert same(step_responses(t, rows[0], holds, reference=reference), expected[0])
        assert any(expected) and not all(expected)
    assert same(step_responses_rows(t, rows, holds, band_deg=2.0),
                [baseline.step_responses(t, row, holds, band_deg=2.0) for row in rows])  # fmt: skip


def test_one_step_and_its_errors_are_the_same():
    t, rows, truth, holds = responses(np.random.default_rng(1))
    one = step_response(t, rows[1], before=holds[2], after=holds[3], reference=truth)
    assert same(one, baseline.step_response(t, rows[1], before=holds[2], after=holds[3],
                                            reference=truth))  # fmt: skip
    for before, after in ((holds[1], holds[2]), (Hold(40.0, 41.0), holds[0])):
        with pytest.raises(DataError) as ours:
            step_response(t, rows[1], before=before, after=after)
        with pytest.raises(DataError) as theirs:
            baseline.step_response(t, rows[1], before=before, after=after)
        assert str(ours.value) == str(theirs.value)
