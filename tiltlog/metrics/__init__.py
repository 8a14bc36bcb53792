"""The study's metrics (noise, drift, accuracy, steps, periodic motion), what it lacked (truth,
axis check), and the registry that names them. Pure functions over arrays, frozen records."""

from tiltlog.metrics.drift import DriftStats, drift_stats
from tiltlog.metrics.holds import (
    Hold,
    HoldAccuracy,
    HoldDetection,
    detect_holds,
    hold_accuracy,
    hold_accuracy_rows,
)
from tiltlog.metrics.noise import (
    Convergence,
    NoiseStats,
    Window,
    kalman_convergence,
    noise_stats,
    noise_stats_rows,
    settled_window,
)
from tiltlog.metrics.periodic import PeriodicFit, periodic_fit
from tiltlog.metrics.registry import (
    METRICS,
    Metric,
    MetricInputs,
    compute_estimate_metrics,
    compute_metrics,
    metric_names,
    resolve_holds,
)
from tiltlog.metrics.rows import EstimateBlock, estimate_rows
from tiltlog.metrics.steps import (
    SETTLING_BAND_DEG,
    StepResponse,
    step_response,
    step_responses,
    step_responses_rows,
)
from tiltlog.metrics.truth import TruthComparison, against_truth, against_truth_rows

__all__ = [
    "METRICS",
    "SETTLING_BAND_DEG",
    "Convergence",
    "DriftStats",
    "EstimateBlock",
    "Hold",
    "HoldAccuracy",
    "HoldDetection",
    "Metric",
    "MetricInputs",
    "NoiseStats",
    "PeriodicFit",
    "StepResponse",
    "TruthComparison",
    "Window",
    "against_truth",
    "against_truth_rows",
    "compute_estimate_metrics",
    "compute_metrics",
    "detect_holds",
    "drift_stats",
    "estimate_rows",
    "hold_accuracy",
    "hold_accuracy_rows",
    "kalman_convergence",
    "metric_names",
    "noise_stats",
    "noise_stats_rows",
    "periodic_fit",
    "resolve_holds",
    "settled_window",
    "step_response",
    "step_responses",
    "step_responses_rows",
]
