"""Noise of an angle series once the filter has settled (study Exp 1 and 2).

The study takes the standard deviation after "the Kalman filter adjusted to the true value",
excluding Tukey outliers (outside Q1 − 1.5·IQR, Q3 + 1.5·IQR). Here the start of the settled part
is not eyeballed but derived from the filter itself (:func:`kalman_convergence`):

1. the gain K0 depends only on dt and the noise parameters, not on the data, so it is computed
   exactly; it has settled once it stays within 1 % of the steady filter's gain;
2. from then on an initial error decays like the slowest closed-loop mode of the steady filter,
   ``A = (I − K H) F``; the transient is gone once that mode has shrunk to 1 %.

The converged index is the sum of the two. For the defaults at 100 Hz that is about 2 s + 3 s.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from tiltlog.errors import DataError
from tiltlog.estimation.angles import unwrap_deg
from tiltlog.kalman import KalmanConfig, kalman_filter


@dataclass(frozen=True)
class NoiseStats:
    std_iqr: float  # sample std (n − 1, as R's sd) of the settled part without Tukey outliers
    std: float  # sample std of the settled part, outliers included
    peak_to_peak: float  # of the settled part, outliers included
    mean: float
    n_used: int  # samples inside the Tukey fences
    n_outliers: int
    start_index: int  # first sample counted


@dataclass(frozen=True)
class Convergence:
    index: int  # first sample after the filter's start-up transient (gain + error decay)
    gain_settled_index: int
    decay_samples: int  # samples for the slowest closed-loop mode to fall to 1 %
    steady_gain: float  # K0 of the steady filter (Riccati recursion at the median dt)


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


@lru_cache(maxsize=4096)
def _convergence_index(step: float, config: KalmanConfig, n: int) -> int:
    return kalman_convergence(step, config, n_samples=n).index


def _steady_gain(step, qa, qb, r):
    """(K0, K1) of the steady filter: iterate its own covariance update (Riccati recursion)."""
    p00 = p01 = p10 = p11 = 0.0
    k0 = k1 = 0.0
    for _ in range(100_000):  # converges in a few thousand steps
        # predict: F P Fᵀ + Q with F = [[1, -dt], [0, 1]], Q = diag(qa, qb) (already · dt)
        a00 = p00 - step * (p01 + p10) + step * step * p11 + qa
        a01 = p01 - step * p11
        a10 = p10 - step * p11
        a11 = p11 + qb
        k0 = a00 / (a00 + r)
        k1 = a10 / (a00 + r)
        n00 = a00 - k0 * a00
        n01 = a01 - k0 * a01
        n10 = a10 - k1 * a00
        n11 = a11 - k1 * a01
        done = (
            abs(n00 - p00) <= 1e-12 * abs(n00)
            and abs(n01 - p01) <= 1e-12 * abs(n01)
            and abs(n10 - p10) <= 1e-12 * abs(n10)
            and abs(n11 - p11) <= 1e-12 * abs(n11)
        )
        p00, p01, p10, p11 = n00, n01, n10, n11
        if done:
            break
    return k0, k1


_compiled_steady_gain = None


def _steady_gain_fn():
    """numba-compiled once numba is loaded anyway (a tune runs this for hundreds of
    configurations after a sweep); plain Python for one replay, where loading numba just for
    this would cost more than the ~10 ms loop."""
    global _compiled_steady_gain
    if "numba" not in sys.modules:
        return _steady_gain
    if _compiled_steady_gain is None:
        try:
            import numba
        except ImportError:
            return _steady_gain
        _compiled_steady_gain = numba.njit(cache=True)(_steady_gain)
    return _compiled_steady_gain


def _decay_samples(step: float, config: KalmanConfig, tolerance: float) -> int:
    """Samples for the slowest mode of the steady closed loop (I − K H) F to reach tolerance."""
    k0, k1 = _steady_gain_fn()(
        float(step), config.q_angle * step, config.q_bias * step, float(config.r_measure)
    )
    transition = np.array([[1.0, -step], [0.0, 1.0]])
    closed_loop = (np.eye(2) - np.outer([k0, k1], [1.0, 0.0])) @ transition
    radius = float(np.max(np.abs(np.linalg.eigvals(closed_loop))))
    return int(math.ceil(math.log(tolerance) / math.log(radius))) if 0 < radius < 1 else 0
