import struct

import numpy as np
import pytest

from tiltlog.estimation.angles import wrap_deg
from tiltlog.sim import (
    EioSchedule,
    build_hardware,
    make_scenario,
    static_acc_angle_std_deg,
)
from tiltlog.sim.sensor_model import ChipConfig, SensorParams

from .board import ADDR, acc_angle_deg, awake_board, read_samples

GRAVITY = 9.80665


# -- register semantics ------------------------------------------------------------------------


def test_who_am_i_and_power_on_sleep_bit():
    hw = awake_board("static")
    fresh = build_hardware(make_scenario("static"))
    assert fresh.i2c.scan() == [ADDR]
    assert fresh.i2c.readfrom_mem(ADDR, 0x75, 1) == b"\x68"
    assert fresh.i2c.readfrom_mem(ADDR, 0x6B, 1) == b"\x40"
    assert hw.i2c.readfrom_mem(ADDR, 0x6B, 1) == b"\x01"


def test_data_registers_are_zero_and_frozen_while_asleep():
    hw = build_hardware(make_scenario("static"))
    assert hw.i2c.readfrom_mem(ADDR, 0x3B, 14) == bytes(14)
    hw.i2c.writeto_mem(ADDR, 0x6B, b"\x00")
    hw.clock.sleep_ms(5)
    awake = hw.i2c.readfrom_mem(ADDR, 0x3B, 14)
    assert awake != bytes(14)
    hw.i2c.writeto_mem(ADDR, 0x6B, b"\x40")
    frozen = hw.i2c.readfrom_mem(ADDR, 0x3B, 14)
    hw.clock.sleep_ms(50)
    assert hw.i2c.readfrom_mem(ADDR, 0x3B, 14) == frozen
    hw.i2c.writeto_mem(ADDR, 0x6B, b"\x00")
    hw.clock.sleep_ms(5)
    assert hw.i2c.readfrom_mem(ADDR, 0x3B, 14) != frozen


def test_burst_read_auto_increments_through_the_data_registers():
    hw = awake_board("static", {"angle": "30"})
    hw.i2c.writeto_mem(ADDR, 0x6B, b"\x41")  # freeze the data so reads are comparable
    whole = hw.i2c.readfrom_mem(ADDR, 0x3B, 14)
    pieces = b"".join(hw.i2c.readfrom_mem(ADDR, reg, 1) for reg in range(0x3B, 0x49))
    assert whole == pieces
    assert hw.i2c.readfrom_mem(ADDR, 0x41, 4) == whole[6:10]  # TEMP_OUT then GYRO_XOUT
    # A burst that runs from the config registers on keeps incrementing.
    span = hw.i2c.readfrom_mem(ADDR, 0x19, 4)
    assert span == bytes([0, 3, 0, 0])


def test_raw_pointer_write_then_read_matches_readfrom_mem():
    hw = awake_board("static")
    hw.i2c.writeto(ADDR, b"\x75")
    assert hw.i2c.readfrom(ADDR, 1) == b"\x68"


def test_absent_address_is_enodev():
    hw = awake_board("static")
    with pytest.raises(OSError) as err:
        hw.i2c.readfrom_mem(0x69, 0x75, 1)
    assert err.value.args[0] == 19
    assert err.value.errno == 19


def test_device_reset_returns_to_power_on_state():
    hw = awake_board("static", dlpf_cfg=5)
    hw.i2c.writeto_mem(ADDR, 0x6B, b"\x80")
    assert hw.i2c.readfrom_mem(ADDR, 0x6B, 1) == b"\x40"
    assert hw.i2c.readfrom_mem(ADDR, 0x1A, 1) == b"\x00"
    assert hw.chip.asleep


@pytest.mark.parametrize(("afs_sel", "lsb_per_g"), [(0, 16384), (1, 8192), (2, 4096), (3, 2048)])
def test_accel_range_sets_the_scale(afs_sel, lsb_per_g):
    hw = awake_board("static", {"noise": "0"}, accel_fs_sel=afs_sel)
    _, raw = read_samples(hw, 5)
    magnitude = np.linalg.norm(raw[:, 0:3], axis=1) / lsb_per_g
    assert magnitude == pytest.approx(1.0, abs=0.01)


@pytest.mark.parametrize(("fs_sel", "lsb_per_dps"), [(0, 131), (1, 65.5), (2, 32.8), (3, 16.4)])
def test_gyro_range_sets_the_scale(fs_sel, lsb_per_dps):
    # 20 rpm = 120 °/s, inside every range.
    hw = awake_board(
        "wheel", {"rpm": "20", "rest": "0", "spinup": "0.1", "noise": "0"}, gyro_fs_sel=fs_sel
    )
    _, raw = read_samples(hw, 20, start_s=1.0)
    offset_x = SensorParams().gyro_offset_dps[0]
    assert np.mean(raw[:, 4]) / lsb_per_dps - offset_x == pytest.approx(120.0, abs=1.0)


def test_gyro_saturates_at_full_scale():
    hw = awake_board("wheel", {"rpm": "60", "rest": "0", "spinup": "0.1"})  # 360 °/s > 250
    _, raw = read_samples(hw, 20, start_s=1.0)
    assert np.all(raw[:, 4] == 32767)


def test_registers_update_at_the_configured_sample_rate():
    hw = awake_board("static")
    hw.i2c.writeto_mem(ADDR, 0x19, bytes([19]))  # 1 kHz / 20 = 50 Hz
    _, raw = read_samples(hw, 200, period_s=0.001)
    changes = np.count_nonzero(np.any(np.diff(raw, axis=0) != 0, axis=1))
    assert 9 <= changes <= 11  # 0.2 s at 50 Hz


def test_data_ready_is_set_by_a_new_sample_and_cleared_by_reading_it():
    hw = awake_board("static")
    hw.clock.sleep_ms(2)
    assert hw.i2c.readfrom_mem(ADDR, 0x3A, 1)[0] & 1 == 1
    assert hw.i2c.readfrom_mem(ADDR, 0x3A, 1)[0] & 1 == 0
    hw.clock.sleep_ms(1)
    assert hw.i2c.readfrom_mem(ADDR, 0x3A, 1)[0] & 1 == 1


def test_temperature_register_follows_the_datasheet_formula():
    hw = awake_board("static", {"noise": "0"})
    _, raw = read_samples(hw, 3)
    celsius = raw[:, 3] / 340 + 36.53
    assert celsius == pytest.approx(SensorParams().ambient_temp_c, abs=0.05)


# -- the physics, read back through the registers ----------------------------------------------


def test_static_acc_angle_std_matches_the_analytic_value():
    hw = awake_board("static")
    _, raw = read_samples(hw, 3000)  # the study's 100 Hz for 30 s
    expected = static_acc_angle_std_deg(config=ChipConfig(dlpf_cfg=3))
    assert 0.17 <= expected <= 0.19
    assert np.std(acc_angle_deg(raw)) == pytest.approx(expected, rel=0.10)


def test_static_std_follows_the_dlpf_setting():
    hw = awake_board("static", dlpf_cfg=6)
    _, raw = read_samples(hw, 2000, period_s=0.05)
    expected = static_acc_angle_std_deg(config=ChipConfig(dlpf_cfg=6))
    assert np.std(acc_angle_deg(raw)) == pytest.approx(expected, rel=0.10)
    assert expected < static_acc_angle_std_deg(config=ChipConfig(dlpf_cfg=3)) / 2


def test_a_30_degree_hold_reads_back_within_0_3_degrees():
    hw = awake_board("angles")
    hold = hw.scenario.holds[1]
    assert hold.angle_deg == 30.0
    _, raw = read_samples(hw, 900, start_s=hold.start_s + 0.5)
    assert np.mean(acc_angle_deg(raw)) == pytest.approx(30.0, abs=0.3)


def test_gyro_at_rest_shows_the_configured_offset():
    offsets = (3.0, -1.5, 0.5)
    params = SensorParams(gyro_offset_dps=offsets, misalignment_deg=(0.0, 0.0, 0.0))
    hw = awake_board("static", params=params)
    _, raw = read_samples(hw, 1000)
    assert np.mean(raw[:, 4:7], axis=0) / 131.0 == pytest.approx(offsets, abs=0.02)


def test_wheel_at_constant_speed_shows_centripetal_acceleration_toward_the_axle():
    rpm, radius = 45.0, 0.12
    hw = awake_board(
        "wheel",
        {"rpm": str(rpm), "radius": str(radius), "rest": "0", "spinup": "0.5", "noise": "0.3"},
        accel_fs_sel=1,
    )
    times, raw = read_samples(hw, 2000, period_s=0.005, start_s=1.0)
    accel_g = raw[:, 0:3] / 8192.0
    # Compare with the DLPF-delayed angle (first order: time constant 1/(2π·44 Hz)).
    theta = np.radians(hw.scenario.truth(times - 1 / (2 * np.pi * 44)).angle_deg)
    residual = accel_g - np.column_stack([np.zeros_like(theta), np.sin(theta), np.cos(theta)])
    centripetal_g = (rpm * 2 * np.pi / 60) ** 2 * radius / GRAVITY
    assert centripetal_g > 0.2
    assert np.mean(residual[:, 2]) == pytest.approx(-centripetal_g, abs=0.01)
    assert np.mean(residual[:, 1]) == pytest.approx(0.0, abs=0.01)
    # So |a| is 1 g - ω²r at the top of the wheel and 1 g + ω²r at the bottom.
    magnitude = np.linalg.norm(accel_g, axis=1)
    top = np.cos(theta) > 0.98
    bottom = np.cos(theta) < -0.98
    assert np.mean(magnitude[top]) == pytest.approx(1 - centripetal_g, abs=0.015)
    assert np.mean(magnitude[bottom]) == pytest.approx(1 + centripetal_g, abs=0.015)


def test_wheel_angle_passes_plus_minus_180_in_the_acc_angle():
    hw = awake_board("wheel", {"rpm": "10", "radius": "0", "rest": "0", "spinup": "0.2"})
    times, raw = read_samples(hw, 800)
    measured = acc_angle_deg(raw)
    truth = wrap_deg(hw.scenario.truth(times - 0.0036).angle_deg)
    error = wrap_deg(measured - truth)
    assert np.max(np.abs(error)) < 1.5
    jumps = np.diff(measured)
    assert np.any(jumps < -300)  # +180 -> -180: the wrap the firmware must handle
    assert hw.scenario.truth(times[-1]).angle_deg[0] > 360


def test_hand_pushed_wheel_slows_down():
    hw = awake_board("wheel", {"mode": "hand", "rpm": "30", "rest": "1"})
    _, early = read_samples(hw, 50, start_s=2.5)
    _, late = read_samples(hw, 50, start_s=20.0)
    assert np.mean(early[:, 4]) > 2 * np.mean(late[:, 4]) > 0


# -- faults, reproducibility -------------------------------------------------------------------


def test_scheduled_eio_windows_are_injected_and_counted_exactly():
    eio = EioSchedule(windows=((0.100, 0.150), (0.400, 0.4025)))
    hw = awake_board("static", eio=eio)
    buf = bytearray(14)
    failed_at = []
    for _ in range(600):
        hw.clock.advance_ns(1_000_000 - hw.clock.now_ns() % 1_000_000)  # read on each ms
        t = hw.clock.now_s()
        try:
            hw.i2c.readfrom_mem_into(ADDR, 0x3B, buf)
        except OSError as err:
            assert err.args[0] == 5
            failed_at.append(t)
    expected = [t for t in np.arange(1, 601) * 1e-3 if 0.100 <= t < 0.150 or 0.400 <= t < 0.4025]
    assert len(failed_at) == len(expected) == hw.i2c.eio_injected
    assert failed_at == pytest.approx(expected, abs=1e-5)


def test_random_eio_bursts_are_counted_exactly_and_reproducible():
    def run():
        hw = awake_board("static", eio=EioSchedule(bursts_per_s=5.0, burst_s=0.01, seed=7))
        failures = 0
        times = []
        buf = bytearray(14)
        for _ in range(3000):
            times.append(hw.clock.now_s())
            try:
                hw.i2c.readfrom_mem_into(ADDR, 0x3B, buf)
            except OSError:
                failures += 1
            hw.clock.sleep_us(600)
        return hw, failures, times

    hw, failures, times = run()
    in_bursts = sum(any(a <= t < b for a, b in hw.i2c.eio_bursts) for t in times)
    assert failures == hw.i2c.eio_injected == in_bursts > 0
    assert run()[1] == failures


def test_same_seed_same_registers_other_seed_different():
    def registers(seed):
        hw = awake_board("static", {"seed": str(seed)})
        return read_samples(hw, 300)[1]

    assert np.array_equal(registers(3), registers(3))
    assert not np.array_equal(registers(3), registers(4))


def test_config_change_mid_run_keeps_the_signal_continuous():
    hw = awake_board("static", {"angle": "30", "noise": "0"})
    _, before = read_samples(hw, 10)
    hw.i2c.writeto_mem(ADDR, 0x1C, bytes([1 << 3]))  # ±4 g: counts halve
    _, after = read_samples(hw, 10)
    assert np.mean(after[:, 1:3], axis=0) == pytest.approx(
        np.mean(before[:, 1:3], axis=0) / 2, abs=2
    )


def test_fourteen_byte_read_unpacks_to_seven_big_endian_words():
    hw = awake_board("static", {"noise": "0"})
    data = hw.i2c.readfrom_mem(ADDR, 0x3B, 14)
    az = struct.unpack(">h", data[4:6])[0]
    assert az == pytest.approx(16384, abs=200)
