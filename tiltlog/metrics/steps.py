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
    values = unwrap_deg(np.asarray(angle, dtype=float))
    initial, final = _levels(times, values, before, after)
    span = final - initial
    if abs(span) < 2 * band_deg:
        raise DataError(
            f"The step at {before.end_s:g} s is only {span:.2f}°, too small to measure a response."
        )
    window = (times >= before.end_s) & (times <= after.end_s)
    tw, progress = times[window], (values[window] - initial) / span  # 0 → 1 along the step
    t10, t50, t90 = (_first_crossing(tw, progress, level) for level in (0.1, 0.5, 0.9))
    outside = np.nonzero(np.abs(values[window] - final) > band_deg)[0]
    if outside.size == 0:
        settling = 0.0
    elif outside[-1] == tw.size - 1:
        settling = None
    else:
        settling = float(tw[outside[-1] + 1] - before.end_s)
    overshoot = max(0.0, float(np.max((progress - 1.0) * abs(span))))
    lag = None
    if reference is not None:
        reference_values = unwrap_deg(np.asarray(reference, dtype=float))
        r_initial, r_final = _levels(times, reference_values, before, after)
        r_progress = (reference_values[window] - r_initial) / (r_final - r_initial)
        r50 = _first_crossing(tw, r_progress, 0.5)
        lag = None if t50 is None or r50 is None else t50 - r50
    return StepResponse(
        start_s=float(before.end_s),
        initial_deg=initial,
        final_deg=final,
        rise_time_s=None if t10 is None or t90 is None else t90 - t10,
        settling_time_s=settling,
        overshoot_deg=overshoot,
        overshoot_pct=100.0 * overshoot / abs(span),
        lag_s=lag,
    )


def step_responses(
    t: np.ndarray,
    angle: np.ndarray,
    holds: Sequence[Hold],
    *,
    reference: np.ndarray | None = None,
    band_deg: float = SETTLING_BAND_DEG,
) -> tuple[StepResponse, ...]:
    """One response per pair of consecutive holds whose levels differ by a measurable step."""
    responses = []
    for before, after in zip(holds, holds[1:]):
        try:
            responses.append(step_response(t, angle, before=before, after=after,
                                           reference=reference, band_deg=band_deg))  # fmt: skip
        except DataError:
            continue  # two holds at the same angle: no step between them
    return tuple(responses)


def _levels(times, values, before: Hold, after: Hold) -> tuple[float, float]:
    first = values[(times >= before.start_s) & (times <= before.end_s)]
    settled_from = after.start_s + 0.5 * (after.end_s - after.start_s)
    last = values[(times >= settled_from) & (times <= after.end_s)]
    if first.size == 0 or last.size == 0:
        raise DataError("A step needs samples in both the hold before and the hold after.")
    return float(np.mean(first)), float(np.mean(last))


def _first_crossing(times: np.ndarray, progress: np.ndarray, level: float) -> float | None:
    """Time the progress first reaches level, interpolated between samples."""
    above = np.nonzero(progress >= level)[0]
    if above.size == 0:
        return None
    k = int(above[0])
    if k == 0:
        return float(times[0])
    fraction = (level - progress[k - 1]) / (progress[k] - progress[k - 1])
    return float(times[k - 1] + fraction * (times[k] - times[k - 1]))
