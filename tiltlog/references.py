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


def holds_from_markers(markers) -> tuple:
    """Each marker with a reference angle starts a hold that lasts until the next one."""
    with_angle = [m for m in markers if m.reference_angle_deg is not None]
    holds = []
    for i, m in enumerate(with_angle):
        end = with_angle[i + 1].device_time_s if i + 1 < len(with_angle) else float("inf")
        holds.append(Hold(m.device_time_s, end, float(m.reference_angle_deg)))
    return tuple(holds)


def recording_holds(t: np.ndarray, truth: np.ndarray | None, markers) -> tuple:
    """The holds of a recording: its reference-angle markers (what the person at the rig
    said) when it has any, else, in a simulated recording, the ones its truth shows."""
    holds = holds_from_markers(markers)
    if not holds and truth is not None:
        holds = holds_from_truth(t, truth)
    return holds
