"""The filter restarted at each hold, against the board's own Kalman class run by hand on each
segment's slice (firmware/kalman.py: its constructor is the TKJ library's start, angle 0, bias 0,
P = 0; its reset(angle) the firmware's start at the first accelerometer angle)."""

from __future__ import annotations

import numpy as np
import pytest

from tiltlog.errors import ConfigError, DataError
from tiltlog.estimation.restarts import (
    START_ACC,
    START_ZERO,
    restarted_kalman,
    segments_within,
)
from tiltlog.firmware import kalman as firmware_kalman
from tiltlog.kalman import KalmanConfig, kalman_filter

CONFIG = KalmanConfig()
OTHER = KalmanConfig(q_angle=0.004, q_bias=0.0005, r_measure=0.1)


def holds_recording(seed: int = 3):
    """Four 5 s holds at 0, 30, 45, 60° with 1 s moves between them, 100 Hz with jitter: the
    accelerometer angle noisy around the truth, the gyro rate the truth's plus an offset."""
    rng = np.random.default_rng(seed)
    levels = [0.0, 30.0, 45.0, 60.0]
    truth = []
    for a, b in zip(levels, levels[1:] + [None]):
        truth += [a] * 500
        if b is not None:
            truth += list(np.linspace(a, b, 100, endpoint=False))
    truth = np.array(truth)
    dt = 0.01 + rng.uniform(-5e-4, 5e-4, truth.size)
    dt[0] = 0.0
    rate = np.gradient(truth) / 0.01 + 0.4 + rng.normal(0, 0.05, truth.size)
    acc = truth + rng.normal(0, 0.2, truth.size)
    holds = [(600 * i, 600 * i + 500) for i in range(4)]
    return acc, rate, dt, holds


def by_hand(acc, rate, dt, config, lo, hi, start):
    """The firmware's class over samples lo..hi-1: a fresh object (angle 0, P = 0) whose first
    update is sample lo with the interval of the segment's first pair, or reset to acc[lo]."""
    board = firmware_kalman.Kalman(config.q_angle, config.q_bias, config.r_measure)
    if start == START_ACC:
        board.reset(float(acc[lo]))
        return [board.angle] + [board.update(float(acc[i]), float(rate[i]), float(dt[i]))
                                for i in range(lo + 1, hi)]  # fmt: skip
    steps = [float(dt[lo + 1])] + [float(dt[i]) for i in range(lo + 1, hi)]
    return [board.update(float(acc[i]), float(rate[i]), d) for i, d in zip(range(lo, hi), steps)]


@pytest.mark.parametrize("start", [START_ZERO, START_ACC])
def test_each_hold_is_the_board_filter_started_afresh_there(start):
    acc, rate, dt, holds = holds_recording()
    rows = restarted_kalman(acc, rate, dt, (CONFIG, OTHER), holds, start=start)
    assert rows.shape == (2, acc.size) and rows.flags.c_contiguous
    inside = np.zeros(acc.size, dtype=bool)
    for lo, hi in holds:
        inside[lo:hi] = True
        for row, config in zip(rows, (CONFIG, OTHER)):
            np.testing.assert_allclose(row[lo:hi], by_hand(acc, rate, dt, config, lo, hi, start),
                                       rtol=0, atol=1e-9)  # fmt: skip
    assert np.all(np.isnan(rows[:, ~inside])) and np.all(np.isfinite(rows[:, inside]))


def test_the_two_starts_differ_by_a_start_up_that_grows_with_the_angle():
    acc, rate, dt, holds = holds_recording()
    zero = restarted_kalman(acc, rate, dt, CONFIG, holds, start=START_ZERO)[0]
    at_acc = restarted_kalman(acc, rate, dt, CONFIG, holds, start=START_ACC)[0]
    # from angle 0 the estimate begins near 0 and has to travel to the hold's angle ...
    firsts = [zero[lo] for lo, _ in holds]
    assert max(abs(a) for a in firsts) < 0.5  # one step of the rate, a 3e-4 gain on the rest
    assert [round(at_acc[lo]) for lo, _ in holds] == [0, 30, 45, 60]
    # ... and the first second's departure from the firmware's start grows with that angle
    gaps = [np.max(np.abs(zero[lo : lo + 100] - at_acc[lo : lo + 100])) for lo, _ in holds]
    assert gaps == sorted(gaps) and gaps[-1] > 40.0


def test_one_segment_over_everything_is_the_continuous_filter():
    acc, rate, dt, _ = holds_recording()
    whole = restarted_kalman(acc, rate, dt, CONFIG, [(0, acc.size)], start=START_ACC)
    np.testing.assert_array_equal(whole, kalman_filter(acc, rate, dt, CONFIG).angle)


def test_a_segment_at_the_recordings_first_sample_steps_with_the_next_interval():
    acc, rate, dt, _ = holds_recording()
    assert dt[0] == 0.0  # the first sample has no interval of its own
    row = restarted_kalman(acc, rate, dt, CONFIG, [(0, 50)], start=START_ZERO)[0]
    np.testing.assert_allclose(row[:50], by_hand(acc, rate, dt, CONFIG, 0, 50, START_ZERO),
                               rtol=0, atol=1e-9)  # fmt: skip


def test_segments_are_cut_where_a_boot_starts():
    assert segments_within([(0, 10), (20, 30)], [0, 25, 5, 40]) == [(0, 5), (5, 10), (20, 25),
                                                                   (25, 30)]  # fmt: skip
    assert segments_within([(3, 8)], []) == [(3, 8)]


def test_bad_requests_are_one_sentence():
    acc, rate, dt, _ = holds_recording()
    with pytest.raises(ConfigError, match="starts at zero or acc"):
        restarted_kalman(acc, rate, dt, CONFIG, [(0, 10)], start="board")
    for segments in ([(10, 5)], [(0, 10), (5, 20)], [(0, acc.size + 1)]):
        with pytest.raises(DataError, match="sorted, disjoint, non-empty"):
            restarted_kalman(acc, rate, dt, CONFIG, segments)
    with pytest.raises(DataError, match="one length"):
        restarted_kalman(acc, rate[:-1], dt, CONFIG, [(0, 10)])
