"""Where a recording's holds (stretches at a known reference angle) come from.

One rule for everything that scores accuracy or exports a reference column (replay, tune,
export): reference-angle markers set while recording come first (each holds until the next);
without them, a simulated recording knows its holds exactly — its ground truth stands still at
the reference angle — so they are read from the truth, on the device clock the samples use.
Without either, metrics detect still stretches themselves.
"""

from __future__ import annotations

import numpy as np

from tiltlog.metrics.holds import Hold

MIN_HOLD_S = 1.0  # shorter still stretches of the truth are pauses in a motion, not holds


def holds_from_truth(t: np.ndarray, truth: np.ndarray, *, min_s: float = MIN_HOLD_S) -> tuple:
    """Runs where the true angle does not change at all, at least min_s long."""
    truth = np.asarray(truth, dtype=np.float64)
    if len(truth) < 2:
        return ()
    still = np.diff(truth) == 0  # NaN (no truth) compares unequal: never part of a hold
    edges = np.flatnonzero(np.diff(np.concatenate(([0], still.astype(np.int8), [0]))))
    holds = []
    for start, stop in zip(edges[::2], edges[1::2]):  # still[start:stop] all True
        t0, t1 = float(t[start]), float(t[stop])
        if t1 - t0 >= min_s:
            holds.append(Hold(t0, t1, round(float(truth[start]), 6)))
    return tuple(holds)


def holds_from_markers(markers, t: np.ndarray) -> tuple:
    """Each marker with a reference angle starts a hold, at the sample nearest its time (the
    recorder stamps a marker with its latest sample's time, rounded its own way), that lasts
    until the next one."""
    with_angle = [m for m in markers if m.reference_angle_deg is not None]
    if not with_angle or len(t) == 0:
        return ()
    starts = [float(t[i]) for i in nearest_samples(t, [m.device_time_s for m in with_angle])]
    ends = starts[1:] + [float("inf")]
    return tuple(
        Hold(s, e, float(m.reference_angle_deg)) for s, e, m in zip(starts, ends, with_angle)
    )


def nearest_samples(t: np.ndarray, times) -> np.ndarray:
    """Index of the sample nearest each time (t sorted)."""
    times = np.asarray(times, dtype=np.float64)
    right = np.clip(np.searchsorted(t, times), 0, len(t) - 1)
    left = np.clip(right - 1, 0, len(t) - 1)
    return np.where(np.abs(t[left] - times) <= np.abs(t[right] - times), left, right)


def recording_holds(t: np.ndarray, truth: np.ndarray | None, markers) -> tuple:
    """The holds of a recording: its reference-angle markers (what the person at the rig
    said) when it has any, else, in a simulated recording, the ones its truth shows."""
    holds = holds_from_markers(markers, t)
    if not holds and truth is not None:
        holds = holds_from_truth(t, truth)
    return holds
