"""Baseline filters and the imufusion orientation wrapper, on signals with known answers."""

import numpy as np
import pytest

from tiltlog.errors import ConfigError, TiltlogError
from tiltlog.estimation import baselines as filters
from tiltlog.estimation.baselines import (
    ComplementaryConfig,
    complementary_filter,
    orientation,
)


def test_complementary_filter_follows_gyro_fast_and_acc_slow():
    n, dt = 2000, 0.01
    acc = np.full(n, 10.0)  # the accelerometer says 10° throughout
    rate = np.zeros(n)
    estimate = complementary_filter(acc, rate, dt, ComplementaryConfig(alpha=0.98))
    assert estimate[0] == 10.0 and estimate[-1] == pytest.approx(10.0)
    # a gyro offset pulls the estimate away by about offset·dt·alpha/(1 − alpha)
    biased = complementary_filter(acc, rate + 1.0, dt, ComplementaryConfig(alpha=0.98))
    assert biased[-1] - 10.0 == pytest.approx(1.0 * dt * 0.98 / 0.02, rel=1e-3)
    unbiased = complementary_filter(acc, rate + 1.0, dt, ComplementaryConfig(bias_dps=1.0))
    assert unbiased[-1] == pytest.approx(10.0)


def test_complementary_filter_passes_through_180_without_a_glitch():
    n, dt, speed = 1500, 0.01, 120.0
    truth = -170.0 + speed * np.arange(n) * dt
    acc = np.mod(truth + 180.0, 360.0) - 180.0
    out = complementary_filter(acc, np.full(n, speed), dt, unwrap_output=True)
    np.testing.assert_allclose(out, truth, atol=1e-9)


def test_compiled_and_python_complementary_loops_agree():
    rng = np.random.default_rng(3)
    n = 500
    acc, rate, dt = rng.normal(0, 50, n), rng.normal(0, 50, n), np.full(n, 0.01)
    out_compiled, out_python = np.empty(n), np.empty(n)
    filters._complementary_loop()(acc, rate, dt, 0.05, out_compiled)
    filters._complementary_steps(acc, rate, dt, 0.05, out_python)
    np.testing.assert_allclose(out_compiled, out_python, atol=1e-12)


@pytest.mark.parametrize("alpha", [0.0, 1.0, -0.5, 2.0])
def test_complementary_alpha_outside_zero_one_is_a_config_error(alpha):
    with pytest.raises(ConfigError, match="alpha"):
        ComplementaryConfig(alpha=alpha)


def test_orientation_recovers_static_roll_and_pitch():
    n = 600
    roll, pitch = np.radians(30.0), np.radians(-20.0)
    # gravity in the sensor frame for roll about x then pitch about y (NWU, at rest)
    g = np.array([-np.sin(pitch), np.sin(roll) * np.cos(pitch), np.cos(roll) * np.cos(pitch)])
    result = orientation(np.zeros((n, 3)), np.tile(g, (n, 1)), 0.01)
    assert result.roll[-1] == pytest.approx(30.0, abs=0.1)
    assert result.pitch[-1] == pytest.approx(-20.0, abs=0.1)


def test_orientation_tracks_a_rotation_about_x_with_gyro_and_gravity_agreeing():
    dt = 0.01
    t = np.arange(700) * dt
    rate = np.where(t >= 4.0, 45.0, 0.0)  # still for the 3 s start-up, then 45 °/s about x
    roll = np.radians(np.cumsum(np.concatenate(([0.0], rate[1:] * dt))))
    gyro = np.column_stack([rate, np.zeros_like(t), np.zeros_like(t)])
    acc = np.column_stack([np.zeros_like(t), np.sin(roll), np.cos(roll)])
    result = orientation(gyro, acc, dt)
    np.testing.assert_allclose(result.roll, np.degrees(roll), atol=0.5)
    # the same motion with the gyro's sign flipped contradicts gravity and cannot track it
    flipped = orientation(-gyro, acc, dt)
    assert np.max(np.abs(flipped.roll - np.degrees(roll))) > 2.0


def test_orientation_rejects_mismatched_shapes():
    with pytest.raises(TiltlogError, match=r"\(n, 3\)"):
        orientation(np.zeros((5, 3)), np.zeros((5, 2)), 0.01)
