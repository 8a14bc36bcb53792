"""Which gyro axis (and sign) turns the way the accelerometer angle does?

The study's Exp 5 integrated a gyro axis that did not see the wheel's rotation, so the gyro angle
"could not recognise" it. Here each axis's rate is correlated with d(acc_angle)/dt, the derivative
taken the short way round at every step so a rotation through ±180° is no jump. Both series are
smoothed by the same moving average first: differentiating a noisy accelerometer angle amplifies
its noise, and the smoothing keeps the motion while averaging that noise away.

Only the samples where the accelerometer angle moves count (smoothed rate above
``min_motion_dps``): a recording that holds still for most of its length (the study's Exp 3 and
4, holds with short moves between them) is judged on its moves, not averaged away by its holds.

The score of each axis and sign is the share of the acc-derived rate's mean square that the gyro
rate explains as it is (unit gain): 1 − mean((acc_rate − sign·gyro)²) / mean(acc_rate²). Unlike a
correlation it keeps the mean and the magnitude: a wheel turning at a steady speed has a nearly
constant rate (a Pearson correlation would subtract it away), and a dead axis whose small bias
happens to have the rotation's sign must not look like a match (a cosine similarity would).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from tiltlog.errors import ConfigError, DataError
from tiltlog.estimation.angles import unwrap_deg

AXES = ("x", "y", "z")
Status = Literal["ok", "mismatch", "inconclusive"]


@dataclass(frozen=True, kw_only=True)
class AxisCheckOptions:
    smoothing_s: float = 0.25  # moving-average window applied to both rates
    min_motion_dps: float = 5.0  # a smoothed acc-derived rate below this is not a move
    min_moving_s: float = 0.5  # less motion than this in all: static, nothing to match
    min_score: float = 0.5  # a best score below this matches nothing convincingly


@dataclass(frozen=True)
class AxisCheck:
    scores: dict[str, float]  # "+x", "-x", … → explained share of d(acc)/dt (1 is perfect)
    best_axis: str | None
    best_sign: int | None
    configured_axis: str
    configured_sign: int
    status: Status
    message: str


def check_gyro_axis(
    gyro_xyz: np.ndarray,
    acc_angle: np.ndarray,
    t: np.ndarray,
    *,
    configured_axis: str,
    configured_sign: int = 1,
    options: AxisCheckOptions = AxisCheckOptions(),
) -> AxisCheck:
    """Score each gyro axis against the accelerometer angle's rate and say if the configured
    one is not the best. Static recordings are "inconclusive": no motion, nothing to match."""
    if configured_axis not in AXES or configured_sign not in (1, -1):
        raise ConfigError(
            f"The gyro axis must be one of x, y, z with sign +1 or -1, not "
            f"{configured_axis!r} and {configured_sign!r}."
        )
    configured = _name(configured_axis, configured_sign)

    def verdict(status: Status, message: str, scores, best: str | None = None) -> AxisCheck:
        return AxisCheck(
            scores=scores,
            best_axis=best[1] if best else None,
            best_sign=(1 if best[0] == "+" else -1) if best else None,
            configured_axis=configured_axis,
            configured_sign=configured_sign,
            status=status,
            message=message,
        )

    moving_s, scores = axis_scores(gyro_xyz, acc_angle, t, options)
    if not scores:
        return verdict(
            "inconclusive",
            f"Axis check inconclusive: the accelerometer angle barely moves (faster than "
            f"{options.min_motion_dps:g} °/s for {moving_s:.2f} s in all), so no gyro axis can be "
            "matched against it.",
            {},
        )
    best = max(scores, key=scores.__getitem__)
    if not scores[best] >= options.min_score:
        return verdict(
            "inconclusive",
            f"Axis check inconclusive: no gyro axis follows the accelerometer angle "
            f"(best score {scores[best]:.2f} on {best}, 1 is a perfect match).",
            scores,
        )
    if best == configured:
        return verdict(
            "ok",
            f"The configured gyro axis {configured} matches the accelerometer angle "
            f"(score {scores[best]:.2f}).",
            scores,
            best,
        )
    return verdict(
        "mismatch",
        f"The configured gyro axis {configured} does not match the accelerometer angle "
        f"(score {scores[configured]:.2f}); {best} does (score {scores[best]:.2f}), so "
        f"integrate that axis instead.",
        scores,
        best,
    )


def axis_scores(
    gyro_xyz: np.ndarray, acc_angle: np.ndarray, t: np.ndarray, options: AxisCheckOptions
) -> tuple[float, dict[str, float]]:
    """(seconds the accelerometer angle moves; the score of each axis and sign, "+x" …, over
    those samples), the scores empty when there is too little motion (module docstring)."""
    gyro = np.asarray(gyro_xyz, dtype=float)
    acc = np.asarray(acc_angle, dtype=float)
    times = np.asarray(t, dtype=float)
    if gyro.ndim != 2 or gyro.shape[1] != 3 or not (len(gyro) == len(acc) == len(times)):
        raise DataError("The axis check needs (n, 3) gyro rates, n acc angles and n times.")
    if len(times) < 3 or np.any(np.diff(times) <= 0):
        raise DataError("The axis check needs at least 3 samples with increasing times.")
    step = float(np.median(np.diff(times)))
    window = max(1, int(round(options.smoothing_s / step)))
    acc_rate = _smooth(np.gradient(unwrap_deg(acc), times), window)
    moving = np.abs(acc_rate) > options.min_motion_dps
    moving_s = float(np.count_nonzero(moving)) * step
    if moving_s < options.min_moving_s:
        return moving_s, {}
    acc_rate = acc_rate[moving]
    mean_square = float(np.mean(acc_rate**2))
    gyro_rates = [_smooth(gyro[:, k], window)[moving] for k in range(3)]
    scores = {
        _name(axis, sign): 1.0 - float(np.mean((acc_rate - sign * rate) ** 2)) / mean_square
        for axis, rate in zip(AXES, gyro_rates)
        for sign in (1, -1)
    }
    return moving_s, scores


def _name(axis: str, sign: int) -> str:
    return f"{'+' if sign > 0 else '-'}{axis}"


def _smooth(values: np.ndarray, window: int) -> np.ndarray:
    if window <= 1:
        return values
    return np.convolve(values, np.full(window, 1.0 / window), mode="same")
