"""The gyro axis check: the study's Exp 5 failure must be caught, static data must not judge."""

import numpy as np
import pytest

from tiltlog.errors import ConfigError
from tiltlog.metrics.axis import check_gyro_axis


def wheel(seconds=20.0, rate_hz=100.0, speed_dps=120.0, turning_axis=1, sign=1, seed=0):
    """A wheel turning steadily (through ±180° many times) with a wobble in speed; noisy sensors."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(seconds * rate_hz)) / rate_hz
    rate = speed_dps + 40.0 * np.sin(2 * np.pi * 0.3 * t)
    angle = np.cumsum(rate) / rate_hz
    acc = np.mod(angle + 180.0, 360.0) - 180.0 + rng.normal(0, 0.5, t.size)
    gyro = rng.normal(0, 0.3, (t.size, 3)) + [0.5, -0.4, 0.2]  # noise and residual biases
    gyro[:, turning_axis] += sign * rate
    return gyro, np.mod(acc + 180.0, 360.0) - 180.0, t


def test_configured_axis_that_matches_is_ok():
    gyro, acc, t = wheel()
    check = check_gyro_axis(gyro, acc, t, configured_axis="y")
    assert check.status == "ok"
    assert check.best_axis == "y" and check.best_sign == 1
    assert check.scores["+y"] > 0.95
    assert all(check.scores[key] < 0.1 for key in ("+x", "-x", "+z", "-z", "-y"))


def test_wrong_axis_gives_a_warning_naming_the_right_one():
    gyro, acc, t = wheel(turning_axis=2)
    check = check_gyro_axis(gyro, acc, t, configured_axis="x")
    assert check.status == "mismatch"
    assert (check.best_axis, check.best_sign) == ("z", 1)
    assert "+x does not match" in check.message and "+z does" in check.message
    assert check.message.endswith(".")


def test_wrong_sign_is_a_mismatch_too():
    gyro, acc, t = wheel(sign=-1)
    check = check_gyro_axis(gyro, acc, t, configured_axis="y", configured_sign=1)
    assert check.status == "mismatch"
    assert (check.best_axis, check.best_sign) == ("y", -1)
    assert check.scores["-y"] > 0.95
    assert check_gyro_axis(gyro, acc, t, configured_axis="y", configured_sign=-1).status == "ok"


def test_oscillation_is_matched():
    t = np.arange(3000) / 100.0
    angle = 40.0 * np.sin(2 * np.pi * 0.5 * t)
    gyro = np.zeros((t.size, 3))
    gyro[:, 0] = np.gradient(angle, t)
    check = check_gyro_axis(gyro, angle, t, configured_axis="x")
    assert check.status == "ok" and check.scores["+x"] > 0.99


def test_static_recording_is_inconclusive():
    rng = np.random.default_rng(2)
    t = np.arange(2000) / 100.0
    acc = 12.0 + rng.normal(0, 0.2, t.size)  # the study's acc noise, no motion
    gyro = rng.normal(0, 0.15, (t.size, 3))
    check = check_gyro_axis(gyro, acc, t, configured_axis="x")
    assert check.status == "inconclusive"
    assert check.best_axis is None
    assert "inconclusive" in check.message and "barely moves" in check.message


def test_motion_no_axis_sees_is_inconclusive():
    gyro, acc, t = wheel()
    gyro[:, 1] = np.random.default_rng(5).normal(0, 0.3, t.size)  # the turning axis is dead
    check = check_gyro_axis(gyro, acc, t, configured_axis="y")
    assert check.status == "inconclusive"
    assert "no gyro axis follows" in check.message


def test_bad_axis_name_is_a_config_error():
    gyro, acc, t = wheel(seconds=1.0)
    with pytest.raises(ConfigError, match="one of x, y, z"):
        check_gyro_axis(gyro, acc, t, configured_axis="w")
