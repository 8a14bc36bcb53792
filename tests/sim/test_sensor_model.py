import math

import numpy as np
import pytest

from tiltlog.sim.lowpass import first_order_lowpass, lowpass_coefficient
from tiltlog.sim.scenarios import SegmentMotion, make_scenario
from tiltlog.sim.sensor_model import (
    ChipConfig,
    SensorModel,
    SensorParams,
    register_counts,
    static_acc_angle_std_deg,
)

QUIET = SensorParams(
    noise_scale=0.0,
    accel_offset_g=(0.0, 0.0, 0.0),
    misalignment_deg=(0.0, 0.0, 0.0),
    gyro_bias_walk_dps_per_sqrt_s=0.0,
)


def test_block_lowpass_equals_the_sample_by_sample_recursion():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(333, 3))
    a = np.array([0.3, 0.02, 1.0])
    y0 = np.array([1.0, -1.0, 0.5])
    expected, state = np.empty_like(x), y0.copy()
    for i, row in enumerate(x):
        state = state + a * (row - state)
        expected[i] = state
    assert np.allclose(first_order_lowpass(x, a, y0), expected, atol=1e-12)


def test_lowpass_has_its_cutoff_at_minus_3_db():
    rate, cutoff = 1000.0, 44.0
    a = lowpass_coefficient(cutoff, rate)
    z = np.exp(-2j * np.pi * cutoff / rate)
    gain = abs(a / (1 - (1 - a) * z))
    assert 20 * np.log10(gain) == pytest.approx(-3.0, abs=0.3)


def test_analytic_std_reproduces_the_study_at_dlpf_3():
    # Study: 0.192° (Exp 1) and 0.172° (Exp 2), IQR-trimmed; the model at DLPF_CFG 3 sits there.
    assert 0.17 <= static_acc_angle_std_deg(config=ChipConfig(dlpf_cfg=3)) <= 0.19
    assert static_acc_angle_std_deg(config=ChipConfig(dlpf_cfg=0)) > 0.4


def test_analytic_std_scales_with_noise_and_knows_quantisation():
    base = static_acc_angle_std_deg(SensorParams())
    assert static_acc_angle_std_deg(SensorParams(noise_scale=2.0)) == pytest.approx(
        2 * base, rel=0.01
    )
    silent = static_acc_angle_std_deg(
        SensorParams(noise_scale=0.0), config=ChipConfig(dlpf_cfg=3, accel_fs_sel=3)
    )
    assert silent == pytest.approx(math.degrees(1 / 2048 / math.sqrt(12)), rel=0.01)


def test_generated_accel_noise_matches_the_analytic_std_at_45_degrees():
    motion = SegmentMotion([make_scenario("static", {"angle": "45"}).holds[0]])
    model = SensorModel(motion, seed=1)
    block = model.generate(0.0, 20_000, ChipConfig(dlpf_cfg=3), None)
    angle = np.degrees(np.arctan2(block.values[:, 1], block.values[:, 2]))
    expected = static_acc_angle_std_deg(config=ChipConfig(dlpf_cfg=3), angle_deg=45.0)
    assert np.std(angle) == pytest.approx(expected, rel=0.05)


def test_gyro_noise_density_sets_the_gyro_std():
    model = SensorModel(
        make_scenario("static").truth, SensorParams(gyro_bias_walk_dps_per_sqrt_s=0.0), seed=2
    )
    config = ChipConfig(dlpf_cfg=2)
    block = model.generate(0.0, 20_000, config, None)
    a = lowpass_coefficient(config.gyro_bandwidth_hz, 1000)
    expected = 0.005 * math.sqrt(500 * a / (2 - a))
    assert np.std(block.values[:, 4]) == pytest.approx(expected, rel=0.05)


def test_misalignment_about_x_adds_to_the_tilt():
    params = SensorParams(
        noise_scale=0.0, accel_offset_g=(0.0, 0.0, 0.0), misalignment_deg=(0.4, 0.0, 0.0)
    )
    model = SensorModel(make_scenario("static", {"angle": "30"}).truth, params)
    ideal = model.ideal(np.array([1.0]))
    assert math.degrees(math.atan2(ideal[0, 1], ideal[0, 2])) == pytest.approx(30.4, abs=1e-9)


def test_tangential_and_centripetal_terms_follow_the_geometry():
    wheel = make_scenario("wheel", {"rpm": "60", "radius": "0.2", "rest": "0", "spinup": "1"})
    model = SensorModel(wheel.truth, QUIET)
    t = np.array([0.5])  # spinning up: α = 360 °/s²
    truth = wheel.truth(t)
    ideal = model.ideal(t)[0]
    theta, omega = np.radians(truth.angle_deg[0]), np.radians(truth.rate_dps[0])
    alpha = np.radians(truth.accel_dps2[0])
    g = QUIET.gravity_mps2
    assert ideal[1] == pytest.approx(np.sin(theta) - alpha * 0.2 / g)
    assert ideal[2] == pytest.approx(np.cos(theta) - omega**2 * 0.2 / g)
    assert ideal[4] == pytest.approx(truth.rate_dps[0] + QUIET.gyro_offset_dps[0])


def test_quantisation_saturates_at_the_int16_limits():
    values = np.array([[3.0, -3.0, 1.0, 25.0, 300.0, -300.0, 0.0]])
    counts = register_counts(values, ChipConfig())
    assert list(counts[0]) == [32767, -32768, 16384, round((25 - 36.53) * 340), 32767, -32768, 0]


def test_filter_state_carries_across_blocks():
    steps = make_scenario("steps", {"angles": "0,60", "move": "0.01", "hold": "0.1"})
    config = ChipConfig(dlpf_cfg=6)  # 5 Hz: slow enough to see the carry
    whole = SensorModel(steps.truth, QUIET).generate(0.0, 400, config, None).values
    model = SensorModel(steps.truth, QUIET)
    first = model.generate(0.0, 150, config, None)
    second = model.generate(0.15, 250, config, first.end_state)
    assert np.allclose(np.vstack([first.values, second.values]), whole, atol=1e-9)


def test_temperature_warms_up_and_moves_the_gyro_offset():
    params = SensorParams(
        noise_scale=0.0, gyro_bias_walk_dps_per_sqrt_s=0.0, misalignment_deg=(0.0, 0.0, 0.0)
    )
    model = SensorModel(make_scenario("long").truth, params)
    start, later = model.ideal(np.array([0.0, 600.0]))
    assert start[3] == pytest.approx(params.ambient_temp_c)
    assert later[3] > start[3] + 1.0
    rise = later[3] - start[3]
    assert later[4] - start[4] == pytest.approx(rise * params.gyro_offset_tempco_dps_per_c)


def test_gyro_bias_walk_wanders_at_its_documented_rate():
    params = SensorParams(noise_scale=0.0, gyro_offset_tempco_dps_per_c=0.0)
    finals = []
    for seed in range(40):
        model = SensorModel(make_scenario("long").truth, params, seed=seed)
        block = model.generate(0.0, 100, ChipConfig(dlpf_cfg=3, smplrt_div=99), None)
        finals.append(block.gyro_walk_dps[-1, 0])
    expected = params.gyro_bias_walk_dps_per_sqrt_s * math.sqrt(10.0)
    assert np.std(finals) == pytest.approx(expected, rel=0.35)
