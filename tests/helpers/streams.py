"""Byte streams a board would send, built with the protocol's own encoder (no simulator)."""

from __future__ import annotations

import math
import struct

from tiltlog.firmware import binary_protocol as bp

HELLO = {
    "protocol_version": bp.PROTOCOL_VERSION,
    "fw_major": 0,
    "fw_minor": 1,
    "fw_patch": 0,
    "uid": b"\x01\x02\x03\x04\x05\x06\x07\x08",
    "sample_rate_hz": 100,
    "accel_range_g": 2,
    "gyro_range_dps": 250,
    "dlpf_cfg": 3,
    "accel_lsb_per_g": 16384,
    "gyro_lsb_per_dps": 131.0,
    "acc_num_axis": 1,
    "acc_den_axis": 2,
    "gyro_axis": 0,
    "gyro_sign": 1,
    "gyro_bias_x": 12.5,
    "gyro_bias_y": -3.0,
    "gyro_bias_z": 1.0,
    "q_angle": 0.001,
    "q_bias": 0.003,
    "r_measure": 0.03,
    "ticks_period": 1 << 30,
}


def raw_for(angle_deg: float, rate_counts: int = 0, k: int = 0) -> bytes:
    """14 register bytes of a board resting at angle_deg (about x), with a small wobble."""
    a = math.radians(angle_deg)
    ay, az = round(16384 * math.sin(a)) + (k % 5) - 2, round(16384 * math.cos(a))
    return struct.pack(bp.RAW_FMT, 10, ay, az, -1200, 12 + rate_counts, -3, 1)


def board_stream(
    n: int,
    *,
    rate_hz: int = 100,
    start_us: int = 1000,
    truth: bool = False,
    angle_deg: float = 30.0,
    text: bool = True,
) -> tuple[bytes, list[tuple]]:
    """HELLO, then n samples (+ a STATUS each second, a LOG, REPL text); and what was sent."""
    enc = bp.Encoder()
    out = bytearray()
    if text:
        out += b"MicroPython v1.27.0 on 2026-01-01; Raspberry Pi Pico with RP2040\r\n"
    out += enc.hello(HELLO)
    sent = []
    period = 1_000_000 // rate_hz
    for k in range(n):
        t = (start_us + k * period) % (1 << 30)
        raw = raw_for(angle_deg, k=k)
        seq = enc.seq
        out += enc.sample(t, raw, angle_deg + 0.01 * (k % 3))
        sent.append((seq, t, raw))
        if truth:
            out += enc.truth(seq, t, angle_deg, 0.0)
        if k % rate_hz == rate_hz - 1:
            out += enc.status(
                {
                    "t_us": t,
                    "uptime_ms": k * 10,
                    "samples": k + 1,
                    "overruns": 0,
                    "i2c_errors": 0,
                    "dropped": 0,
                    "loop_max_us": 150,
                }
            )
        if k == n // 2:
            out += enc.log(bp.LOG_WARNING, "i2c: EIO (errno 5), sample dropped")
    return bytes(out), sent
