"""An estimate against a true angle (a simulation's, or a reference instrument's)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tiltlog.errors import DataError
from tiltlog.estimation.angles import unwrap_deg, wrapped_difference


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
    times = np.asarray(t, dtype=float)
    est, true = np.asarray(estimate, dtype=float), np.asarray(truth, dtype=float)
    if not (times.shape == est.shape == true.shape) or times.size < 3:
        raise DataError("Truth comparison needs times, estimate and truth of one length.")
    error = wrapped_difference(est, true)
    step = float(np.median(np.diff(times)))
    return TruthComparison(
        rmse_deg=float(np.sqrt(np.mean(error**2))),
        max_abs_error_deg=float(np.max(np.abs(error))),
        mean_error_deg=float(np.mean(error)),
        lag_s=_lag_samples(unwrap_deg(est), unwrap_deg(true), int(max_lag_s / step)) * step,
    )


def _lag_samples(estimate: np.ndarray, truth: np.ndarray, max_lag: int) -> float:
    """Lag k maximising Σ estimate[j + k]·truth[j] of the detrended series, sub-sample by a
    parabola through the peak. Detrending first keeps a steady rotation from dominating."""
    x = np.arange(estimate.size)
    a = estimate - np.polyval(np.polyfit(x, estimate, 1), x)
    b = truth - np.polyval(np.polyfit(x, truth, 1), x)
    if np.std(b) < 1e-9 or np.std(a) < 1e-9:
        return float("nan")
    size = 1 << int(np.ceil(np.log2(2 * a.size)))
    correlation = np.fft.irfft(np.fft.rfft(a, size) * np.conj(np.fft.rfft(b, size)), size)
    max_lag = max(1, min(max_lag, a.size - 2))
    lags = np.arange(-max_lag, max_lag + 1)
    values = correlation[lags % size]
    k = int(np.argmax(values))
    if 0 < k < lags.size - 1:
        left, centre, right = values[k - 1], values[k], values[k + 1]
        curvature = left - 2 * centre + right
        offset = 0.5 * (left - right) / curvature if curvature != 0 else 0.0
        return float(lags[k] + offset)
    return float(lags[k])
