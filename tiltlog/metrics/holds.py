"""Holds at fixed angles (study Exp 3): given segments, or found where the sensor is still.

A hold's figures are a kernels summary over its samples (the Tukey inliers' mean and std), so
the holds of many estimates come from one compiled pass over all of them.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from tiltlog.errors import DataError
from tiltlog.estimation.angles import unwrap_deg, wrap_deg
from tiltlog.metrics import kernels


@dataclass(frozen=True)
class Hold:
    start_s: float
    end_s: float
    reference_deg: float | None = None  # the protractor angle, when known


@dataclass(frozen=True)
class HoldAccuracy:
    hold: Hold
    mean_deg: float
    error_deg: float | None  # mean − reference (the short way round); None without reference
    std_deg: float
    n: int


@dataclass(frozen=True, kw_only=True)
class HoldDetection:
    window_s: float = 0.5  # centred window for the stillness tests
    gyro_quiet_dps: float = 2.0  # mean |gyro rate| in the window below this: not turning
    acc_steady_deg: float = 1.0  # std of the acc angle in the window below this: not moving
    min_duration_s: float = 2.0  # shorter still stretches are not holds
    reference_tolerance_deg: float = 10.0  # a hold takes the nearest reference within this


def hold_accuracy(
    t: np.ndarray,
    angle: np.ndarray,
    holds: Sequence[Hold],
    *,
    exclude_outliers: bool = True,
) -> tuple[HoldAccuracy, ...]:
    """Mean of each hold against its reference. Tukey outliers are left out by default, as the
    study did (its "initial calibration" of the Kalman filter was discarded that way)."""
    values = np.asarray(angle, dtype=float).reshape(1, -1)
    return hold_accuracy_rows(t, values, holds, exclude_outliers=exclude_outliers)[0]


def hold_accuracy_rows(
    t: np.ndarray,
    values: np.ndarray,
    holds: Sequence[Hold],
    *,
    exclude_outliers: bool = True,
) -> list[tuple[HoldAccuracy, ...]]:
    """hold_accuracy of each row of ``values`` (k, n), all rows and holds at once."""
    times = np.asarray(t, dtype=float)
    rows = np.asarray(values, dtype=float)
    sets = []
    for hold in holds:
        kept = kernels.ranges_of_mask((times >= hold.start_s) & (times <= hold.end_s))
        if kernels.ranges_count(kept) < 2:
            raise DataError(
                f"The hold from {hold.start_s:g} s to {hold.end_s:g} s holds fewer than 2 samples."
            )
        sets.append(kept)
    if not sets:
        return [() for _ in rows]
    row_sets = np.tile(np.arange(len(sets), dtype=np.int64), (rows.shape[0], 1))
    table = kernels.summaries(rows, sets, row_sets)
    if exclude_outliers:
        mean_at, std_at, count_at = kernels.INLIER_MEAN, kernels.INLIER_STD, kernels.N_INLIERS
    else:
        mean_at, std_at, count_at = kernels.MEAN, kernels.STD, kernels.COUNT
    results = []
    for summaries in table:
        row = []
        for hold, summary in zip(holds, summaries):
            mean = float(wrap_deg(summary[mean_at]))
            error = (
                None if hold.reference_deg is None else float(wrap_deg(mean - hold.reference_deg))
            )
            spread, count = float(summary[std_at]), int(summary[count_at])
            row.append(
                HoldAccuracy(hold=hold, mean_deg=mean, error_deg=error, std_deg=spread, n=count)
            )
        results.append(tuple(row))
    return results


def detect_holds(
    t: np.ndarray,
    gyro_rate: np.ndarray,
    acc_angle: np.ndarray,
    *,
    references: Sequence[float] = (),
    options: HoldDetection = HoldDetection(),
) -> tuple[Hold, ...]:
    """Stretches where the gyro is quiet and the acc angle steady, each matched to the nearest
    reference angle (by its acc mean, within the tolerance; otherwise reference None)."""
    times = np.asarray(t, dtype=float)
    rate = np.asarray(gyro_rate, dtype=float)
    acc = unwrap_deg(np.asarray(acc_angle, dtype=float))
    if not (times.shape == rate.shape == acc.shape) or times.size < 3:
        raise DataError("Hold detection needs times, gyro rates and acc angles of one length.")
    step = float(np.median(np.diff(times)))
    window = max(3, int(round(options.window_s / step)) | 1)  # odd, so it is centred
    quiet = _moving_mean(np.abs(rate), window) < options.gyro_quiet_dps
    mean = _moving_mean(acc, window)
    spread = np.sqrt(np.maximum(_moving_mean(acc * acc, window) - mean * mean, 0.0))
    still = quiet & (spread < options.acc_steady_deg)
    holds = []
    for first, last in _runs(still):
        # the windows reach half a window past the motion: trim that much off each end
        first, last = first + window // 2, last - window // 2
        if last <= first or times[last] - times[first] < options.min_duration_s:
            continue
        hold = Hold(start_s=float(times[first]), end_s=float(times[last]))
        level = float(np.mean(acc[first : last + 1]))
        holds.append(replace(hold, reference_deg=_nearest(level, references, options)))
    return tuple(holds)


def _nearest(level: float, references: Sequence[float], options: HoldDetection) -> float | None:
    if not references:
        return None
    distances = [abs(float(wrap_deg(level - ref))) for ref in references]
    best = int(np.argmin(distances))
    return float(references[best]) if distances[best] <= options.reference_tolerance_deg else None


def _moving_mean(values: np.ndarray, window: int) -> np.ndarray:
    """Centred moving mean; the ends use the partial window they have."""
    total = np.convolve(values, np.ones(window), mode="same")
    count = np.convolve(np.ones(values.size), np.ones(window), mode="same")
    return total / count


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(first, last) indices of each run of True."""
    edges = np.diff(np.concatenate(([0], mask.astype(np.int8), [0])))
    starts = np.nonzero(edges == 1)[0]
    ends = np.nonzero(edges == -1)[0] - 1
    return list(zip(starts.tolist(), ends.tolist()))
