"""The study's metrics (noise, drift, accuracy, steps, periodic motion), what it lacked (truth,
axis check), and the registry that names them. Pure functions over arrays, frozen records."""

from tiltlog.metrics.drift import DriftStats, drift_stats
from tiltlog.metrics.holds import Hold, HoldAccuracy, HoldDetection, detect_holds, hold_accuracy
from tiltlog.metrics.noise import Convergence, NoiseStats, kalman_convergence, noise_stats
from tiltlog.metrics.periodic import PeriodicFit, periodic_fit
from tiltlog.metrics.registry import (
    METRICS,
    Metric,
    MetricInputs,
    compute_metrics,
    metric_names,
    resolve_holds,
)
from tiltlog.metrics.steps import SETTLING_BAND_DEG, StepResponse, step_response, step_responses
from tiltlog.metrics.truth import TruthComparison, against_truth

__all__ = [
    "METRICS",
    "SETTLING_BAND_DEG",
    "Convergence",
    "DriftStats",
    "Hold",
    "HoldAccuracy",
    "HoldDetection",
    "Metric",
    "MetricInputs",
    "NoiseStats",
    "PeriodicFit",
    "StepResponse",
    "TruthComparison",
    "against_truth",
    "compute_metrics",
    "detect_holds",
    "drift_stats",
    "hold_accuracy",
    "kalman_convergence",
    "metric_names",
    "noise_stats",
    "periodic_fit",
    "resolve_holds",
    "step_response",
    "step_responses",
]
