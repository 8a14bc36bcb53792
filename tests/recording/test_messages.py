"""messages.SampleText: the /imu and /tilt bodies byte for byte those imu_messages and
tilt_messages make from the converted columns (the writer's path before SampleText)."""

import math

import numpy as np

from tests.helpers.streams import HELLO
from tiltlog.recording import messages
from tiltlog.recording.writer import _sample_text
from tiltlog.wire import units
from tiltlog.wire.device_info import DeviceInfo


def _columns(raw, device, rng):
    n = len(raw)
    time_s = (np.arange(n, dtype=np.int64) * 1_000_003 + 7) * 1e-9
    seq = (np.arange(n) % 65536).astype(np.uint16)
    boot = np.zeros(n, np.int32)
    t_us = np.arange(n, dtype=np.int64) * 1000 % (1 << 30)
    acc = units.acc_angle_deg(raw, device)
    rate = units.tilt_rate_dps(raw, device)
    gyro_angle = units.gyro_angle_deg(np.arange(n) * 1_000_000, boot, acc, rate)
    board = rng.normal(0, 40, n).astype(np.float32)
    return time_s, seq, boot, t_us, acc, gyro_angle, board, rate


def _expected(raw, device, columns):
    time_s, seq, boot, t_us, acc, gyro_angle, board, rate = columns
    imu = messages.imu_messages(
        time_s,
        seq,
        boot,
        t_us,
        raw,
        units.accel_g(raw, device),
        units.gyro_dps(raw, device),
        units.temperature_c(raw),
    )
    return imu, messages.tilt_messages(time_s, acc, gyro_angle, board, rate)


def _check(raw, device, rng, text=None):
    text = text or _sample_text(device)
    columns = _columns(raw, device, rng)
    time_s, seq, boot, t_us, acc, gyro_angle, board, rate = columns
    got = text.bodies(time_s, seq, boot, t_us, raw, acc, gyro_angle, board, rate)
    assert got == _expected(raw, device, columns)
    return text


def test_every_count_of_every_column_gives_the_bytes_of_the_converted_path():
    rng = np.random.default_rng(5)
    device = DeviceInfo.from_hello(dict(HELLO))
    counts = np.arange(-32768, 32768, dtype=np.int16)
    # each column runs through all 65536 counts, the columns shifted against each other
    raw = np.stack([np.roll(counts, 9973 * k) for k in range(7)], axis=1)
    _check(raw, device, rng)


def test_batches_that_share_counts_reuse_them_and_stay_identical():
    rng = np.random.default_rng(6)
    device = DeviceInfo.from_hello(dict(HELLO, gyro_axis=2, gyro_sign=-1))
    text = None
    for _ in range(5):  # a board at rest: the same few counts, batch after batch
        raw = (rng.integers(-6, 6, (300, 7)) + [10, 8192, 14189, -1200, 12, -3, 1]).astype(np.int16)
        text = _check(raw, device, rng, text)


def test_odd_calibrations_and_non_finite_angles_take_the_general_path():
    rng = np.random.default_rng(7)
    raw = rng.integers(-32768, 32767, (500, 7)).astype(np.int16)
    for hello in (
        dict(HELLO, accel_lsb_per_g=3.0, gyro_lsb_per_dps=0.7, gyro_bias_x=1e-7),
        dict(HELLO, gyro_bias_x=math.nan),  # every rate NaN: null in /tilt
    ):
        _check(raw, DeviceInfo.from_hello(hello), rng)
    device = DeviceInfo.from_hello(dict(HELLO))
    text = _sample_text(device)
    columns = list(_columns(raw, device, rng))
    columns[6] = columns[6].copy()
    columns[6][[3, 40]] = [np.nan, np.inf]  # the board's own angle
    time_s, seq, boot, t_us, acc, gyro_angle, board, rate = columns
    got = text.bodies(time_s, seq, boot, t_us, raw, acc, gyro_angle, board, rate)
    assert got == _expected(raw, device, columns)
