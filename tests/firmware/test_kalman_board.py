"""The on-board Kalman filter against the literal TKJ equations and an independent KF."""

from __future__ import annotations

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter
from hypothesis import given
from hypothesis import strategies as st

from tests.firmware import streams
from tiltlog.firmware import kalman

angles = st.floats(-179.9, 179.9)
rates = st.floats(-500.0, 500.0)
dts = st.floats(1e-4, 0.05)
steps = st.lists(st.tuples(angles, rates, dts), min_size=1, max_size=60)
params = st.tuples(st.floats(1e-5, 1.0), st.floats(1e-5, 1.0), st.floats(1e-4, 10.0))


def literal(first_angle, q, inputs):
    s = {"angle": first_angle, "bias": 0.0, "P": [[0.0, 0.0], [0.0, 0.0]]}
    s["q_angle"], s["q_bias"], s["r_measure"] = q
    return [streams.literal_kalman_step(s, *step) for step in inputs], s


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
