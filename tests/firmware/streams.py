"""Host-side readers for the firmware tests: strict frame splitting and a reference replay."""

from __future__ import annotations

import math
import struct

from tiltlog.firmware import binary_protocol as bp

RESETTING_COMMANDS = (bp.CMD_START, bp.CMD_SET_RATE, bp.CMD_SET_FILTER, bp.CMD_CALIBRATE)


def split_frames(out: bytes) -> list[tuple[int, int, bytes]]:
    """Every frame in out as (type, seq, payload); fails if any byte is not in a valid frame."""
    frames = []
    i = 0
    while i < len(out):
        n = bp.check_frame(out, i, len(out))
        assert n > 0, f"no valid frame at byte {i} of {len(out)}: {out[i : i + 16].hex()}"
        ftype, seq, plen = bp.frame_header(out, i)
        frames.append((ftype, seq, bytes(out[i + bp.HEADER_SIZE : i + bp.HEADER_SIZE + plen])))
        i += n
    return frames


def of_type(frames, ftype):
    return [f for f in frames if f[0] == ftype]


def f32(x: float) -> float:
    return struct.unpack("<f", struct.pack("<f", x))[0]


def literal_kalman_step(s: dict, new_angle: float, new_rate: float, dt: float) -> float:
    """The brief's equations, transcribed independently of firmware/kalman.py (P as a matrix)."""
    P = s["P"]
    rate = new_rate - s["bias"]
    s["angle"] += dt * rate
    P[0][0] += dt * (dt * P[1][1] - P[0][1] - P[1][0] + s["q_angle"])
    P[0][1] -= dt * P[1][1]
    P[1][0] -= dt * P[1][1]
    P[1][1] += s["q_bias"] * dt
    S = P[0][0] + s["r_measure"]
    K0 = P[0][0] / S
    K1 = P[1][0] / S
    y = new_angle - s["angle"]
    if not -180.0 <= y < 180.0:
        y = (y + 180.0) % 360.0 - 180.0
    s["angle"] += K0 * y
    s["bias"] += K1 * y
    P00_old = P[0][0]
    P01_old = P[0][1]
    P[0][0] -= K0 * P00_old
    P[0][1] -= K0 * P01_old
    P[1][0] -= K1 * P00_old
    P[1][1] -= K1 * P01_old
    return s["angle"]


def replay_angles(frames) -> list[tuple[float, float]]:
    """(board angle, replayed angle as f32) for every SAMPLE, recomputed from the stream alone.

    Parameters come from the latest HELLO; the filter restarts at the sample after the ACK of
    START, SET_RATE, SET_FILTER or CALIBRATE (firmware/README.md, "On-board filter").
    """
    hello = None
    state = None
    prev_t = None
    pairs = []
    for ftype, _seq, payload in frames:
        if ftype == bp.HELLO:
            hello = bp.unpack_hello(payload)
        elif ftype == bp.ACK and struct.unpack_from(bp.ACK_FMT, payload)[0] in RESETTING_COMMANDS:
            state = None
        elif ftype == bp.SAMPLE:
            t_us, raw, angle = bp.unpack_sample(payload)
            h = hello
            acc = math.degrees(math.atan2(raw[h["acc_num_axis"]], raw[h["acc_den_axis"]]))
            bias = h[("gyro_bias_x", "gyro_bias_y", "gyro_bias_z")[h["gyro_axis"]]]
            rate = h["gyro_sign"] * (raw[4 + h["gyro_axis"]] - bias) / h["gyro_lsb_per_dps"]
            if state is None:
                state = {
                    "angle": acc,
                    "bias": 0.0,
                    "P": [[0.0, 0.0], [0.0, 0.0]],
                    "q_angle": h["q_angle"],
                    "q_bias": h["q_bias"],
                    "r_measure": h["r_measure"],
                }
                mine = acc
            else:
                dt = ((t_us - prev_t) % h["ticks_period"]) / 1e6
                mine = literal_kalman_step(state, acc, rate, dt)
            prev_t = t_us
            pairs.append((angle, f32(mine)))
    return pairs
