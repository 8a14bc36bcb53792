"""An estimate against a true angle (a simulation's, or a reference instrument's).

The errors of many estimates against one truth come from compiled loops over all of them at
once (tiltlog.metrics.kernels); the lag's truth side (unwrap, detrend, spectrum) is computed
once for all of them, and not at all past the truth's own flatness check.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tiltlog.errors import DataError
from tiltlog.metrics import kernels


@dataclass(frozen=True)
class TruthComparison:
    rmse_deg: float  # of the error taken the short way round, so ±180° is no error
    max_abs_error_deg: float
    mean_error_deg: float  # estimate − truth on average: a constant offset
    lag_s: float  # by cross-correlation; positive: the estimate follows behind the truth;
    # NaN when the truth has no shape to align (still, or a perfectly steady rotation)


def against_truth(
    t: np.ndarray, estimate: np.ndarray, truth: np.ndarray, *, max_lag_s: float = 1.0
) -> TruthComparison:
    est = np.asarray(estimate, dtype=float)
    if est.ndim != 1:
        raise DataError("Truth comparison needs times, estimate and truth of one length.")
    return against_truth_rows(t, est.reshape(1, -1), truth, max_lag_s=max_lag_s)[0]


def against_truth_rows(
    t: np.ndarray, values: np.ndarray, truth: np.ndarray, *, max_lag_s: float = 1.0
) -> list[TruthComparison]:
    """against_truth for each row of ``values`` (k, n), all rows at once. The truth is
    unwrapped and detrended once; when it has no shape (a static recording) every lag is NaN
    without looking at the estimates (what _lag_samples answers whatever the estimate)."""
    times = np.asarray(t, dtype=float)
    rows, true = np.asarray(values, dtype=float), np.asarray(truth, dtype=float)
    if rows.ndim != 2 or not (times.shape == rows.shape[1:] == true.shape) or times.size < 3:
        raise DataError("Truth comparison needs times, estimate and truth of one length.")
    errors = kernels.wrapped_error_stats(rows, true)
    step, lag = _truth_side(t, truth, times, true, max_lag_s)
    return [
        TruthComparison(
            rmse_deg=float(rmse),
            max_abs_error_deg=float(largest),
            mean_error_deg=float(mean),
            # one row unwrapped at a time: a block's copy would double its memory
            lag_s=(math.nan if lag.flat else lag.samples(kernels.unwrap_rows(rows[i : i + 1])[0]))
            * step,
        )
        for i, (rmse, largest, mean) in enumerate(errors)
    ]


_last_truth: tuple | None = None


def _truth_side(t, truth, times, true, max_lag_s: float):
    """(the median step, the truth's _Lag), kept for the last t and truth arrays asked about:
    a sweep scores block after block of estimates against the same truth, and its detrend and
    spectrum cost a third of a second an hour at 1 kHz."""
    global _last_truth
    if (
        _last_truth is not None
        and _last_truth[0] is t
        and _last_truth[1] is truth
        and _last_truth[2] == max_lag_s
    ):
        return _last_truth[3]
    step = float(np.median(np.diff(times)))
    # np.unwrap's figures from the compiled loop where the work is large (an hour's truth:
    # ~0.5 s in numpy), numpy's own below
    unwrapped = kernels.unwrap_rows(true.reshape(1, -1))[0]
    side = step, _Lag(unwrapped, int(max_lag_s / step))
    _last_truth = (t, truth, max_lag_s, side)
    return side


class _Lag:
    """The lag k maximising Σ estimate[j + k]·truth[j] of the detrended series, sub-sample by a
    parabola through the peak, with what depends on the truth alone computed once. Detrending
    first keeps a steady rotation from dominating."""

    def __init__(self, truth: np.ndarray, max_lag: int):
        self.x = np.arange(truth.size)
        b = _detrended(self.x, truth)
        self.flat = bool(np.std(b) < 1e-9)  # NaN whatever the estimate
        self.size = 1 << int(np.ceil(np.log2(2 * truth.size)))
        self.max_lag = max(1, min(max_lag, truth.size - 2))
        self._truth_spectrum = None if self.flat else np.conj(np.fft.rfft(b, self.size))

    def samples(self, estimate: np.ndarray) -> float:
        a = _detrended(self.x, estimate)
        if np.std(a) < 1e-9:
            return float("nan")
        size = self.size
        correlation = np.fft.irfft(np.fft.rfft(a, size) * self._truth_spectrum, size)
        lags = np.arange(-self.max_lag, self.max_lag + 1)
        values = correlation[lags % size]
        k = int(np.argmax(values))
        if 0 < k < lags.size - 1:
            left, centre, right = values[k - 1], values[k], values[k + 1]
            curvature = left - 2 * centre + right
            offset = 0.5 * (left - right) / curvature if curvature != 0 else 0.0
            return float(lags[k] + offset)
        return float(lags[k])


def _detrended(x: np.ndarray, values: np.ndarray) -> np.ndarray:
    return values - np.polyval(np.polyfit(x, values, 1), x)


def _lag_samples(estimate: np.ndarray, truth: np.ndarray, max_lag: int) -> float:
    """The lag of one estimate against one truth, in samples (see _Lag)."""
    lag = _Lag(truth, max_lag)
    return math.nan if lag.flat else lag.samples(estimate)
