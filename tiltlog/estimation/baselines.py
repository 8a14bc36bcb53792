"""Filters the Kalman filter is judged against: a complementary filter, and full roll/pitch
orientation from an AHRS. (The study's two raw estimates, the accelerometer angle and the
integrated gyro angle, are made from the raw counts in tiltlog.wire.units, for the recorder too.)

Conventions shared with tiltlog.kalman: angles in degrees, rates in °/s, ``dt[i]`` is the
device-clock interval ending at sample i (``dt[0]`` is ignored), and every estimate starts at the
first accelerometer angle.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tiltlog.errors import ConfigError, DataError
from tiltlog.estimation.angles import unwrap_deg
from tiltlog.kalman import filter_inputs, time_steps


@dataclass(frozen=True, kw_only=True)
class ComplementaryConfig:
    """alpha is the weight kept on the gyro-propagated angle each step (0 < alpha < 1)."""

    alpha: float = 0.98
    bias_dps: float = 0.0

    def __post_init__(self) -> None:
        if not (0.0 < self.alpha < 1.0):
            raise ConfigError(
                f"The complementary filter's alpha must be in (0, 1), not {self.alpha}."
            )


def complementary_filter(
    acc_angle: np.ndarray,
    gyro_rate: np.ndarray,
    dt: np.ndarray | float,
    config: ComplementaryConfig = ComplementaryConfig(),
    *,
    unwrap_output: bool = False,
) -> np.ndarray:
    """angle = alpha·(angle + (rate − bias)·dt) + (1 − alpha)·acc, taking the acc correction the
    short way round so a rotation through ±180° does not pull the estimate across the circle."""
    acc, rate, steps = filter_inputs(acc_angle, gyro_rate, dt, np.float64)
    out = np.empty_like(acc)
    _complementary_loop()(acc, rate - config.bias_dps, steps, 1.0 - config.alpha, out)
    return unwrap_deg(out) if unwrap_output else out


def _complementary_steps(acc, rate, dt, acc_weight, out):
    angle = acc[0] - 360.0 if acc[0] >= 180.0 else acc[0]
    out[0] = angle
    for i in range(1, acc.shape[0]):
        predicted = angle + rate[i] * dt[i]
        correction = acc[i] - predicted
        correction = correction - 360.0 * np.floor((correction + 180.0) / 360.0)
        angle = predicted + acc_weight * correction
        angle = angle - 360.0 * np.floor((angle + 180.0) / 360.0)
        out[i] = angle


_compiled_complementary = None


def _complementary_loop():
    """numba-compiled when available (imported only now), else the same loop in Python."""
    global _compiled_complementary
    if _compiled_complementary is None:
        try:
            import numba
        except ImportError:
            return _complementary_steps
        _compiled_complementary = numba.njit(cache=True, error_model="numpy")(_complementary_steps)
    return _compiled_complementary


@dataclass(frozen=True)
class Orientation:
    """Roll (about x, atan2(a_y, a_z) at rest) and pitch (about y), degrees, per sample."""

    roll: np.ndarray
    pitch: np.ndarray
    accelerometer_ignored: np.ndarray  # bool per sample: rejected as non-gravity acceleration


@dataclass(frozen=True, kw_only=True)
class OrientationConfig:
    gain: float = 0.5
    acceleration_rejection_deg: float = 10.0
    rejection_timeout_s: float = 5.0
    gyroscope_range_dps: float = 2000.0


def orientation(
    gyro_xyz: np.ndarray,
    acc_xyz: np.ndarray,
    dt: np.ndarray | float,
    config: OrientationConfig = OrientationConfig(),
) -> Orientation:
    """Full roll and pitch (the study's future work) from 3-axis gyro (°/s) and acc (g).

    This wraps x-io's Fusion (PyPI ``imufusion``) rather than writing an AHRS here. Chosen over
    ``ahrs`` because Fusion is a maintained C library with Python bindings (fast enough to run
    per sample over long recordings, where ``ahrs`` is pure Python per step), and because its
    acceleration rejection ignores the accelerometer while it disagrees with gravity, which is
    exactly the wheel's centripetal-acceleration problem (Exp 5). Imported only when called.
    """
    try:
        import imufusion
    except ImportError as err:
        raise ConfigError(
            "Full orientation needs the imufusion package; install it with pip install imufusion."
        ) from err
    gyro = np.ascontiguousarray(gyro_xyz, dtype=float)
    acc = np.ascontiguousarray(acc_xyz, dtype=float)
    if gyro.ndim != 2 or gyro.shape[1] != 3 or gyro.shape != acc.shape or gyro.shape[0] == 0:
        raise DataError("Gyro and accelerometer must both be (n, 3) arrays of one length.")
    steps = time_steps(dt, gyro.shape[0])
    nominal_dt = float(np.median(steps[1:])) if len(steps) > 1 else 0.01
    ahrs = imufusion.Ahrs()
    ahrs.set_settings(
        imufusion.AhrsSettings(
            sample_rate=1.0 / nominal_dt,
            convention=imufusion.CONVENTION_NWU,
            gain=config.gain,
            gyroscope_range=config.gyroscope_range_dps,
            acceleration_rejection=config.acceleration_rejection_deg,
            magnetic_rejection=0.0,
            rejection_timeout=int(round(config.rejection_timeout_s / nominal_dt)),
        )
    )
    n = gyro.shape[0]
    roll, pitch = np.empty(n), np.empty(n)
    ignored = np.zeros(n, dtype=bool)
    for i in range(n):
        ahrs.set_sample_period(float(steps[i]) if i else nominal_dt)
        ahrs.update_no_magnetometer(gyro[i], acc[i])
        roll[i], pitch[i], _ = imufusion.quaternion_to_euler(ahrs.get_quaternion())
        ignored[i] = ahrs.get_internal_states().accelerometer_ignored
    return Orientation(roll=roll, pitch=pitch, accelerometer_ignored=ignored)
