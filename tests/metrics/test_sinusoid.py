import math

import numpy as np
import pytest

from tiltlog.errors import DataError
from tiltlog.metrics.sinusoid import roughness_deg, sinusoid_fit, swinging_stretch

T = np.arange(0.0, 20.0, 0.01)


def test_a_noisy_sine_is_found_with_its_numbers():
    rng = np.random.default_rng(4)
    noise = rng.normal(0.0, 2.0, T.size)
    angle = 10.0 + 40.0 * np.sin(2 * math.pi * 0.23 * (T - T[0]) + 0.7) + noise
    fit = sinusoid_fit(T, angle)
    assert fit.frequency_hz == pytest.approx(0.23, rel=2e-3)
    assert fit.amplitude_deg == pytest.approx(40.0, rel=0.01)
    assert fit.offset_deg == pytest.approx(10.0, abs=0.2)
    assert fit.phase_rad == pytest.approx(0.7, abs=0.02)
    assert fit.residual_std_deg == pytest.approx(2.0, rel=0.05)
    # The fraction of the variance it explains: signal power over signal plus noise power.
    assert fit.explained == pytest.approx(800.0 / (800.0 + 4.0), abs=2e-3)
    assert np.allclose(fit.angle_at(T), angle - noise, atol=0.6)


def test_a_square_wave_is_eight_over_pi_squared_a_sine():
    square = np.sign(np.sin(2 * math.pi * 0.5 * T + 0.1))
    fit = sinusoid_fit(T, square)
    assert fit.frequency_hz == pytest.approx(0.5, rel=2e-3)
    assert fit.amplitude_deg == pytest.approx(4 / math.pi, rel=0.01)
    assert fit.explained == pytest.approx(8 / math.pi**2, abs=0.01)


def test_a_given_frequency_is_used_and_wraps_are_undone():
    turning = 170.0 + 30.0 * np.sin(2 * math.pi * 0.3 * T)
    wrapped = (turning + 180.0) % 360.0 - 180.0  # as atan2 reports it: jumps at ±180°
    fit = sinusoid_fit(T, wrapped, frequency_hz=0.3)
    assert fit.frequency_hz == 0.3
    assert fit.explained == pytest.approx(1.0, abs=1e-9)
    assert fit.amplitude_deg == pytest.approx(30.0, rel=1e-9)
    assert fit.offset_deg % 360.0 == pytest.approx(170.0, abs=1e-6)


@pytest.mark.parametrize(
    ("t", "angle", "fragment"),
    [
        (T[:10], T[:10], "at least 16 samples"),
        (T, np.full(T.size, 3.0), "constant"),
        (T[::-1], T, "increase"),
        (T, np.where(T > 5, np.nan, T), "finite"),
    ],
)
def test_bad_input_is_one_sentence(t, angle, fragment):
    with pytest.raises(DataError, match=fragment):
        sinusoid_fit(t, angle)


def test_the_swinging_stretch_is_between_passes_over_the_top():
    # rest, one turn (over the top at 180°), a long rock about 360°, another turn
    t = np.arange(0.0, 30.0, 0.01)
    angle = np.interp(t, [0, 2, 4, 6, 20, 22, 24], [0, 0, 360, 360, 360, 720, 720])
    angle = angle + np.where((t > 6) & (t < 20), 90 * np.sin(2 * math.pi * 0.25 * (t - 6)), 0)
    start, end = swinging_stretch(t, angle)
    assert start == pytest.approx(3.0, abs=0.02)  # 180° passed on the way up at 3 s
    assert end == pytest.approx(21.0, abs=0.02)  # 540° next passed at 21 s


def test_a_sampled_sines_roughness_is_its_second_differences_rms():
    # The second difference of A·sin(ωn + φ) is -4·sin²(ω/2)·A·sin(ω(n+1) + φ): its RMS over
    # whole periods is 4·sin²(πf/fs)·A/√2, ≈ (2πf/fs)²·A/√2 for f ≪ fs.
    rate, f, amplitude = 100.0, 0.5, 10.0
    n = np.arange(2000 + 2)  # 2000 second differences: ten whole periods of 200 samples
    angle = 30.0 + amplitude * np.sin(2 * math.pi * f / rate * n + 0.4)
    exact = 4 * math.sin(math.pi * f / rate) ** 2 * amplitude / math.sqrt(2)
    assert roughness_deg(angle) == pytest.approx(exact, rel=1e-9)
    assert roughness_deg(angle) == pytest.approx(
        (2 * math.pi * f / rate) ** 2 * amplitude / math.sqrt(2), rel=(math.pi * f / rate) ** 2
    )


def test_white_noises_roughness_is_root_six_sigma():
    # x[k+2] - 2·x[k+1] + x[k] of independent samples has variance (1 + 4 + 1)·σ²
    noise = np.random.default_rng(6).normal(0.0, 0.7, 100_000)
    assert roughness_deg(noise) == pytest.approx(math.sqrt(6) * 0.7, rel=0.01)


def test_roughness_ignores_steady_turning_and_wraps():
    ramp = 3.0 * np.arange(500.0)  # a steady turn: no second difference at all
    wrapped = (ramp + 180.0) % 360.0 - 180.0  # as atan2 reports it: jumps at ±180°
    assert roughness_deg(ramp) == pytest.approx(0.0, abs=1e-9)
    assert roughness_deg(wrapped) == pytest.approx(0.0, abs=1e-9)
    assert roughness_deg([1.0, 4.0, 1.0]) == 6.0  # one spike: 1 - 2·4 + 1


@pytest.mark.parametrize("angle", [[], [1.0], [1.0, 2.0]])
def test_roughness_needs_three_samples(angle):
    with pytest.raises(DataError, match="at least three samples"):
        roughness_deg(np.asarray(angle))
