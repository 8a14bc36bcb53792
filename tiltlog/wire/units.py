"""Raw MPU6050 counts to physical units, tilt inputs and the study's two raw angles (numpy).

The formulas are the ones docs/protocol.md gives for SAMPLE frames, and the ones the firmware
uses for its own filter input: accel g = raw / accel_lsb_per_g, rate °/s = raw /
gyro_lsb_per_dps, temperature °C = raw / 340 + 36.53 (MPU6050 register map §4.18),
angle_acc = degrees(atan2(a[num], a[den])) (study eq. 1), rate = sign · (g[axis] − bias[axis]) /
lsb, and the gyro angle integrates that rate over the device clock (study eq. 2). The recorder's
/tilt topic, replay and export all take these from here, so they cannot disagree.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from tiltlog.wire.clock import boot_spans
from tiltlog.wire.device_info import DeviceInfo, DeviceSpan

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


def per_span(convert, raw: np.ndarray, spans: Sequence[DeviceSpan]) -> np.ndarray:
    """``convert(raw, device)`` (any function above) over a whole recording, each stretch with
    the device record of its own boot (tiltlog.wire.device_info.device_spans)."""
    if not spans:
        raise ValueError("per_span needs the recording's device spans (at least one).")
    if len(spans) == 1 and spans[0].lo == 0 and spans[0].hi == len(raw):
        return convert(raw, spans[0].device)  # (one boot: no copy into a concatenation)
    return np.concatenate([convert(raw[s.lo : s.hi], s.device) for s in spans])


# Two samples at one device time cannot come from the board's fixed-rate loop; the filters need
# a positive step, so a repeated time counts as this much.
MIN_INTERVAL_NS = 1_000


def sample_intervals_s(device_time_ns: np.ndarray, *, previous_ns: int | None = None) -> np.ndarray:
    """dt of each sample in seconds: the device-clock interval ending at it, at least 1 µs.

    The first sample's dt is 0 unless ``previous_ns`` (the time of the sample before it) is
    given. Computed from integer nanoseconds, so the same samples get the same dt however they
    are batched.
    """
    t = np.asarray(device_time_ns, dtype=np.int64)
    if len(t) == 0:
        return np.zeros(0)
    steps = np.empty_like(t)  # np.diff(t, prepend=…), without its concatenation per call
    steps[0] = 0 if previous_ns is None else int(t[0]) - previous_ns
    np.subtract(t[1:], t[:-1], out=steps[1:])
    np.maximum(steps[1:], MIN_INTERVAL_NS, out=steps[1:])
    if previous_ns is not None:
        steps[0] = max(int(steps[0]), MIN_INTERVAL_NS)
    return steps / 1e9  # correctly rounded, as Samples.time_s


class GyroAngle:
    """The gyro-integrated tilt angle (study eq. 2), restarted at each board boot.

    ``angle[i] = angle[i-1] + rate[i] · dt[i]``, with the bias-corrected rate of the tilt axis and
    dt from the device clock; the first sample of each boot starts at its accelerometer angle (a
    reset restarts the board's clock and gyro calibration, so integrating across it would carry a
    meaningless step). Samples may arrive in batches (the recorder) or all at once (replay,
    export): the sum is one running chain over the samples either way, so both give the same
    bits.
    """

    def __init__(self) -> None:
        self._boot: int | None = None
        self._angle = 0.0
        self._last_ns = 0

    def extend(
        self, device_time_ns: np.ndarray, boot: np.ndarray, acc_angle: np.ndarray, rate: np.ndarray
    ) -> np.ndarray:
        """The angle at each of these samples (in order, after any passed before)."""
        time_ns = np.asarray(device_time_ns, dtype=np.int64)
        n = len(time_ns)
        out = np.empty(n)
        if n == 0:
            return out
        for lo, hi in boot_spans(boot):
            fresh = int(boot[lo]) != self._boot
            dt = sample_intervals_s(time_ns[lo:hi], previous_ns=None if fresh else self._last_ns)
            chain = np.asarray(rate[lo:hi], dtype=np.float64) * dt
            chain[0] = float(acc_angle[lo]) if fresh else self._angle + chain[0]
            np.cumsum(chain, out=out[lo:hi])
            self._boot = int(boot[lo])
            self._angle = float(out[hi - 1])
            self._last_ns = int(time_ns[hi - 1])
        return out


def gyro_angle_deg(
    device_time_ns: np.ndarray, boot: np.ndarray, acc_angle: np.ndarray, rate: np.ndarray
) -> np.ndarray:
    """The gyro-integrated angle of a whole recording (see GyroAngle)."""
    return GyroAngle().extend(device_time_ns, boot, acc_angle, rate)
