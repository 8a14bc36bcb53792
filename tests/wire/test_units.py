"""Raw counts to units and the study's two raw angles (tiltlog.wire.units), against answers
worked out by hand: the functions the recorder, replay and export all call."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.helpers.streams import HELLO
from tiltlog.wire import units
from tiltlog.wire.device_info import DeviceInfo

DEVICE = DeviceInfo.from_hello(HELLO)  # y over z, gyro +x, bias x 12.5 counts, 131 LSB/(°/s)


def raw_block(ay, az, gx):
    raw = np.zeros((len(ay), 7), dtype=np.int16)
    raw[:, units.AY], raw[:, units.AZ], raw[:, units.GX] = ay, az, gx
    return raw


def test_accelerometer_angle_is_atan2_of_the_configured_axes_in_degrees():
    raw = raw_block([0, 100, 100, -100, 0], [100, 100, 0, -100, -100], [0] * 5)
    angle = units.acc_angle_deg(raw, DEVICE)
    np.testing.assert_allclose(angle, [0.0, 45.0, 90.0, -135.0, 180.0])


def test_tilt_rate_removes_the_calibrated_bias_of_the_configured_axis():
    raw = raw_block([0, 0], [1, 1], [12, 12 + 131])
    np.testing.assert_allclose(units.tilt_rate_dps(raw, DEVICE), [-0.5 / 131, 1 - 0.5 / 131])
    np.testing.assert_allclose(
        units.tilt_rate_dps(raw, DEVICE, remove_bias=False), [12 / 131, 143 / 131]
    )


def test_intervals_come_from_integer_nanoseconds_with_a_floor_of_a_microsecond():
    dt = units.sample_intervals_s(np.array([5, 10_000_005, 10_000_005, 30_000_005]))
    assert dt.tolist() == [0.0, 0.01, 1e-6, 0.02]
    assert units.sample_intervals_s(np.array([10]), previous_ns=4).tolist() == [1e-6]
    assert len(units.sample_intervals_s(np.zeros(0))) == 0


def test_gyro_angle_starts_at_the_first_acc_angle_and_uses_each_samples_own_dt():
    time_ns = np.array([0, 10, 30, 60]) * 1_000_000  # steps of 10, 20 and 30 ms
    angle = units.gyro_angle_deg(time_ns, np.zeros(4), np.full(4, 30.0), np.full(4, 100.0))
    np.testing.assert_allclose(angle, [30.0, 31.0, 33.0, 36.0])


def test_gyro_angle_restarts_at_each_boot_at_that_boots_acc_angle():
    time_ns = np.arange(6) * 10_000_000
    boot = np.array([0, 0, 0, 1, 1, 2])
    acc = np.array([5.0, 0, 0, -20.0, 0, 7.0])
    angle = units.gyro_angle_deg(time_ns, boot, acc, np.full(6, 100.0))
    np.testing.assert_allclose(angle, [5.0, 6.0, 7.0, -20.0, -19.0, 7.0])


@settings(max_examples=60, deadline=None)
@given(st.data())
def test_gyro_angle_is_the_same_to_the_bit_however_the_samples_are_batched(data):
    n = data.draw(st.integers(1, 300))
    rng = np.random.default_rng(data.draw(st.integers(0, 2**32 - 1)))
    time_ns = np.cumsum(rng.integers(1, 20_000_000, n))
    boot = np.cumsum(rng.random(n) < 0.02)
    acc, rate = rng.normal(0, 90, n), rng.normal(0, 50, n)
    whole = units.gyro_angle_deg(time_ns, boot, acc, rate)
    cuts = sorted(data.draw(st.lists(st.integers(0, n), max_size=8)))
    integrator, parts, lo = units.GyroAngle(), [], 0
    for hi in [*cuts, n]:
        parts.append(integrator.extend(time_ns[lo:hi], boot[lo:hi], acc[lo:hi], rate[lo:hi]))
        lo = max(lo, hi)
    assert np.array_equal(np.concatenate(parts), whole)


def test_temperature_follows_the_register_map():
    raw = np.zeros((2, 7), dtype=np.int16)
    raw[:, units.TEMP] = [0, -340 * 10]
    assert units.temperature_c(raw) == pytest.approx([36.53, 26.53])
