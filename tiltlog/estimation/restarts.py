"""The Kalman estimate as if the filter were started afresh at the first sample of each hold.

The study ran its program anew at each angle of Experiment 3 (paper.md 5.3.2: "overcalibration
at each individual angle, which is not accounted for while outliers were discarded"), so its
filter started over at every hold and only the Tukey rule took the start-up out of each hold's
mean. A continuous replay runs the filter once per boot and cannot show that; this module makes
the restarted series with the one kernel there is (tiltlog.kalman.kalman_filter), run on each
segment's slice, so a sweep restarts all its configurations in one pass per segment.

Where a fresh filter starts matters, and the study's code is not available:

- ``START_ZERO``: the TKJ library's constructor, angle 0, bias 0, P = 0. The first sample of the
  segment is then an update from that state (a sample before it, at angle 0, only initialises
  the kernel), as a fresh ``Kalman`` object's first ``getAngle`` call is.
- ``START_ACC``: the firmware's ``reset(angle)`` (firmware/kalman.py), angle = the segment's
  first accelerometer angle, bias 0, P = 0: the kernel's own start.

Conventions are tiltlog.kalman's (degrees, °/s, ``dt[i]`` the interval ending at sample i). A
segment is a half-open index range [lo, hi); the first update of a START_ZERO segment takes the
interval of its first pair of samples (``dt[lo]`` may reach back before the restart, across a
boot, or be 0 at the recording's first sample). Outside every segment the series is NaN.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from tiltlog.errors import ConfigError, DataError
from tiltlog.kalman import KalmanConfig, Precision, kalman_filter

START_ZERO = "zero"  # TKJ constructor: angle 0, bias 0, P = 0
START_ACC = "acc"  # firmware reset(first accelerometer angle)
STARTS = (START_ZERO, START_ACC)


def restarted_kalman(
    acc_angle: np.ndarray,
    gyro_rate: np.ndarray,
    dt: np.ndarray,
    configs: KalmanConfig | Sequence[KalmanConfig],
    segments: Sequence[tuple[int, int]],
    *,
    start: str = START_ZERO,
    precision: Precision = "float64",
) -> np.ndarray:
    """(k, n) float64 angles, C-contiguous: each configuration's filter started afresh at the
    first sample of each segment and run to its end; NaN outside the segments.

    The innovation wrap is on, as on the board; the output within a segment is the kernel's
    folded angle in [-180, 180)."""
    if start not in STARTS:
        raise ConfigError(f"A restarted filter starts at {' or '.join(STARTS)}, not {start!r}.")
    configs = (configs,) if isinstance(configs, KalmanConfig) else tuple(configs)
    acc = np.asarray(acc_angle, dtype=np.float64)
    rate = np.asarray(gyro_rate, dtype=np.float64)
    steps = np.asarray(dt, dtype=np.float64)
    n = acc.shape[0]
    if not (acc.ndim == 1 and acc.shape == rate.shape == steps.shape):
        raise DataError("The acc angle, gyro rate and dt must be 1-D series of one length.")
    out = np.full((len(configs), n), np.nan)
    previous = 0
    for lo, hi in segments:
        if not (previous <= lo < hi <= n):
            raise DataError(
                f"Segments must be sorted, disjoint, non-empty index ranges within {n} samples, "
                f"not [{lo}, {hi})."
            )
        previous = hi
        part = slice(lo, hi)
        if start == START_ACC:
            result = kalman_filter(acc[part], rate[part], steps[part], configs,
                                   precision=precision)  # fmt: skip
            out[:, part] = result.angle
            continue
        # a sample at angle 0 before the segment only initialises the kernel; the segment's
        # first sample is then the first update from angle 0, bias 0, P = 0
        first_dt = steps[lo + 1] if hi - lo > 1 else steps[lo]
        result = kalman_filter(
            np.concatenate(([0.0], acc[part])),
            np.concatenate(([0.0], rate[part])),
            np.concatenate(([0.0, first_dt], steps[lo + 1 : hi])),
            configs,
            precision=precision,
        )
        out[:, part] = result.angle[:, 1:]
    return out


def segments_within(
    ranges: Sequence[tuple[int, int]], boundaries: Sequence[int]
) -> list[tuple[int, int]]:
    """``ranges`` cut at each boundary index inside them (a board's boot starts there, and the
    filter with it): the segments a restarted filter runs over."""
    cuts = sorted(set(int(b) for b in boundaries))
    out = []
    for lo, hi in ranges:
        edges = [lo, *(c for c in cuts if lo < c < hi), hi]
        out.extend((a, b) for a, b in zip(edges, edges[1:]) if b > a)
    return out
