"""Simulated hardware below the firmware: MPU6050 physics, scenarios, emulated chip, I2C, clock.

The firmware runs unmodified against these objects: :class:`VirtualClock` stands in for
MicroPython's ``time`` and :class:`EmulatedI2C` for ``machine.I2C``; see docs/simulator.md.
"""

from tiltlog.sim.clock import TICKS_PERIOD, VirtualClock, ticks_add, ticks_diff
from tiltlog.sim.hardware import SimulatedHardware, build_hardware
from tiltlog.sim.i2c_bus import EioSchedule, EmulatedI2C
from tiltlog.sim.mpu6050_emulator import MPU6050_ADDRESS, EmulatedMPU6050
from tiltlog.sim.scenarios import (
    SCENARIO_NAMES,
    Hold,
    Scenario,
    make_scenario,
    scenario_options,
)
from tiltlog.sim.sensor_model import (
    FIRMWARE_DEFAULT_CONFIG,
    ChipConfig,
    MotionTruth,
    SensorModel,
    SensorParams,
    static_acc_angle_std_deg,
)

__all__ = [
    "FIRMWARE_DEFAULT_CONFIG",
    "MPU6050_ADDRESS",
    "SCENARIO_NAMES",
    "TICKS_PERIOD",
    "ChipConfig",
    "EioSchedule",
    "EmulatedI2C",
    "EmulatedMPU6050",
    "Hold",
    "MotionTruth",
    "Scenario",
    "SensorModel",
    "SensorParams",
    "SimulatedHardware",
    "VirtualClock",
    "build_hardware",
    "make_scenario",
    "scenario_options",
    "static_acc_angle_std_deg",
    "ticks_add",
    "ticks_diff",
]
