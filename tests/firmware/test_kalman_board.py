"""The on-board Kalman filter against the literal TKJ equations and an independent KF."""

from __future__ import annotations

import math
import struct
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter
from hypothesis import given
from hypothesis import strategies as st

from tests.firmware import streams
from tests.helpers.realclients import run_micropython
from tiltlog.firmware import kalman

FIRMWARE = Path(__file__).resolve().parents[2] / "firmware"

angles = st.floats(-179.9, 179.9)
rates = st.floats(-500.0, 500.0)
dts = st.floats(1e-4, 0.05)
steps = st.lists(st.tuples(angles, rates, dts), min_size=1, max_size=60)
params = st.tuples(st.floats(1e-5, 1.0), st.floats(1e-5, 1.0), st.floats(1e-4, 10.0))


def fold_one_turn(angle):
    """The board's fold of its state, transcribed from the docstring: one turn back into
    [-180, 180) when the updated angle has left it."""
    if angle >= 180.0:
        return angle - 360.0
    if angle < -180.0:
        return angle + 360.0
    return angle


def literal(first_angle, q, inputs, fold=True):
    s = {"angle": first_angle, "bias": 0.0, "P": [[0.0, 0.0], [0.0, 0.0]]}
    s["q_angle"], s["q_bias"], s["r_measure"] = q
    angles = []
    for step in inputs:
        streams.literal_kalman_step(s, *step)  # the library's lines and the innovation wrap
        if fold:  # the fold touches only the angle, which nothing after it in the step reads
            s["angle"] = fold_one_turn(s["angle"])
        angles.append(s["angle"])
    return angles, s


@given(st.floats(-179.9, 179.9), params, steps)
def test_board_filter_is_the_literal_equations_bit_for_bit(first, q, inputs):
    kal = kalman.Kalman(*q)
    kal.reset(first)
    mine = [kal.update(*step) for step in inputs]
    theirs, s = literal(first, q, inputs)
    assert mine == theirs  # same operations in the same order: identical floats
    assert (kal.bias, kal.p00, kal.p01, kal.p10, kal.p11) == (
        s["bias"],
        s["P"][0][0],
        s["P"][0][1],
        s["P"][1][0],
        s["P"][1][1],
    )


def test_defaults_and_reset_are_the_libraries():
    kal = kalman.Kalman()
    assert (kal.q_angle, kal.q_bias, kal.r_measure) == (0.001, 0.003, 0.03)
    kal.update(10.0, 5.0, 0.01)
    kal.reset(42.0)
    assert (kal.angle, kal.bias, kal.p00, kal.p01, kal.p10, kal.p11) == (42.0, 0, 0, 0, 0, 0)


def test_it_is_the_standard_kalman_filter_of_an_angle_and_a_gyro_bias():
    # Independent check of the equations themselves: filterpy's textbook KF with
    # x = [angle, bias], F = [[1, -dt], [0, 1]], B = [dt, 0], Q = diag(Q_angle, Q_bias) * dt.
    rng = np.random.default_rng(7)
    kal = kalman.Kalman()
    kal.reset(3.0)
    kf = KalmanFilter(dim_x=2, dim_z=1, dim_u=1)
    kf.x = np.array([[3.0], [0.0]])
    kf.P = np.zeros((2, 2))
    kf.H = np.array([[1.0, 0.0]])
    kf.R = np.array([[0.03]])
    for _ in range(500):
        dt = float(rng.uniform(0.001, 0.02))
        z = float(rng.normal(3.0, 0.5))
        u = float(rng.normal(0.0, 2.0))
        kf.F = np.array([[1.0, -dt], [0.0, 1.0]])
        kf.B = np.array([[dt], [0.0]])
        kf.Q = np.diag([0.001 * dt, 0.003 * dt])
        kf.predict(u=np.array([[u]]))
        kf.update(np.array([[z]]))
        kal.update(z, u, dt)
        assert kal.angle == pytest.approx(kf.x[0, 0], abs=1e-9)
        assert kal.bias == pytest.approx(kf.x[1, 0], abs=1e-9)


def test_a_measurement_across_180_degrees_is_a_small_step_not_a_turn():
    kal = kalman.Kalman()
    kal.reset(179.0)
    angle = kal.update(-179.0, 0.0, 0.01)  # 2 degrees further on, not 358 back
    assert 179.0 < angle < 181.0
    plain = kalman.Kalman()
    plain.reset(179.0)
    assert plain.update(179.0 + 2.0, 0.0, 0.01) == pytest.approx(angle, abs=1e-12)


def test_in_range_innovations_are_not_touched_by_the_wrap():
    # The wrap only runs for y outside [-180, 180): (y + 180) % 360 - 180 would round a tiny y.
    y = 1e-7
    kal = kalman.Kalman()
    kal.reset(0.0)
    p00 = 0.0 + 0.01 * (0.01 * 0.0 - 0.0 - 0.0 + 0.001)
    k0 = p00 / (p00 + 0.03)
    assert kal.update(y, 0.0, 0.01) == k0 * y
    assert (y + 180.0) % 360.0 - 180.0 != y  # what an unconditional wrap would have used


def wheel_inputs(n, rate_dps=180.0, dt=0.01):
    """A wheel at 30 rpm (180 deg/s) seen as the board sees it: the accelerometer angle in
    [-180, 180) with a little deterministic noise, the gyro rate with a 0.3 deg/s offset.
    Integer arithmetic, then one division and one sum: correctly rounded on every interpreter."""
    steps = []
    for i in range(1, n + 1):
        tenths = (i * round(rate_dps * dt * 10) + 1800 - 1700) % 3600 - 1800  # starts at -170
        steps.append((tenths / 10.0 + ((i * 7919) % 13 - 6) * 0.01, rate_dps + 0.3, dt))
    return steps


def test_the_state_stays_within_one_turn_on_a_long_rotation():
    # Ten minutes of a 30 rpm wheel: the state the library would keep grows to ~108,000 deg.
    inputs = wheel_inputs(60_000)
    kal = kalman.Kalman()
    kal.reset(-170.0)
    folded = [kal.update(*step) for step in inputs]
    unfolded, _ = literal(-170.0, (0.001, 0.003, 0.03), inputs, fold=False)
    assert all(-180.0 <= a < 180.0 for a in folded)
    assert unfolded[-1] > 100_000.0  # the wheel really turned ~300 times
    # Same filter otherwise: the two differ by whole turns, to float64 rounding at 1e5 deg.
    turns = np.round((np.array(unfolded) - np.array(folded)) / 360.0)
    assert turns[-1] == pytest.approx(unfolded[-1] / 360.0, abs=1)
    assert np.abs(np.array(unfolded) - np.array(folded) - 360.0 * turns).max() < 1e-9
    assert set(np.diff(turns)) == {0.0, 1.0}  # one turn at a time, forwards


def test_the_fold_is_exact_and_only_runs_out_of_range():
    kal = kalman.Kalman()
    kal.reset(179.5)
    p00 = 0.01 * 0.001  # after one predict from P = 0 (dt = 0.01, Q_angle = 0.001)
    k0 = p00 / (p00 + 0.03)
    predicted = 179.5 + 0.01 * 90.0
    y = (-179.7 - predicted + 180.0) % 360.0 - 180.0  # a measurement just past +180
    unfolded = predicted + k0 * y
    assert unfolded >= 180.0
    assert kal.update(-179.7, 90.0, 0.01) == unfolded - 360.0  # exactly one turn back
    assert Fraction(unfolded - 360.0) == Fraction(unfolded) - 360  # rounding nothing
    kal.reset(179.5)
    inside = kal.update(179.6, 0.0, 0.01)  # stays below 180: the state is not touched
    assert inside == 179.5 + k0 * (179.6 - 179.5)
    kal.reset(-180.0)  # -180 is in range, +180 is not
    assert kal.update(-180.0, 0.0, 0.01) == -180.0


def test_micropython_runs_the_fold_as_cpython_does():
    # The wasm MicroPython build has 64-bit floats like CPython: the same operations in the
    # same order give the same bits, through many folds.
    n = 3000
    driver = f"""
import struct, kalman
inputs = []
for i in range(1, {n} + 1):
    tenths = (i * 18 + 1800 - 1700) % 3600 - 1800
    inputs.append((tenths / 10.0 + ((i * 7919) % 13 - 6) * 0.01, 180.3, 0.01))
k = kalman.Kalman()
k.reset(-170.0)
out = bytearray()
for a, r, d in inputs:
    out += struct.pack("<d", k.update(a, r, d))
with open("/out.bin", "wb") as f:
    f.write(out)
"""
    result = run_micropython([FIRMWARE / "kalman.py"], driver)
    board = struct.unpack(f"<{n}d", result.out_bytes)
    inputs = wheel_inputs(n)
    kal = kalman.Kalman()
    kal.reset(-170.0)
    assert list(board) == [kal.update(*step) for step in inputs]
    assert min(board) < -179.0 and max(board) > 179.0  # 15 turns: it folded every 2 s
    assert all(-180.0 <= a < 180.0 for a in board)


def settling_inputs(n, dt, f=float):
    """n steps of a slowly tilting board at a fixed dt, as f (float, or numpy.float32)."""
    return [
        (
            f(10.0 * math.sin(i / 300.0) + ((i * 7919) % 13 - 6) * 0.01),
            f(2.0 + (i % 7) * 0.1),
            f(dt),
        )
        for i in range(n)
    ]


@pytest.mark.parametrize("f", [float, np.float32], ids=["float64", "float32"])
def test_the_settled_covariance_is_reused_bit_for_bit(f):
    # At a fixed dt P reaches a fixed point of its own recursion, to the bit (float32 after
    # ~500 steps at 100 Hz, float64 ~1150); from there update() reuses P, K0 and K1. Every
    # angle and the whole state must still be the literal equations', exactly.
    q = (f(0.001), f(0.003), f(0.03))
    inputs = settling_inputs(3000, 0.01, f)
    kal = kalman.Kalman(*q)
    kal.reset(f(1.0))
    mine = [kal.update(*step) for step in inputs]
    assert kal._settled_dt == f(0.01)  # it did settle, so the reuse was exercised
    theirs, s = literal(f(1.0), q, inputs)
    assert mine == theirs
    assert all(type(a) is f for a in mine)
    assert (kal.bias, kal.p00, kal.p01, kal.p10, kal.p11) == (
        s["bias"],
        s["P"][0][0],
        s["P"][0][1],
        s["P"][1][0],
        s["P"][1][1],
    )


def test_a_new_dt_parameter_or_reset_leaves_the_settled_covariance():
    # Each of these changes what P converges to: the filter must compute it again, as the
    # literal equations do from the same state.
    q = (0.001, 0.003, 0.03)
    kal = kalman.Kalman(*q)
    kal.reset(1.0)
    s = {"angle": 1.0, "bias": 0.0, "P": [[0.0, 0.0], [0.0, 0.0]]}
    s["q_angle"], s["q_bias"], s["r_measure"] = q

    def both(inputs):
        for step in inputs:
            mine = kal.update(*step)
            streams.literal_kalman_step(s, *step)
            assert mine == fold_one_turn(s["angle"])
            s["angle"] = mine

    both(settling_inputs(2000, 0.01))
    assert kal._settled_dt == 0.01
    both(settling_inputs(5, 0.0101) + settling_inputs(1500, 0.01))  # another dt, then back
    kal.q_angle = s["q_angle"] = 0.002  # a parameter (CMD_SET_FILTER sets them like this)
    assert kal._settled_dt is None
    both(settling_inputs(2000, 0.01))
    assert kal._settled_dt == 0.01
    kal.reset(5.0)
    assert kal._settled_dt is None and (kal.p00, kal.p11) == (0.0, 0.0)
