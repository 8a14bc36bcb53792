import math

import numpy as np
import pytest

from tiltlog.sim.hand import (
    HandMotion,
    Move,
    carry_acceleration,
    jolt_impulse_mps,
    landing_jolt,
)
from tiltlog.sim.scenarios import Hold, SegmentMotion

MOVE = Move(start_s=1.0, length_s=0.15)
T = np.linspace(0.0, 2.0, 2_000_001)
DT = T[1] - T[0]


def test_carry_moves_the_board_its_distance_and_stops():
    accel = carry_acceleration(T, MOVE, 0.05)
    speed = np.cumsum(accel) * DT
    distance = np.cumsum(speed) * DT
    assert distance[-1] == pytest.approx(0.05, rel=1e-4)
    assert abs(speed[-1]) < 1e-6  # at rest at both ends
    assert np.all(accel[(T < 1.0) | (T > 1.15)] == 0.0)
    assert np.max(accel) == pytest.approx(10 / math.sqrt(3) * 0.05 / 0.15**2, rel=1e-6)


def test_jolt_peaks_at_its_size_rings_down_and_brings_its_impulse():
    jolt = landing_jolt(T, 1.15, 2.0, 0.02)
    assert np.max(jolt) == pytest.approx(2.0, rel=1e-6)
    assert np.all(jolt[T <= 1.15] == 0.0) and np.all(jolt[T > 1.15 + 6 * 0.02] == 0.0)
    assert np.min(jolt) < 0  # the contact rebounds
    impulse = np.sum(jolt) * DT * 9.80665
    assert impulse == pytest.approx(jolt_impulse_mps(2.0, 0.02), rel=5e-3)  # less the cut-off
    assert 0.1 < impulse < 0.3  # m/s: a board set down briskly, not thrown


def test_no_carry_and_no_jolt_is_the_rotation_itself():
    rotation = SegmentMotion([Hold(0, 1, 0.0), Hold(1.15, 2, 30.0)])
    truth = HandMotion(rotation, [MOVE])(T[::1000])
    plain = rotation(T[::1000])
    assert truth is not plain
    for a, b in zip(truth, plain, strict=True):
        assert np.array_equal(a, b)


def _acc_angle(truth):
    """atan2(a_y, a_z) of the board-frame specific force (tiltlog.sim.sensor_model.ideal)."""
    theta = np.radians(truth.angle_deg)
    h, v = np.asarray(truth.linear_h_g), 1.0 + np.asarray(truth.linear_v_g)
    ay = h * np.cos(theta) + v * np.sin(theta)
    az = v * np.cos(theta) - h * np.sin(theta)
    return np.degrees(np.arctan2(ay, az))


def test_the_hand_leaves_the_angle_alone_but_not_the_accelerometer():
    rotation = SegmentMotion([Hold(0, 1, 0.0), Hold(1.15, 2, 30.0)])
    t = T[::100]
    hand = HandMotion(rotation, [MOVE], carry_m=0.05, jolt_g=2.0)(t)
    assert np.array_equal(hand.angle_deg, rotation(t).angle_deg)
    assert np.array_equal(hand.rate_dps, rotation(t).rate_dps)
    # A carry turns gravity's reading by atan(a_h), whatever the tilt.
    during = (t > 1.0) & (t < 1.15)
    carry = HandMotion(rotation, [MOVE], carry_m=0.05)(t)
    error = _acc_angle(carry)[during] - carry.angle_deg[during]
    expected = np.degrees(np.arctan(np.asarray(carry.linear_h_g)[during]))
    assert np.allclose(error, expected, atol=1e-9)
    assert np.max(np.abs(error)) > 45  # 1.3 g sideways at its peak
    # The jolt pushes along the board's normal: the board's y axis feels nothing of it.
    jolt = HandMotion(rotation, [MOVE], jolt_g=2.0)(t)
    theta = np.radians(jolt.angle_deg)
    along_y = jolt.linear_h_g * np.cos(theta) + jolt.linear_v_g * np.sin(theta)
    normal = -jolt.linear_h_g * np.sin(theta) + jolt.linear_v_g * np.cos(theta)
    assert np.allclose(along_y, 0.0, atol=1e-12)
    assert np.max(normal) == pytest.approx(2.0, rel=1e-2)
