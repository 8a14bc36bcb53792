"""Replay results as text tables in the study's form, and as JSON for scripts.

Several files of one experiment are trials: each table shows every trial and the mean over
trials, as the study reports them. The study's own figures stand beside ours where it gave any.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np

from tiltlog.experiments import Experiment
from tiltlog.replay import TrialResult

_SIGNAL_NAMES = {
    "acc": "angle_acc",
    "gyro": "angle_gyro",
    "board": "board kalman",
    "complementary": "complementary",
}


def estimate_name(estimate: str) -> str:
    """An estimate as the tables (and the figures) name it: angle_kalman, kalman q=…, …"""
    if estimate == "kalman":
        return "angle_kalman"
    return _SIGNAL_NAMES.get(estimate, estimate.replace("kalman[", "kalman ").rstrip("]"))


def _f(value, digits: int = 3) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "—"
    return f"{value:.{digits}f}"


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    widths = [max(len(str(r[i])) for r in [header, *rows]) for i in range(len(header))]
    lines = [
        "  ".join(
            str(c).ljust(w) if i == 0 else str(c).rjust(w)
            for i, (c, w) in enumerate(zip(row, widths))
        )
        for row in [header, *rows]
    ]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join("  " + line for line in lines)


def trial_labels(trials: Sequence[TrialResult]) -> list[str]:
    """How each trial is named in tables: "trial N", or its file where trial numbers repeat
    (several files that all say trial 1)."""
    if len({r.trial for r in trials}) == len(trials):
        return [f"trial {r.trial}" for r in trials]
    names = [r.path.name for r in trials]
    return names if len(set(names)) == len(names) else [str(r.path) for r in trials]


def _marks(trials: Sequence[TrialResult], figure) -> dict[str, str]:
    """In a sweep: the default configuration's row and the best one's (least ``figure``, the
    table's main figure, averaged over trials), as notes after their names."""
    first = trials[0]
    if len(first.labels) < 2:
        return {}
    marks: dict[str, list[str]] = {}
    for label, config in zip(first.labels, first.configs):
        if config.is_default:
            marks.setdefault(label, []).append("default")
    values = {label: _mean([figure(r, label) for r in trials]) for label in first.labels}
    scored = {label: v for label, v in values.items() if v is not None}
    if scored:
        marks.setdefault(min(scored, key=scored.get), []).append("best")
    return {label: " (" + ", ".join(m) + ")" for label, m in marks.items()}


def _estimates(results: Sequence[TrialResult]) -> list[str]:
    first = results[0]
    return [name for name in first.names if all(name in r.names for r in results)]


def _mean(values: list[float | None]) -> float | None:
    good = [v for v in values if v is not None and math.isfinite(v)]
    return float(np.mean(good)) if good else None


def format_results(results: Sequence[TrialResult]) -> str:
    """Everything replay found, grouped by experiment, one section per metric."""
    by_experiment: dict[Experiment, list[TrialResult]] = {}
    for r in results:
        by_experiment.setdefault(r.experiment, []).append(r)
    return "\n\n".join(_format_experiment(exp, trials) for exp, trials in by_experiment.items())


def _format_experiment(experiment: Experiment, trials: list[TrialResult]) -> str:
    trials = sorted(trials, key=lambda r: (r.trial, str(r.path)))
    n = len(trials)
    head = [f"{experiment.title}: {n} trial{'s' * (n != 1)}"]
    for label, r in zip(trial_labels(trials), trials):
        where = "" if label in (r.path.name, str(r.path)) else f" {r.path}"
        head.append(f"  {label}:{where} — {r.n_samples} samples, {r.duration_s:.1f} s")
    parts = ["\n".join(head)]
    metric_names = list(trials[0].metrics)
    for metric in metric_names:
        formatter = _FORMATTERS.get(metric)
        if formatter is not None:
            parts.append(formatter(experiment, trials))
    notes = []
    for label, r in zip(trial_labels(trials), trials):
        if r.board_match is not None:
            notes.append(f"  {label}: {r.board_match.sentence()}")
        notes.extend(f"  {label}: WARNING: {w}" for w in r.warnings)
    if notes:
        parts.append("Board\n" + "\n".join(notes))
    return "\n\n".join(parts)


def _trial_columns(trials) -> list[str]:
    return trial_labels(trials) if len(trials) > 1 else []


def _noise(experiment: Experiment, trials: list[TrialResult]) -> str:
    study = experiment.study_noise_deg
    header = ["signal", "from s", *_trial_columns(trials), "std (IQR)", "std", "peak-peak"]
    if study:
        header.append("study")
    rows = []
    marks = _marks(trials, lambda r, label: r.metrics["noise"][label].std_iqr)
    for est in _estimates(trials):
        stats = [r.metrics["noise"][est] for r in trials]
        settled = max(r.noise_from_s[est] for r in trials)
        row = [estimate_name(est) + marks.get(est, ""), _f(settled, 1)]
        if len(trials) > 1:
            row += [_f(s.std_iqr) for s in stats]
        row += [
            _f(_mean([s.std_iqr for s in stats])),
            _f(_mean([s.std for s in stats])),
            _f(_mean([s.peak_to_peak for s in stats])),
        ]
        if study:
            row.append(_f(study.get(est)) if est in study else "")
        rows.append(row)
    windows = " / ".join(dict.fromkeys(r.noise_window for r in trials))
    title = (
        f"Noise: standard deviation (degrees) after the filter converged ({windows}; the "
        "baselines after the board filter's), IQR outliers excluded; means over trials"
    )
    return title + "\n" + _table(header, rows)


def _drift(experiment: Experiment, trials: list[TrialResult]) -> str:
    header = ["trial", "gyro slope °/min", "change °", "Kalman bias °/s", "bias as °/min"]
    rows = []
    for label, r in zip(trial_labels(trials), trials):
        d = r.metrics["drift"]
        rows.append(
            [
                label.removeprefix("trial "),
                _f(d.slope_deg_per_min),
                _f(d.change_deg),
                _f(d.kalman_bias_dps, 4),
                _f(d.kalman_bias_deg_per_min),
            ]
        )
    if len(trials) > 1:
        rows.append(
            [
                "mean",
                _f(_mean([r.metrics["drift"].slope_deg_per_min for r in trials])),
                _f(_mean([r.metrics["drift"].change_deg for r in trials])),
                "",
                "",
            ]
        )
    return "Drift of the gyro-integrated angle (linear fit)\n" + _table(header, rows)


def _hold_errors(trials: list[TrialResult], metric: str, ests: list[str]):
    """Each estimate's hold errors and stds by reference angle, over all trials."""
    errors: dict[float, dict[str, list[float]]] = {}
    spread: dict[float, dict[str, list[float]]] = {}
    for r in trials:
        for est in ests:
            for h in r.metrics[metric][est]:
                if h.error_deg is None or h.hold.reference_deg is None:
                    continue
                ref = h.hold.reference_deg
                errors.setdefault(ref, {}).setdefault(est, []).append(h.error_deg)
                spread.setdefault(ref, {}).setdefault(est, []).append(h.std_deg)
    return errors, spread


def _accuracy(experiment: Experiment, trials: list[TrialResult]) -> str:
    ests = _estimates(trials)
    header = ["reference °", *[estimate_name(e) for e in ests]]
    errors, spread = _hold_errors(trials, "accuracy", ests)
    if not errors:
        return (
            "Accuracy: no holds with a reference angle (set --ref-angles when recording, "
            "or mark reference angles with the digit keys)"
        )
    rows = _accuracy_rows(errors, spread, ests)
    return (
        "Accuracy: mean of each hold minus its reference angle ± the std while holding "
        "(degrees), means over trials\n" + _table(header, rows)
    )


def _accuracy_rows(errors: dict, spread: dict, ests: list[str]) -> list[list[str]]:
    """One row per reference angle: each estimate's mean error ± its std while holding."""
    return [
        [f"{ref:g}"]
        + [
            f"{_f(_mean(errors[ref].get(e, [])))} ± {_f(_mean(spread[ref].get(e, [])))}"
            for e in ests
        ]
        for ref in sorted(errors)
    ]


def _accuracy_restarted(experiment: Experiment, trials: list[TrialResult]) -> str:
    """The accuracy table of the filters restarted at each hold (the study's procedure), and
    what the restart adds to the default Kalman configuration's error at each angle."""
    ests = [e for e in _estimates(trials) if all(e in r.metrics["accuracy_restarted"]
                                                  for r in trials)]  # fmt: skip
    title = (
        "Accuracy, filter restarted at each hold from 0° (the study's procedure; its start-up "
        "left to the IQR outlier rule): hold mean minus reference ± std (degrees), means over "
        "trials"
    )
    errors, spread = _hold_errors(trials, "accuracy_restarted", ests)
    if not errors:
        return title + "\n  no holds with a reference angle"
    rows = _accuracy_rows(errors, spread, ests)
    text = title + "\n" + _table(["reference °", *[estimate_name(e) for e in ests]], rows)
    label = _default_kalman(trials[0])
    if label is None or not all("accuracy" in r.metrics for r in trials):
        return text
    continuous, _ = _hold_errors(trials, "accuracy", [label])
    added = [
        f"{ref:g}° {_signed(_mean(errors[ref].get(label, [])), _mean(by.get(label, [])))}"
        for ref, by in sorted(continuous.items())
        if ref in errors
    ]
    return text + f"\n  restarted − continuous, {estimate_name(label)}: " + ", ".join(added)


def _default_kalman(trial: TrialResult) -> str | None:
    """The default Kalman configuration's estimate (else the sweep's first)."""
    defaults = [label for label, c in zip(trial.labels, trial.configs) if c.is_default]
    return (defaults or list(trial.labels) or [None])[0]


def _signed(restarted: float | None, continuous: float | None) -> str:
    if restarted is None or continuous is None:
        return "—"
    return f"{restarted - continuous:+.3f}"


def _steps(experiment: Experiment, trials: list[TrialResult]) -> str:
    ests = [e for e in _estimates(trials) if e != "gyro"]
    header = ["signal", "steps", "rise s", "settling s (±0.5°)", "overshoot °", "lag s"]
    rows = []
    marks = _marks(
        trials, lambda r, label: _mean([s.settling_time_s for s in r.metrics["steps"][label]])
    )
    for est in ests:
        steps = [s for r in trials for s in r.metrics["steps"][est]]
        rows.append(
            [
                estimate_name(est) + marks.get(est, ""),
                str(len(steps)),
                _f(_mean([s.rise_time_s for s in steps])),
                _f(_mean([s.settling_time_s for s in steps])),
                _f(_mean([s.overshoot_deg for s in steps])),
                _f(_mean([s.lag_s for s in steps])),
            ]
        )
    return (
        "Step response: means over all steps of all trials (rise 10–90 %, settling into "
        "±0.5°, lag at 50 % against the reference)\n" + _table(header, rows)
    )


def _periodic(experiment: Experiment, trials: list[TrialResult]) -> str:
    header = ["signal", "kind", "frequency Hz", "amplitude °", "residual RMS °", "smoothness °"]
    rows = []
    for est in _estimates(trials):
        fits = [r.metrics["periodic"][est] for r in trials]
        rows.append(
            [
                estimate_name(est),
                fits[0].kind,
                _f(_mean([f.frequency_hz for f in fits]), 4),
                _f(_mean([f.amplitude_deg for f in fits])),
                _f(_mean([f.rms_residual_deg for f in fits])),
                _f(_mean([f.smoothness_deg for f in fits]), 4),
            ]
        )
    return "Periodic motion: fitted sinusoid (or rotation), means over trials\n" + _table(
        header, rows
    )


def _truth(experiment: Experiment, trials: list[TrialResult]) -> str:
    header = ["signal", "RMSE °", "max error °", "mean error °", "lag s"]
    rows = []
    marks = _marks(trials, lambda r, label: r.metrics["truth"][label].rmse_deg)
    for est in _estimates(trials):
        cmp = [r.metrics["truth"][est] for r in trials]
        rows.append(
            [
                estimate_name(est) + marks.get(est, ""),
                _f(_mean([c.rmse_deg for c in cmp])),
                _f(_mean([c.max_abs_error_deg for c in cmp])),
                _f(_mean([c.mean_error_deg for c in cmp])),
                _f(_mean([c.lag_s for c in cmp]), 4),
            ]
        )
    return "Against the simulator's ground truth, means over trials\n" + _table(header, rows)


def _axis(experiment: Experiment, trials: list[TrialResult]) -> str:
    lines = ["Gyro axis check"]
    for label, r in zip(trial_labels(trials), trials):
        lines.append(f"  {label}: {r.metrics['axis'].message}")
    return "\n".join(lines)


_FORMATTERS = {
    "noise": _noise,
    "drift": _drift,
    "accuracy": _accuracy,
    "accuracy_restarted": _accuracy_restarted,
    "steps": _steps,
    "periodic": _periodic,
    "truth": _truth,
    "axis": _axis,
}


# ---- JSON ----
def _plain(value):
    if dataclasses.is_dataclass(value):
        return {f.name: _plain(getattr(value, f.name)) for f in dataclasses.fields(value) if f.repr}
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, (np.floating, float)):
        value = float(value)
        return value if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if hasattr(value, "__fspath__"):
        return str(value)
    return value


def results_json(results: Sequence[TrialResult]) -> dict:
    """All results as plain JSON data (series excluded; see --csv for those)."""
    trials = []
    for r in results:
        trials.append(
            {
                "file": str(r.path),
                "experiment": r.experiment.value,
                "trial": r.trial,
                "samples": r.n_samples,
                "duration_s": r.duration_s,
                "settled_s": r.settled_s,
                "noise_from_s": r.noise_from_s,
                "noise_window": r.noise_window,
                "kalman": [
                    {"label": label, **_plain(config), "final_bias_dps": r.bias[label]}
                    for label, config in zip(r.labels, r.configs)
                ],
                "metrics": _plain(r.metrics),
                "board_match": _plain(r.board_match),
                "warnings": list(r.warnings),
            }
        )
    study = {e.value: e.study_noise_deg for e in Experiment if e.study_noise_deg}
    return {"trials": trials, "study": study}
