"""Raw MPU6050 counts to physical units and tilt inputs, vectorised (pure numpy).

The formulas are the ones docs/protocol.md gives for SAMPLE frames, and the ones the firmware
uses for its own filter input: accel g = raw / accel_lsb_per_g, rate °/s = raw /
gyro_lsb_per_dps, temperature °C = raw / 340 + 36.53 (MPU6050 register map §4.18),
angle_acc = degrees(atan2(a[num], a[den])), rate = sign · (g[axis] − bias[axis]) / lsb.
"""

from __future__ import annotations

import numpy as np

from tiltlog.wire.device_info import DeviceInfo

# Columns of the raw (n, 7) int16 block, in register order.
AX, AY, AZ, TEMP, GX, GY, GZ = range(7)
TEMP_LSB_PER_C = 340.0
TEMP_OFFSET_C = 36.53


def accel_g(raw: np.ndarray, device: DeviceInfo) -> np.ndarray:
    """(n, 3) acceleration in g."""
    return raw[:, AX : AZ + 1] / float(device.accel_lsb_per_g)


def gyro_dps(raw: np.ndarray, device: DeviceInfo) -> np.ndarray:
    """(n, 3) angular rate in °/s, as measured (zero-rate offset not removed)."""
    return raw[:, GX : GZ + 1] / float(device.gyro_lsb_per_dps)


def temperature_c(raw: np.ndarray) -> np.ndarray:
    return raw[:, TEMP] / TEMP_LSB_PER_C + TEMP_OFFSET_C


def acc_angle_deg(raw: np.ndarray, device: DeviceInfo) -> np.ndarray:
    """The accelerometer tilt angle, degrees in (-180, 180]."""
    num = raw[:, AX + device.acc_num_axis].astype(np.float64)
    den = raw[:, AX + device.acc_den_axis].astype(np.float64)
    return np.degrees(np.arctan2(num, den))


def tilt_rate_dps(raw: np.ndarray, device: DeviceInfo, *, remove_bias: bool = True) -> np.ndarray:
    """Rate of the tilt axis in °/s: the configured gyro axis and sign, bias removed."""
    counts = raw[:, GX + device.gyro_axis].astype(np.float64)
    if remove_bias:
        counts = counts - device.gyro_bias_counts[device.gyro_axis]
    return device.gyro_sign * counts / float(device.gyro_lsb_per_dps)
