"""A motion known at sample times (a user's table, an integrated ODE), evaluated anywhere.

Angle, rate and angular acceleration are linearly interpolated between the samples; before the
first and after the last the board rests at the end angle (rate and acceleration 0).
"""

from __future__ import annotations

import numpy as np

from tiltlog.sim.sensor_model import MotionTruth


class SampledMotion:
    """MotionTruth at any time from its values at the times ``t_s`` (increasing)."""

    def __init__(
        self,
        t_s: np.ndarray,
        angle_deg: np.ndarray,
        rate_dps: np.ndarray,
        accel_dps2: np.ndarray,
        radius_m: float,
    ) -> None:
        self._t = t_s
        self._angle = angle_deg
        self._rate = rate_dps
        self._accel = accel_dps2
        self._radius = radius_m

    def __call__(self, t_s: np.ndarray) -> MotionTruth:
        t = np.asarray(t_s, dtype=float)
        inside = (t >= self._t[0]) & (t <= self._t[-1])
        angle = np.interp(t, self._t, self._angle)
        rate = np.where(inside, np.interp(t, self._t, self._rate), 0.0)
        accel = np.where(inside, np.interp(t, self._t, self._accel), 0.0)
        return MotionTruth(angle, rate, accel, self._radius)
