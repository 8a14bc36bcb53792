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
from tiltlog.metrics.holds import Hold, detect_holds, hold_accuracy
from tiltlog.metrics.noise import noise_stats
from tiltlog.metrics.periodic import check_periodic_motion, periodic_fit
from tiltlog.metrics.steps import step_responses
from tiltlog.metrics.truth import against_truth


@dataclass(frozen=True, kw_only=True)
class MetricInputs:
    """Everything a metric may look at; each metric says which parts it needs."""

    t: np.ndarray  # seconds, device clock
    estimates: Mapping[str, np.ndarray]  # angle series by name, e.g. acc, gyro, kalman
    acc_key: str = "acc"  # which estimate is the accelerometer angle
    gyro_angle_key: str = "gyro"  # which estimate is the integrated gyro angle
    gyro_rate: np.ndarray | None = None  # the configured axis, °/s: finds holds
    gyro_xyz: np.ndarray | None = None  # (n, 3) °/s: the axis check
    gyro_axis: str = "x"
    gyro_sign: int = 1
    # per estimate, the samples its noise counts (tiltlog.metrics.noise.settled_mask); an
    # estimate without one counts every sample
    noise_windows: Mapping[str, np.ndarray] = field(default_factory=dict)
    kalman_bias_dps: float | None = None
    holds: Sequence[Hold] = ()  # given holds; when empty they are detected from the gyro
    references: Sequence[float] = ()  # reference angles the holds are matched to
    truth: np.ndarray | None = None


@dataclass(frozen=True)
class Metric:
    name: str
    description: str
    compute: Callable[[MetricInputs], object] = field(repr=False)


def _per_estimate(function: Callable[[np.ndarray], object]):
    return lambda inputs: {name: function(values) for name, values in inputs.estimates.items()}


def _need(inputs: MetricInputs, metric: str, **parts) -> None:
    missing = [name for name, value in parts.items() if value is None]
    if missing:
        raise DataError(f"The {metric} metric needs {' and '.join(missing)}, which is missing.")


def _acc(inputs: MetricInputs, metric: str) -> np.ndarray:
    _need(inputs, metric, acc_angle=inputs.estimates.get(inputs.acc_key))
    return inputs.estimates[inputs.acc_key]


def resolve_holds(inputs: MetricInputs) -> tuple[Hold, ...]:
    """The given holds, or holds detected where the sensor is still."""
    if inputs.holds:
        return tuple(inputs.holds)
    _need(inputs, "accuracy", gyro_rate=inputs.gyro_rate)
    return detect_holds(inputs.t, inputs.gyro_rate, _acc(inputs, "accuracy"),
                        references=inputs.references)  # fmt: skip


def _noise(inputs):
    return {
        name: noise_stats(values, scored=inputs.noise_windows.get(name))
        for name, values in inputs.estimates.items()
    }


def _drift(inputs):
    gyro_angle = inputs.estimates.get(inputs.gyro_angle_key)
    _need(inputs, "drift", gyro_angle=gyro_angle)
    return drift_stats(inputs.t, gyro_angle, kalman_bias_dps=inputs.kalman_bias_dps)


def _accuracy(inputs):
    holds = resolve_holds(inputs)
    return _per_estimate(lambda x: hold_accuracy(inputs.t, x, holds))(inputs)


def _steps(inputs):
    holds = resolve_holds(inputs)
    reference = inputs.truth if inputs.truth is not None else inputs.estimates.get(inputs.acc_key)
    if not step_responses(inputs.t, reference, holds):
        raise DataError(
            f"The steps metric needs a step: two consecutive holds at different angles, but "
            f"{_holds_text(inputs.t, reference, holds)}; leave steps out with --metrics on a "
            "recording without one."
        )
    return _per_estimate(lambda x: step_responses(inputs.t, x, holds, reference=reference))(inputs)


def _holds_text(t, angle, holds) -> str:
    if not holds:
        return "the board never holds still"
    levels = sorted({round(h.mean_deg, 1) for h in hold_accuracy(t, angle, holds)})
    where = ", ".join(f"{v:g}°" for v in levels)
    return f"it holds {len(holds)} time{'s' * (len(holds) != 1)}, at {where}"


def _periodic(inputs):
    # the accelerometer angle shows whether anything periodic happened at all: on a static
    # recording a sinusoid fitted to noise and drift means nothing (it once printed an
    # amplitude of 27 million degrees)
    check_periodic_motion(periodic_fit(inputs.t, _acc(inputs, "periodic")), inputs.t)
    return _per_estimate(lambda x: periodic_fit(inputs.t, x))(inputs)


def _truth(inputs):
    _need(inputs, "truth", truth=inputs.truth)
    return _per_estimate(lambda x: against_truth(inputs.t, x, inputs.truth))(inputs)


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
               _noise),
        Metric("drift", "gyro angle slope in °/min and the Kalman bias estimate", _drift),
        Metric("accuracy", "mean of each hold minus its reference angle", _accuracy),
        Metric("steps", "rise time, settling time, overshoot and lag of each step", _steps),
        Metric("periodic", "frequency, amplitude, residual to a sinusoid, smoothness", _periodic),
        Metric("truth", "RMSE, max error and lag against the true angle", _truth),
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
