"""The metrics on signals whose answers are known in closed form."""

import math

import numpy as np
import pytest

from tiltlog.errors import ConfigError, TiltlogError
from tiltlog.experiments import Experiment
from tiltlog.kalman import KalmanConfig, kalman_filter
from tiltlog.metrics import (
    METRICS,
    Hold,
    MetricInputs,
    against_truth,
    compute_metrics,
    detect_holds,
    drift_stats,
    hold_accuracy,
    kalman_convergence,
    metric_names,
    noise_stats,
    periodic_fit,
    step_response,
    step_responses,
)

RATE_HZ = 100.0


def times(seconds):
    return np.arange(int(round(seconds * RATE_HZ))) / RATE_HZ


# Tukey fences on a normal sample sit at ±2.698σ; the std of what is left is 0.9715σ.
TRUNCATED_NORMAL_STD = 0.9715


def test_noise_std_excludes_iqr_outliers():
    rng = np.random.default_rng(0)
    values = 12.0 + rng.normal(0, 0.2, 20000)
    spikes = rng.choice(values.size, 200, replace=False)
    values[spikes] += rng.choice([-5.0, 5.0], spikes.size)
    stats = noise_stats(values)
    assert stats.std_iqr == pytest.approx(0.2 * TRUNCATED_NORMAL_STD, rel=0.03)
    assert stats.std > 0.5  # the spikes dominate the plain std
    assert stats.peak_to_peak > 10.0
    assert stats.n_outliers >= 200 and stats.n_used + stats.n_outliers == values.size
    assert stats.mean == pytest.approx(12.0, abs=0.05)


def test_noise_counts_from_the_start_index():
    rng = np.random.default_rng(1)
    values = np.concatenate([np.linspace(5.0, 0.0, 300), rng.normal(0, 0.1, 3000)])
    late = noise_stats(values, start_index=300)
    assert late.std == pytest.approx(0.1, rel=0.05) and late.start_index == 300
    assert noise_stats(values).std > 0.5


def test_noise_of_a_hold_at_180_is_not_split_by_the_wrap():
    rng = np.random.default_rng(2)
    values = np.mod(180.0 + rng.normal(0, 0.2, 5000) + 180.0, 360.0) - 180.0
    assert noise_stats(values).std == pytest.approx(0.2, rel=0.05)


def test_kalman_convergence_marks_the_end_of_the_start_up_transient():
    t = times(20.0)
    dt = np.full(t.size, 1.0 / RATE_HZ)
    acc = np.full(t.size, 10.0)
    gyro = np.full(t.size, 1.5)  # an uncorrected 1.5 °/s offset while still
    config = KalmanConfig()
    error = kalman_filter(acc, gyro, dt, config).angle[0] - 10.0
    convergence = kalman_convergence(dt, config)
    assert 0 < convergence.gain_settled_index < convergence.index < t.size // 2
    peak = np.max(np.abs(error))
    assert peak > 0.5
    assert np.max(np.abs(error[convergence.index :])) < 0.05 * peak
    assert np.max(np.abs(error[: convergence.gain_settled_index])) > 0.2 * peak


def test_drift_slope_of_a_known_linear_drift():
    rng = np.random.default_rng(3)
    t = times(120.0)
    gyro_angle = 2.0 + 0.75 * t / 60.0 + rng.normal(0, 0.05, t.size)
    stats = drift_stats(t, gyro_angle, kalman_bias_dps=0.0125)
    assert stats.slope_deg_per_min == pytest.approx(0.75, abs=0.005)
    assert stats.intercept_deg == pytest.approx(2.0, abs=0.02)
    assert stats.change_deg == pytest.approx(1.5, abs=0.01)
    assert stats.residual_std_deg == pytest.approx(0.05, rel=0.05)
    assert stats.kalman_bias_deg_per_min == pytest.approx(0.75)


def staircase(levels=(0.0, 30.0, 45.0, 60.0), hold_s=8.0, move_s=0.5, acc_offset=0.0, seed=4):
    """Holds at each level joined by linear moves; noisy acc with an offset, gyro = true rate."""
    rng = np.random.default_rng(seed)
    pieces, t0 = [], 0.0
    for k, level in enumerate(levels):
        pieces.append(np.full(int(hold_s * RATE_HZ), level))
        if k + 1 < len(levels):
            pieces.append(np.linspace(level, levels[k + 1], int(move_s * RATE_HZ)))
    truth = np.concatenate(pieces)
    t = np.arange(truth.size) / RATE_HZ + t0
    rate = np.gradient(truth, t) + rng.normal(0, 0.1, t.size)
    acc = truth + acc_offset + rng.normal(0, 0.2, t.size)
    return t, truth, rate, acc


def test_accuracy_per_given_hold():
    t, truth, _, acc = staircase(acc_offset=0.4)
    holds = [Hold(start_s=1.0, end_s=7.0, reference_deg=0.0),
             Hold(start_s=10.0, end_s=15.0, reference_deg=30.0)]  # fmt: skip
    results = hold_accuracy(t, acc, holds)
    assert [r.error_deg for r in results] == [pytest.approx(0.4, abs=0.03)] * 2
    assert results[1].mean_deg == pytest.approx(30.4, abs=0.03)
    assert results[0].std_deg == pytest.approx(0.2 * TRUNCATED_NORMAL_STD, rel=0.1)


def test_holds_are_detected_and_matched_to_references():
    t, truth, rate, acc = staircase(acc_offset=0.4)
    holds = detect_holds(t, rate, acc, references=[0.0, 30.0, 45.0, 60.0, 90.0])
    assert [h.reference_deg for h in holds] == [0.0, 30.0, 45.0, 60.0]
    for hold in holds:  # each found hold lies inside a true hold and covers most of it
        inside = truth[(t >= hold.start_s) & (t <= hold.end_s)]
        assert np.ptp(inside) == 0.0
        assert hold.end_s - hold.start_s > 6.5
    errors = [r.error_deg for r in hold_accuracy(t, acc, holds)]
    np.testing.assert_allclose(errors, 0.4, atol=0.03)


def test_first_order_step_rise_settling_and_lag():
    tau, size = 0.2, 30.0
    t = times(10.0)
    step_at = 4.0
    response = np.where(t < step_at, 0.0, size * (1 - np.exp(-(t - step_at) / tau)))
    ideal = np.where(t < step_at, 0.0, size)
    before, after = Hold(start_s=0.0, end_s=step_at), Hold(start_s=step_at, end_s=10.0)
    result = step_response(t, response, before=before, after=after, reference=ideal)
    assert result.rise_time_s == pytest.approx(tau * math.log(9.0), abs=0.011)
    assert result.settling_time_s == pytest.approx(tau * math.log(size / 0.5), abs=0.011)
    assert result.overshoot_deg == pytest.approx(0.0, abs=1e-5)
    assert result.lag_s == pytest.approx(tau * math.log(2.0), abs=0.011)
    assert (result.initial_deg, result.final_deg) == (0.0, pytest.approx(size, abs=1e-6))


def test_underdamped_step_overshoot():
    zeta, wn, size = 0.5, 10.0, 20.0
    t = times(8.0)
    s = np.clip(t - 2.0, 0.0, None)
    wd = wn * math.sqrt(1 - zeta**2)
    unit = 1 - np.exp(-zeta * wn * s) * (np.cos(wd * s) + zeta / math.sqrt(1 - zeta**2)
                                         * np.sin(wd * s))  # fmt: skip
    angle = 10.0 + size * unit
    result = step_response(t, angle, before=Hold(start_s=0.0, end_s=2.0),
                           after=Hold(start_s=2.0, end_s=8.0))  # fmt: skip
    expected = math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2))  # 16.3 %
    assert result.overshoot_pct == pytest.approx(100 * expected, abs=0.2)
    assert result.overshoot_deg == pytest.approx(size * expected, abs=0.05)
    assert result.settling_time_s is not None and result.settling_time_s > result.rise_time_s


def test_steps_between_consecutive_holds_and_no_step_between_equal_holds():
    t, truth, _, _ = staircase(levels=(0.0, 30.0, 30.0, 45.0))
    holds = [Hold(start_s=0.5, end_s=8.0), Hold(start_s=8.5, end_s=16.0),
             Hold(start_s=17.0, end_s=24.5), Hold(start_s=25.0, end_s=33.0)]  # fmt: skip
    responses = step_responses(t, truth, holds)
    assert [round(r.final_deg - r.initial_deg) for r in responses] == [30, 15]


def test_step_that_never_settles_says_so():
    t = times(6.0)
    angle = np.where(t < 2.0, 0.0, 30.0) + np.where(t > 2.0, np.sin(40 * t), 0.0)
    result = step_response(t, angle, before=Hold(start_s=0.0, end_s=2.0),
                           after=Hold(start_s=2.0, end_s=6.0))  # fmt: skip
    assert result.settling_time_s is None


def test_sine_frequency_amplitude_residual_smoothness():
    rng = np.random.default_rng(5)
    t = times(30.0)
    clean = 5.0 + 25.0 * np.sin(2 * np.pi * 0.7 * t + 0.3)
    fit = periodic_fit(t, clean + rng.normal(0, 0.1, t.size))
    assert fit.kind == "oscillation"
    assert fit.frequency_hz == pytest.approx(0.7, abs=1e-4)
    assert fit.amplitude_deg == pytest.approx(25.0, abs=0.01)
    assert fit.offset_deg == pytest.approx(5.0, abs=0.01)
    assert fit.phase_rad == pytest.approx(0.3, abs=0.005)
    assert fit.rms_residual_deg == pytest.approx(0.1, rel=0.05)
    smooth = periodic_fit(t, clean)
    step = 2 * np.pi * 0.7 / RATE_HZ
    assert smooth.smoothness_deg == pytest.approx(25.0 * step**2 / math.sqrt(2), rel=0.01)
    assert fit.smoothness_deg == pytest.approx(0.1 * math.sqrt(6), rel=0.05)  # noise dominates


def test_continuous_rotation_is_a_rotation_rate():
    t = times(12.0)
    angle = np.mod(-100.0 + 180.0 * t + 180.0, 360.0) - 180.0  # half a turn per second
    fit = periodic_fit(t, angle)
    assert fit.kind == "rotation"
    assert fit.frequency_hz == pytest.approx(0.5, abs=1e-9)
    assert fit.rms_residual_deg < 1e-9


def test_against_truth_error_and_lag():
    t = times(20.0)
    truth = 30.0 * np.sin(2 * np.pi * 0.4 * t)
    delayed = 30.0 * np.sin(2 * np.pi * 0.4 * (t - 0.15)) + 0.5
    result = against_truth(t, delayed, truth)
    assert result.lag_s == pytest.approx(0.15, abs=0.002)
    assert result.mean_error_deg == pytest.approx(0.5, abs=0.01)
    worst = 30.0 * 2 * math.sin(math.pi * 0.4 * 0.15) + 0.5
    assert result.max_abs_error_deg == pytest.approx(worst, abs=0.02)


def test_against_truth_through_180_has_no_wrap_error():
    t = times(10.0)
    turning = 150.0 + 40.0 * t + 10.0 * np.sin(2 * np.pi * 0.5 * t)
    truth = np.mod(turning + 180.0, 360.0) - 180.0
    estimate = np.mod(truth + 0.1 + 180.0, 360.0) - 180.0
    result = against_truth(t, estimate, truth)
    assert result.rmse_deg == pytest.approx(0.1, abs=1e-9)
    assert result.max_abs_error_deg == pytest.approx(0.1, abs=1e-9)
    assert result.lag_s == pytest.approx(0.0, abs=1e-3)
    steady = np.mod(150.0 + 40.0 * t + 180.0, 360.0) - 180.0  # a shift is just an offset here
    assert math.isnan(against_truth(t, steady + 0.1, steady).lag_s)


def test_registry_defaults_and_names():
    assert metric_names(Experiment.STATIC) == ("noise",)
    assert metric_names(Experiment.LONG) == ("noise", "drift")
    assert metric_names(Experiment.WHEEL) == ("periodic", "axis")
    assert metric_names(Experiment.STATIC, ["drift", "truth"]) == ("drift", "truth")
    with pytest.raises(ConfigError, match="Unknown metric 'nosie'"):
        metric_names(Experiment.STATIC, ["nosie"])
    # every experiment's defaults are metrics the registry has
    for experiment in Experiment:
        assert set(metric_names(experiment)) <= set(METRICS)
    with pytest.raises(ConfigError, match="Unknown experiment 'spinning'; choose one of static"):
        Experiment.parse("spinning")


def test_compute_metrics_for_a_long_static_recording():
    rng = np.random.default_rng(6)
    t = times(120.0)
    dt = np.full(t.size, 1.0 / RATE_HZ)
    acc = rng.normal(0, 0.2, t.size)
    rate = 0.01 + rng.normal(0, 0.05, t.size)
    run = kalman_filter(acc, rate, dt)
    gyro_angle = acc[0] + np.concatenate(([0.0], np.cumsum(rate[1:] * dt[1:])))
    inputs = MetricInputs(
        t=t,
        estimates={"acc": acc, "gyro": gyro_angle, "kalman": run.angle[0]},
        noise_windows=dict.fromkeys(
            ("acc", "gyro", "kalman"), t >= t[kalman_convergence(dt).index]
        ),
        kalman_bias_dps=float(run.final_bias[0]),
    )
    results = compute_metrics(metric_names(Experiment.LONG), inputs)
    noise = results["noise"]
    assert noise["kalman"].std_iqr < noise["acc"].std_iqr / 2  # the filter's point
    assert results["drift"].slope_deg_per_min == pytest.approx(0.6, abs=0.1)
    with pytest.raises(TiltlogError, match="The truth metric needs truth"):
        compute_metrics(["truth"], inputs)
