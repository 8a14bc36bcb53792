"""Metric names (what ``--metrics`` accepts) and one calling convention so the replay engine can
run any of them over the same inputs. Each experiment's default set is part of its definition
(tiltlog.experiments)."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

from tiltlog.errors import ConfigError, DataError
from tiltlog.experiments import Experiment
from tiltlog.metrics.axis import check_gyro_axis
from tiltlog.metrics.drift import drift_stats
from tiltlog.metrics.holds import Hold, detect_holds, hold_accuracy, hold_accuracy_rows
from tiltlog.metrics.noise import Window, noise_stats_rows
from tiltlog.metrics.periodic import check_periodic_motion, periodic_fit
from tiltlog.metrics.rows import estimate_rows
from tiltlog.metrics.steps import step_responses, step_responses_rows
from tiltlog.metrics.truth import against_truth_rows


@dataclass(frozen=True, kw_only=True)
class MetricInputs:
    """Everything a metric may look at; each metric says which parts it needs."""

    t: np.ndarray  # seconds, device clock
    estimates: Mapping[str, np.ndarray]  # angle series by name, e.g. acc, gyro, kalman (or an
    # EstimateBlock: the rows of one array, scored all at once without a copy)
    acc_key: str = "acc"  # which estimate is the accelerometer angle
    gyro_angle_key: str = "gyro"  # which estimate is the integrated gyro angle
    gyro_rate: np.ndarray | None = None  # the configured axis, °/s: finds holds
    gyro_xyz: np.ndarray | None = None  # (n, 3) °/s: the axis check
    gyro_axis: str = "x"
    gyro_sign: int = 1
    # per estimate, the samples its noise counts (a Window, tiltlog.metrics.noise.settled_window,
    # or a boolean mask); an estimate without one counts every sample
    noise_windows: Mapping[str, Window | np.ndarray] = field(default_factory=dict)
    kalman_bias_dps: float | None = None
    holds: Sequence[Hold] = ()  # given holds; when empty they are detected from the gyro
    references: Sequence[float] = ()  # reference angles the holds are matched to
    truth: np.ndarray | None = None
    # series a metric may read but does not score (the acc and gyro angles of a recording
    # whose estimates are a block of Kalman rows): looked up after the estimates
    lookup: Mapping[str, np.ndarray] = field(default_factory=dict)


@dataclass(frozen=True)
class Metric:
    name: str
    description: str
    compute: Callable[[MetricInputs], object] = field(repr=False)
    per_estimate: bool = False  # its result is {estimate: figure}
    # a per-estimate metric's figures alone, without compute's checks of the recording (that
    # the accelerometer angle moves periodically, that the recording has a step)
    score: Callable[[MetricInputs], dict] | None = field(default=None, repr=False)


def _rows(function: Callable[[tuple[str, ...], np.ndarray], list]):
    """A metric scored over every estimate at once: function(labels, (k, n) rows) → k figures."""

    def score(inputs: MetricInputs) -> dict:
        labels, rows = estimate_rows(inputs.estimates)
        return dict(zip(labels, function(labels, rows) if labels else []))

    return score


def _per_estimate(function: Callable[[np.ndarray], object]):
    return lambda inputs: {name: function(values) for name, values in inputs.estimates.items()}


def _series(inputs: MetricInputs, key: str) -> np.ndarray | None:
    found = inputs.estimates.get(key)
    return inputs.lookup.get(key) if found is None else found


def _need(inputs: MetricInputs, metric: str, **parts) -> None:
    missing = [name for name, value in parts.items() if value is None]
    if missing:
        raise DataError(f"The {metric} metric needs {' and '.join(missing)}, which is missing.")


def _acc(inputs: MetricInputs, metric: str) -> np.ndarray:
    acc = _series(inputs, inputs.acc_key)
    _need(inputs, metric, acc_angle=acc)
    return acc


def resolve_holds(inputs: MetricInputs) -> tuple[Hold, ...]:
    """The given holds, or holds detected where the sensor is still."""
    if inputs.holds:
        return tuple(inputs.holds)
    _need(inputs, "accuracy", gyro_rate=inputs.gyro_rate)
    return detect_holds(inputs.t, inputs.gyro_rate, _acc(inputs, "accuracy"),
                        references=inputs.references)  # fmt: skip


def _noise(inputs):
    return _rows(
        lambda labels, rows: noise_stats_rows(rows, [inputs.noise_windows.get(n) for n in labels])
    )(inputs)


def _drift(inputs):
    gyro_angle = _series(inputs, inputs.gyro_angle_key)
    _need(inputs, "drift", gyro_angle=gyro_angle)
    return drift_stats(inputs.t, gyro_angle, kalman_bias_dps=inputs.kalman_bias_dps)


def _accuracy(inputs):
    holds = resolve_holds(inputs)
    return _rows(lambda labels, rows: hold_accuracy_rows(inputs.t, rows, holds))(inputs)


def _step_reference(inputs):
    return inputs.truth if inputs.truth is not None else _series(inputs, inputs.acc_key)


def _check_steps(inputs):
    holds = resolve_holds(inputs)
    reference = _step_reference(inputs)
    if not step_responses(inputs.t, reference, holds):
        raise DataError(
            f"The steps metric needs a step: two consecutive holds at different angles, but "
            f"{_holds_text(inputs.t, reference, holds)}; leave steps out with --metrics on a "
            "recording without one."
        )


def _score_steps(inputs):
    holds, reference = resolve_holds(inputs), _step_reference(inputs)
    return _rows(
        lambda labels, rows: step_responses_rows(inputs.t, rows, holds, reference=reference)
    )(inputs)


def _steps(inputs):
    _check_steps(inputs)
    return _score_steps(inputs)


def _holds_text(t, angle, holds) -> str:
    if not holds:
        return "the board never holds still"
    levels = sorted({round(h.mean_deg, 1) for h in hold_accuracy(t, angle, holds)})
    where = ", ".join(f"{v:g}°" for v in levels)
    return f"it holds {len(holds)} time{'s' * (len(holds) != 1)}, at {where}"


def _check_periodic(inputs):
    # the accelerometer angle shows whether anything periodic happened at all: on a static
    # recording a sinusoid fitted to noise and drift means nothing (it once printed an
    # amplitude of 27 million degrees)
    check_periodic_motion(periodic_fit(inputs.t, _acc(inputs, "periodic")), inputs.t)


def _score_periodic(inputs):
    # a nonlinear fit per estimate (a golden-section search on each): not vectorised
    return _per_estimate(lambda x: periodic_fit(inputs.t, x))(inputs)


def _periodic(inputs):
    _check_periodic(inputs)
    return _score_periodic(inputs)


def _truth(inputs):
    _need(inputs, "truth", truth=inputs.truth)
    return _rows(lambda labels, rows: against_truth_rows(inputs.t, rows, inputs.truth))(inputs)


def _axis(inputs):
    _need(inputs, "axis", gyro_xyz=inputs.gyro_xyz)
    acc = _acc(inputs, "axis")
    return check_gyro_axis(
        inputs.gyro_xyz, acc, inputs.t,
        configured_axis=inputs.gyro_axis, configured_sign=inputs.gyro_sign,
    )  # fmt: skip


METRICS: Mapping[str, Metric] = MappingProxyType({
    metric.name: metric
    for metric in (
        Metric("noise", "std after convergence without IQR outliers, plain std, peak-to-peak",
               _noise, True, _noise),
        Metric("drift", "gyro angle slope in °/min and the Kalman bias estimate", _drift),
        Metric("accuracy", "mean of each hold minus its reference angle", _accuracy, True,
               _accuracy),
        Metric("steps", "rise time, settling time, overshoot and lag of each step", _steps,
               True, _score_steps),
        Metric("periodic", "frequency, amplitude, residual to a sinusoid, smoothness", _periodic,
               True, _score_periodic),
        Metric("truth", "RMSE, max error and lag against the true angle", _truth, True, _truth),
        Metric("axis", "which gyro axis and sign matches the accelerometer angle", _axis),
    )
})  # fmt: skip


def metric_names(experiment: Experiment, requested: Sequence[str] | None = None) -> tuple[str, ...]:
    """The experiment's default metrics, or the requested ones, checked against the registry."""
    names = tuple(requested) if requested else experiment.default_metrics
    unknown = [name for name in names if name not in METRICS]
    if unknown:
        raise ConfigError(
            f"Unknown metric {', '.join(map(repr, unknown))}; choose from {', '.join(METRICS)}."
        )
    return names


def compute_metrics(names: Sequence[str], inputs: MetricInputs) -> dict[str, object]:
    """Run each named metric; results keyed by metric name (per estimate where it applies)."""
    return {name: METRICS[name].compute(inputs) for name in names}


def compute_estimate_metrics(
    names: Sequence[str], inputs: MetricInputs
) -> dict[str, dict[str, object]]:
    """The per-estimate metrics among ``names`` over ``inputs.estimates`` alone (a block of
    Kalman rows, say), without the checks of the recording (periodic's motion, steps' "needs a
    step"): the caller has run compute_metrics on the baselines first, which made them.
    Results {metric: {estimate: figure}}."""
    return {
        name: METRICS[name].score(inputs)
        for name in names
        if METRICS[name].per_estimate and METRICS[name].score is not None
    }
