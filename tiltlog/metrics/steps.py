"""Step response (study Exp 4): how fast and how cleanly an estimate moves to a new angle.

Levels are the signal's own: the step goes from the signal's mean over the hold before to its
mean over the last half of the hold after, so dynamics are judged apart from accuracy (that is
:mod:`tiltlog.metrics.holds`). Settling is into an absolute ±0.5° band around that final level,
not ±2 %: the study's steps are 15–30°, where 2 % is 0.3–0.6° and close to the accelerometer's
own noise, and an absolute band means the same thing for every step size.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from tiltlog.errors import DataError
from tiltlog.estimation.angles import unwrap_deg
from tiltlog.metrics import kernels
from tiltlog.metrics.holds import Hold

SETTLING_BAND_DEG = 0.5


@dataclass(frozen=True)
class StepResponse:
    start_s: float  # when the step began (end of the hold before)
    initial_deg: float
    final_deg: float
    rise_time_s: float | None  # 10 % to 90 % of the step; None if it never got there
    settling_time_s: float | None  # from start until it stays within the band; None if never
    overshoot_deg: float  # furthest excursion past the final level (0 if none)
    overshoot_pct: float  # the same as a percentage of the step size
    lag_s: float | None  # 50 % crossing minus the reference's 50 % crossing, when given


def step_response(
    t: np.ndarray,
    angle: np.ndarray,
    *,
    before: Hold,
    after: Hold,
    reference: np.ndarray | None = None,
    band_deg: float = SETTLING_BAND_DEG,
) -> StepResponse:
    """Response of ``angle`` to the step between the holds ``before`` and ``after``."""
    times = np.asarray(t, dtype=float)
    rows = kernels.unwrap_rows(np.asarray(angle, dtype=float).reshape(1, -1))
    ref = None if reference is None else unwrap_deg(np.asarray(reference, dtype=float))
    result = _step_rows(times, rows, before, after, ref, band_deg)[0]
    if isinstance(result, str):
        raise DataError(result)
    return result


def step_responses(
    t: np.ndarray,
    angle: np.ndarray,
    holds: Sequence[Hold],
    *,
    reference: np.ndarray | None = None,
    band_deg: float = SETTLING_BAND_DEG,
) -> tuple[StepResponse, ...]:
    """One response per pair of consecutive holds whose levels differ by a measurable step."""
    values = np.asarray(angle, dtype=float).reshape(1, -1)
    return step_responses_rows(t, values, holds, reference=reference, band_deg=band_deg)[0]


def step_responses_rows(
    t: np.ndarray,
    values: np.ndarray,
    holds: Sequence[Hold],
    *,
    reference: np.ndarray | None = None,
    band_deg: float = SETTLING_BAND_DEG,
) -> list[tuple[StepResponse, ...]]:
    """step_responses of each row of ``values`` (k, n): each step's arithmetic runs over all
    rows at once (2-D numpy), the reference's side of it once."""
    times = np.asarray(t, dtype=float)
    rows = kernels.unwrap_rows(np.asarray(values, dtype=float))
    ref = None if reference is None else unwrap_deg(np.asarray(reference, dtype=float))
    responses: list[list[StepResponse]] = [[] for _ in range(rows.shape[0])]
    for before, after in zip(holds, holds[1:]):
        try:
            results = _step_rows(times, rows, before, after, ref, band_deg)
        except DataError:
            continue  # no samples in a hold: no step between them for any row
        for row, result in zip(responses, results):
            if not isinstance(result, str):
                row.append(result)  # a string: two holds at the same angle, no step
    return [tuple(row) for row in responses]


def _step_rows(times, rows, before: Hold, after: Hold, reference, band_deg) -> list:
    """The step between two holds in each (unwrapped) row: a StepResponse, or the reason there
    is none as a string. Every operation is elementwise or a reduction along a row, so each
    row's numbers are those of the row on its own."""
    initial, final = _levels(times, rows, before, after)
    with np.errstate(divide="ignore", invalid="ignore"):  # rows with no step are dropped below
        return _step_figures(times, rows, before, after, reference, band_deg, initial, final)


def _step_figures(times, rows, before, after, reference, band_deg, initial, final) -> list:
    span = final - initial
    window = (times >= before.end_s) & (times <= after.end_s)
    tw = times[window]
    inside = rows[:, window]
    progress = (inside - initial[:, None]) / span[:, None]  # 0 → 1 along the step
    crossings = [_first_crossings(tw, progress, level) for level in (0.1, 0.5, 0.9)]
    outside = np.abs(inside - final[:, None]) > band_deg
    any_outside = outside.any(axis=1)
    last_outside = tw.size - 1 - np.argmax(outside[:, ::-1], axis=1)
    excursion = np.max((progress - 1.0) * np.abs(span)[:, None], axis=1) if tw.size else None
    r50 = None
    if reference is not None:
        r_initial, r_final = _levels(times, reference.reshape(1, -1), before, after)
        r_progress = (reference[window] - r_initial[0]) / (r_final[0] - r_initial[0])
        r50 = _first_crossings(tw, r_progress.reshape(1, -1), 0.5)[0]
    results: list = []
    for i in range(rows.shape[0]):
        size = float(span[i])
        if abs(size) < 2 * band_deg:
            results.append(
                f"The step at {before.end_s:g} s is only {size:.2f}°, too small to measure a "
                "response."
            )
            continue
        t10, t50, t90 = (c[i] for c in crossings)
        if not any_outside[i]:
            settling = 0.0
        elif last_outside[i] == tw.size - 1:
            settling = None
        else:
            settling = float(tw[last_outside[i] + 1] - before.end_s)
        overshoot = max(0.0, float(excursion[i]))
        lag = None
        if reference is not None:
            lag = None if t50 is None or r50 is None else t50 - r50
        results.append(
            StepResponse(
                start_s=float(before.end_s),
                initial_deg=float(initial[i]),
                final_deg=float(final[i]),
                rise_time_s=None if t10 is None or t90 is None else t90 - t10,
                settling_time_s=settling,
                overshoot_deg=overshoot,
                overshoot_pct=100.0 * overshoot / abs(size),
                lag_s=lag,
            )
        )
    return results


def _levels(times, rows, before: Hold, after: Hold) -> tuple[np.ndarray, np.ndarray]:
    """Each row's mean over the hold before and over the last half of the hold after."""
    first = (times >= before.start_s) & (times <= before.end_s)
    settled_from = after.start_s + 0.5 * (after.end_s - after.start_s)
    last = (times >= settled_from) & (times <= after.end_s)
    if not first.any() or not last.any():
        raise DataError("A step needs samples in both the hold before and the hold after.")
    # one row at a time: a 2-D np.mean along rows may add in another order than a row's own
    return (
        kernels.row_means(rows, kernels.ranges_of_mask(first)),
        kernels.row_means(rows, kernels.ranges_of_mask(last)),
    )


def _first_crossings(times: np.ndarray, progress: np.ndarray, level: float) -> list:
    """Per row, the time its progress first reaches level, interpolated between samples (None
    if it never does)."""
    above = progress >= level
    reached = above.any(axis=1)
    first = np.argmax(above, axis=1)
    out: list = []
    for i in range(progress.shape[0]):
        if not reached[i]:
            out.append(None)
            continue
        k = int(first[i])
        if k == 0:
            out.append(float(times[0]))
            continue
        p = progress[i]
        fraction = (level - p[k - 1]) / (p[k] - p[k - 1])
        out.append(float(times[k - 1] + fraction * (times[k] - times[k - 1])))
    return out
