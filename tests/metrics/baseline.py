"""Today's single-series metrics, copied verbatim from before the row kernels (commit ee8f231),
as the independent computation the row functions are held to, bit for bit."""

# ruff: noqa: E501

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from tiltlog.errors import DataError
from tiltlog.estimation.angles import unwrap_deg, wrap_deg, wrapped_difference
from tiltlog.kalman import KalmanConfig, kalman_filter
from tiltlog.metrics.holds import Hold, HoldAccuracy
from tiltlog.metrics.noise import (
    Convergence,
    NoiseStats,
    _decay_samples,
    _steady_gain_fn,
)
from tiltlog.metrics.steps import SETTLING_BAND_DEG, StepResponse
from tiltlog.metrics.truth import TruthComparison


def tukey_inliers(values: np.ndarray, *, k: float = 1.5) -> np.ndarray:
    """Mask of values inside [Q1 − k·IQR, Q3 + k·IQR] (quartiles as R's default, type 7)."""
    q1, q3 = np.percentile(values, [25.0, 75.0])
    spread = q3 - q1
    return (values >= q1 - k * spread) & (values <= q3 + k * spread)


def noise_stats(
    angle: np.ndarray, *, start_index: int = 0, scored: np.ndarray | None = None
) -> NoiseStats:
    """Noise of ``angle[start_index:]``, or of the samples ``scored`` marks (a boolean mask, see
    settled_mask), in degrees (unwrapped, so a hold at ±180° is one level)."""
    values = unwrap_deg(np.asarray(angle, dtype=float))
    if scored is not None:
        start_index = int(np.argmax(scored)) if scored.any() else len(values)
        values = values[scored]
    else:
        values = values[start_index:]
    if values.size < 4:
        raise DataError(
            f"Noise needs at least 4 samples after the start index, but only {values.size} remain."
        )
    inliers = values[tukey_inliers(values)]
    return NoiseStats(
        std_iqr=float(np.std(inliers, ddof=1)),
        std=float(np.std(values, ddof=1)),
        peak_to_peak=float(np.ptp(values)),
        mean=float(np.mean(values)),
        n_used=int(inliers.size),
        n_outliers=int(values.size - inliers.size),
        start_index=int(start_index),
    )


def kalman_convergence(
    dt: np.ndarray | float,
    config: KalmanConfig | None = None,
    *,
    n_samples: int | None = None,
    tolerance: float = 0.01,
) -> Convergence:
    """Where the Kalman filter's start-up transient ends (see the module docstring)."""
    config = KalmanConfig() if config is None else config
    steps = np.asarray(dt, dtype=float)
    if steps.ndim == 0:
        if n_samples is None:
            raise DataError("A scalar dt needs n_samples to say how long the recording is.")
        steps = np.full(n_samples, float(steps))
    zeros = np.zeros(steps.size)
    gain = kalman_filter(zeros, zeros, steps, config, keep_history=True).gain[0]
    step = float(np.median(steps[1:])) if steps.size > 1 else 0.01
    # against the steady filter's gain (not the last sample's): the same start-up however long
    # the recording is
    steady = _steady_gain_fn()(
        step, config.q_angle * step, config.q_bias * step, float(config.r_measure)
    )[0]
    unsettled = np.nonzero(np.abs(gain[1:] - steady) > tolerance * steady)[0]
    gain_settled = int(unsettled[-1] + 2) if unsettled.size else 1
    decay = _decay_samples(step, config, tolerance)
    return Convergence(
        index=min(gain_settled + decay, steps.size),
        gain_settled_index=gain_settled,
        decay_samples=decay,
        steady_gain=steady,
    )


def settled_mask(
    dt: np.ndarray, starts: Sequence[int], configs: Sequence[KalmanConfig | None]
) -> np.ndarray:
    """Samples past the Kalman filter's start-up, for a filter that starts over at each of
    ``starts`` (the first sample of each board boot) with ``configs[k]`` from ``starts[k]``.

    The start-up is kalman_convergence() at the stretch's typical (median) dt: it depends on
    the filter and the recording only, and a lost frame later on (a longer dt that nudges the
    gain) is not mistaken for a start-up. ``None`` is a filter without one (every sample).
    """
    n = len(dt)
    mask = np.ones(n, dtype=bool)
    bounds = [*starts, n]
    for k, config in enumerate(configs):
        lo, hi = bounds[k], bounds[k + 1]
        if config is None or hi <= lo:
            continue
        step = float(np.median(dt[lo + 1 : hi])) if hi - lo > 1 else 0.01
        mask[lo : lo + _convergence_index(step, config, hi - lo)] = False
    return mask


def _convergence_index(step, config, n):
    return kalman_convergence(step, config, n_samples=n).index


def hold_accuracy(
    t: np.ndarray,
    angle: np.ndarray,
    holds: Sequence[Hold],
    *,
    exclude_outliers: bool = True,
) -> tuple[HoldAccuracy, ...]:
    """Mean of each hold against its reference. Tukey outliers are left out by default, as the
    study did (its "initial calibration" of the Kalman filter was discarded that way)."""
    times = np.asarray(t, dtype=float)
    values = unwrap_deg(np.asarray(angle, dtype=float))
    results = []
    for hold in holds:
        inside = values[(times >= hold.start_s) & (times <= hold.end_s)]
        if inside.size < 2:
            raise DataError(
                f"The hold from {hold.start_s:g} s to {hold.end_s:g} s holds fewer than 2 samples."
            )
        if exclude_outliers:
            inside = inside[tukey_inliers(inside)]
        mean = float(wrap_deg(np.mean(inside)))
        error = None if hold.reference_deg is None else float(wrap_deg(mean - hold.reference_deg))
        spread = float(np.std(inside, ddof=1))
        results.append(
            HoldAccuracy(hold=hold, mean_deg=mean, error_deg=error, std_deg=spread, n=inside.size)
        )
    return tuple(results)


def step_response(
    t: np.ndarray,
    angle: np.ndarray,
    *,
    before: Hold,
    after: Hold,
    reference: np.ndarray | None = None,
    band_deg: float = SETTLING_BAND_DEG,
) -> StepResponse:
    """Response of ``angle`` to the step between the holds ``before`` and ``after``."""
    times = np.asarray(t, dtype=float)
    values = unwrap_deg(np.asarray(angle, dtype=float))
    initial, final = _levels(times, values, before, after)
    span = final - initial
    if abs(span) < 2 * band_deg:
        raise DataError(
            f"The step at {before.end_s:g} s is only {span:.2f}°, too small to measure a response."
        )
    window = (times >= before.end_s) & (times <= after.end_s)
    tw, progress = times[window], (values[window] - initial) / span  # 0 → 1 along the step
    t10, t50, t90 = (_first_crossing(tw, progress, level) for level in (0.1, 0.5, 0.9))
    outside = np.nonzero(np.abs(values[window] - final) > band_deg)[0]
    if outside.size == 0:
        settling = 0.0
    elif outside[-1] == tw.size - 1:
        settling = None
    else:
        settling = float(tw[outside[-1] + 1] - before.end_s)
    overshoot = max(0.0, float(np.max((progress - 1.0) * abs(span))))
    lag = None
    if reference is not None:
        reference_values = unwrap_deg(np.asarray(reference, dtype=float))
        r_initial, r_final = _levels(times, reference_values, before, after)
        r_progress = (reference_values[window] - r_initial) / (r_final - r_initial)
        r50 = _first_crossing(tw, r_progress, 0.5)
        lag = None if t50 is None or r50 is None else t50 - r50
    return StepResponse(
        start_s=float(before.end_s),
        initial_deg=initial,
        final_deg=final,
        rise_time_s=None if t10 is None or t90 is None else t90 - t10,
        settling_time_s=settling,
        overshoot_deg=overshoot,
        overshoot_pct=100.0 * overshoot / abs(span),
        lag_s=lag,
    )


def step_responses(
    t: np.ndarray,
    angle: np.ndarray,
    holds: Sequence[Hold],
    *,
    reference: np.ndarray | None = None,
    band_deg: float = SETTLING_BAND_DEG,
) -> tuple[StepResponse, ...]:
    """One response per pair of consecutive holds whose levels differ by a measurable step."""
    responses = []
    for before, after in zip(holds, holds[1:]):
        try:
            responses.append(step_response(t, angle, before=before, after=after,
                                           reference=reference, band_deg=band_deg))  # fmt: skip
        except DataError:
            continue  # two holds at the same angle: no step between them
    return tuple(responses)


def _levels(times, values, before: Hold, after: Hold) -> tuple[float, float]:
    first = values[(times >= before.start_s) & (times <= before.end_s)]
    settled_from = after.start_s + 0.5 * (after.end_s - after.start_s)
    last = values[(times >= settled_from) & (times <= after.end_s)]
    if first.size == 0 or last.size == 0:
        raise DataError("A step needs samples in both the hold before and the hold after.")
    return float(np.mean(first)), float(np.mean(last))


def _first_crossing(times: np.ndarray, progress: np.ndarray, level: float) -> float | None:
    """Time the progress first reaches level, interpolated between samples."""
    above = np.nonzero(progress >= level)[0]
    if above.size == 0:
        return None
    k = int(above[0])
    if k == 0:
        return float(times[0])
    fraction = (level - progress[k - 1]) / (progress[k] - progress[k - 1])
    return float(times[k - 1] + fraction * (times[k] - times[k - 1]))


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
