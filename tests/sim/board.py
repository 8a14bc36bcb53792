"""Helpers shared by the simulator tests: wake the emulated chip and read it like a driver."""

from __future__ import annotations

import struct

import numpy as np

from tiltlog.sim import SimulatedHardware, build_hardware, make_scenario

ADDR = 0x68


def awake_board(
    name: str,
    options: dict[str, str] | None = None,
    *,
    dlpf_cfg: int = 3,
    gyro_fs_sel: int = 0,
    accel_fs_sel: int = 0,
    **hardware,
) -> SimulatedHardware:
    """A board for scenario ``name``, woken and configured the way the firmware does it."""
    hw = build_hardware(make_scenario(name, options), **hardware)
    hw.i2c.writeto_mem(ADDR, 0x6B, b"\x01")
    hw.i2c.writeto_mem(ADDR, 0x1A, bytes([dlpf_cfg]))
    hw.i2c.writeto_mem(ADDR, 0x1B, bytes([gyro_fs_sel << 3]))
    hw.i2c.writeto_mem(ADDR, 0x1C, bytes([accel_fs_sel << 3]))
    return hw


def read_samples(
    hw: SimulatedHardware, count: int, *, period_s: float = 0.01, start_s: float | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Burst-read the 14 data bytes ``count`` times, ``period_s`` apart in virtual time.

    Returns (times of the reads in s, raw int16 counts of shape (count, 7)).
    """
    if start_s is not None:
        hw.clock.advance_ns(round(start_s * 1e9) - hw.clock.now_ns())
    buf = bytearray(14)
    times = np.empty(count)
    raw = np.empty((count, 7))
    for i in range(count):
        next_ns = hw.clock.now_ns() + round(period_s * 1e9)
        times[i] = hw.clock.now_s()
        hw.i2c.readfrom_mem_into(ADDR, 0x3B, buf)
        raw[i] = struct.unpack(">7h", buf)
        hw.clock.advance_ns(next_ns - hw.clock.now_ns())
    return times, raw


def acc_angle_deg(raw: np.ndarray) -> np.ndarray:
    return np.degrees(np.arctan2(raw[:, 1], raw[:, 2]))
