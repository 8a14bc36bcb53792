"""Gyro drift (study Exp 2): the slope of the integrated gyro angle while the sensor is still."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tiltlog.errors import DataError
from tiltlog.estimation.angles import unwrap_deg


@dataclass(frozen=True)
class DriftStats:
    slope_deg_per_min: float  # least-squares line through the gyro-integrated angle
    intercept_deg: float  # the line's value at the first sample
    change_deg: float  # the line's rise over the whole recording
    residual_std_deg: float  # scatter about the line
    duration_s: float
    kalman_bias_dps: float | None  # the Kalman filter's bias estimate, when given
    kalman_bias_deg_per_min: float | None  # the same as a drift rate, comparable to the slope


def drift_stats(
    t: np.ndarray, gyro_angle: np.ndarray, *, kalman_bias_dps: float | None = None
) -> DriftStats:
    """Fit a line to the gyro-integrated angle; a calibrated, still gyro gives slope ≈ 0.

    The Kalman filter's bias estimate is the same drift seen from the filter: while the sensor
    is still, bias × 60 should match the slope of the gyro angle integrated without it.
    """
    times = np.asarray(t, dtype=float)
    angle = unwrap_deg(np.asarray(gyro_angle, dtype=float))
    if times.shape != angle.shape or times.size < 3:
        raise DataError("Drift needs times and angles of one length, at least 3 samples.")
    minutes = (times - times[0]) / 60.0
    slope, intercept = np.polyfit(minutes, angle, 1)
    residual = angle - (slope * minutes + intercept)
    bias = None if kalman_bias_dps is None else float(kalman_bias_dps)
    return DriftStats(
        slope_deg_per_min=float(slope),
        intercept_deg=float(intercept),
        change_deg=float(slope * minutes[-1]),
        residual_std_deg=float(np.std(residual, ddof=2)) if angle.size > 2 else 0.0,
        duration_s=float(times[-1] - times[0]),
        kalman_bias_dps=bias,
        kalman_bias_deg_per_min=None if bias is None else bias * 60.0,
    )
