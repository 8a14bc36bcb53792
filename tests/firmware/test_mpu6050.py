"""The MPU6050 register driver against the fake bus."""

from __future__ import annotations

import struct

import pytest

from tests.firmware import fakes
from tiltlog.firmware import mpu6050


def test_probe_names_the_chip():
    assert mpu6050.MPU6050(fakes.FakeMPU6050Bus()).probe() == "MPU6050"


@pytest.mark.parametrize(("ident", "chip"), [(0x70, "MPU6500"), (0x71, "MPU9250")])
def test_register_compatible_chips_are_accepted_by_name(ident, chip):
    sensor = mpu6050.MPU6050(fakes.FakeMPU6050Bus(who_am_i=ident))
    assert sensor.probe() == chip and sensor.who_am_i == ident


def test_a_foreign_chip_is_refused_saying_what_answered():
    with pytest.raises(mpu6050.SensorError, match="answers WHO_AM_I 0x98, not an MPU6050"):
        mpu6050.MPU6050(fakes.FakeMPU6050Bus(who_am_i=0x98)).probe()


def test_no_sensor_is_a_clear_enodev_error():
    with pytest.raises(mpu6050.SensorError, match="no device answers at I2C address 0x68.*ENODEV"):
        mpu6050.MPU6050(fakes.FakeMPU6050Bus(absent=True)).probe()


def test_wrong_address_is_the_same_clear_error():
    with pytest.raises(mpu6050.SensorError, match="address 0x69"):
        mpu6050.MPU6050(fakes.FakeMPU6050Bus(addr=0x68), addr=0x69).probe()


def test_sensor_error_is_an_oserror_so_the_loop_can_catch_bus_trouble_as_one():
    assert issubclass(mpu6050.SensorError, OSError)


@pytest.mark.parametrize(
    ("gyro", "accel", "gyro_reg", "accel_reg"),
    [(250, 2, 0x00, 0x00), (500, 4, 0x08, 0x08), (1000, 8, 0x10, 0x10), (2000, 16, 0x18, 0x18)],
)
def test_configure_wakes_and_sets_the_ranges(gyro, accel, gyro_reg, accel_reg):
    bus = fakes.FakeMPU6050Bus()
    mpu6050.MPU6050(bus).configure(accel, gyro, dlpf_cfg=5, smplrt_div=9)
    assert bus.writes == [
        (0x6B, 0x01),  # awake, clock from the x gyro PLL
        (0x19, 9),
        (0x1A, 5),
        (0x1B, gyro_reg),
        (0x1C, accel_reg),
    ]


def test_sensitivities_follow_the_register_map():
    assert mpu6050.GYRO_LSB_PER_DPS == {250: 131.0, 500: 65.5, 1000: 32.8, 2000: 16.4}
    assert mpu6050.ACCEL_LSB_PER_G == {2: 16384, 4: 8192, 8: 4096, 16: 2048}


@pytest.mark.parametrize(
    "kwargs",
    [
        {"gyro_range_dps": 300},
        {"accel_range_g": 3},
        {"dlpf_cfg": 7},
        {"smplrt_div": 256},
    ],
)
def test_configure_refuses_impossible_settings_before_writing(kwargs):
    bus = fakes.FakeMPU6050Bus()
    with pytest.raises(ValueError):
        mpu6050.MPU6050(bus).configure(**kwargs)
    assert bus.writes == []


def test_configure_notices_a_register_that_does_not_keep_its_value():
    class Forgetful(fakes.FakeMPU6050Bus):
        def writeto_mem(self, addr, reg, buf):
            self.writes.append((reg, buf[0]))

    with pytest.raises(mpu6050.SensorError, match="GYRO_CONFIG"):
        mpu6050.MPU6050(Forgetful()).configure(gyro_range_dps=2000)


def test_read_raw_fills_the_same_buffer_with_the_14_big_endian_bytes():
    bus = fakes.FakeMPU6050Bus()
    sensor = mpu6050.MPU6050(bus)
    first = sensor.read_raw()
    assert struct.unpack(">7h", first) == fakes.raw_values(0)
    second = sensor.read_raw()
    assert second is first  # preallocated, never a new buffer per read
    assert struct.unpack(">7h", second) == fakes.raw_values(1)


def test_read_raw_passes_eio_up_unchanged():
    sensor = mpu6050.MPU6050(fakes.FakeMPU6050Bus(fail_reads={0}))
    with pytest.raises(OSError) as info:
        sensor.read_raw()
    assert info.value.args[0] == fakes.EIO
