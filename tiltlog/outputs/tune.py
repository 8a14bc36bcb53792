"""`tiltlog tune`: search the Kalman configuration space for the best trade-off.

Every candidate runs in one vectorised pass per recording (tiltlog.kalman's sweep); each is
scored per recording and the scores averaged over the recordings (the trials). Objectives:

    truth      least RMSE against the simulator's ground truth
    reference  least mean |error| of the holds against their reference angles
    noise      least noise (std after convergence, IQR outliers excluded) whose response time
               stays under --max-settling: the mean settling time of the steps when the
               recordings have steps, else the filter's start-up convergence time

The trade-off printed beside the best configuration is the Pareto front of noise against
response time: no configuration on it is both quieter and faster than another.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tiltlog.errors import ConfigError, DataError, TuneError
from tiltlog.estimation.sweep import config_label, kalman_grid
from tiltlog.kalman import KalmanConfig
from tiltlog.metrics.holds import hold_accuracy
from tiltlog.metrics.noise import kalman_convergence, noise_stats
from tiltlog.metrics.steps import step_responses
from tiltlog.metrics.truth import against_truth
from tiltlog.outputs.progress import progress
from tiltlog.recording.reader import open_recording
from tiltlog.replay import ReplayInputs, prepare, run_kalman, unwraps

OBJECTIVES = ("truth", "reference", "noise")
# A configuration must have settled by this share of a recording: judged on less than the
# rest, it would win by ignoring the accelerometer for as long as the recording lasts.
MAX_SETTLING_SHARE = 0.5
DEFAULT_GRID = {"q": "1e-5:1e-1:9log", "q_bias": "1e-5:1e-1:5log", "r": "1e-3:1:7log"}


@dataclass(frozen=True, kw_only=True)
class TuneOptions:
    objective: str = "noise"
    max_settling_s: float = 1.0
    q: str | None = None
    q_bias: str | None = None
    r: str | None = None

    def __post_init__(self) -> None:
        if self.objective not in OBJECTIVES:
            raise ConfigError(
                f"Unknown objective {self.objective!r}; choose from {', '.join(OBJECTIVES)}."
            )
        if not self.max_settling_s > 0:
            raise ConfigError(f"--max-settling must be positive, not {self.max_settling_s:g}.")

    def configs(self) -> tuple[KalmanConfig, ...]:
        return kalman_grid(
            self.q or DEFAULT_GRID["q"],
            self.q_bias or DEFAULT_GRID["q_bias"],
            self.r or DEFAULT_GRID["r"],
        )


@dataclass(frozen=True)
class Candidate:
    config: KalmanConfig
    noise_deg: float  # mean over trials
    response_s: float  # settling time of steps, or convergence time
    rmse_deg: float | None  # against truth, when every trial has it
    reference_error_deg: float | None  # mean |hold error|, when holds with references exist
    score: float  # the objective's value (smaller is better); inf if it breaks the constraint


@dataclass(frozen=True)
class TuneResult:
    objective: str
    candidates: tuple[Candidate, ...]  # sorted, best first
    response_kind: str  # "step settling" or "convergence"
    trials: int

    @property
    def best(self) -> Candidate:
        return self.candidates[0]

    def pareto(self) -> list[Candidate]:
        front, best_noise = [], math.inf
        for c in sorted(self.candidates, key=lambda c: (c.response_s, c.noise_deg)):
            if c.noise_deg < best_noise:
                front.append(c)
                best_noise = c.noise_deg
        return front


def _score_trial(inputs: ReplayInputs, configs: tuple[KalmanConfig, ...]) -> dict[str, np.ndarray]:
    result = run_kalman(inputs, configs, unwrap=unwraps(inputs))
    n = len(configs)
    noise, response = np.empty(n), np.empty(n)
    rmse = np.full(n, np.nan)
    ref = np.full(n, np.nan)
    step_holds = [h for h in inputs.holds if h.reference_deg is not None]
    has_steps = len(step_holds) >= 2 and inputs.session.experiment.steps_between_holds
    for i, config in enumerate(configs):
        angle = np.asarray(result.angle[i], dtype=np.float64)
        settled = kalman_convergence(inputs.dt, config, n_samples=len(angle))
        if settled.index > MAX_SETTLING_SHARE * len(angle):
            # This filter is still starting up at the end of the recording: it cannot win.
            noise[i] = response[i] = np.inf
        else:
            noise[i] = noise_stats(angle, start_index=settled.index).std_iqr
            if has_steps:
                steps = _steps(inputs, angle, step_holds)
                response[i] = np.mean(steps) if steps else np.inf
            else:
                response[i] = inputs.t[settled.index]
        if inputs.truth is not None:
            rmse[i] = against_truth(inputs.t, angle, inputs.truth).rmse_deg
        if step_holds:
            errors = [
                abs(h.error_deg)
                for h in hold_accuracy(inputs.t, angle, step_holds)
                if h.error_deg is not None
            ]
            ref[i] = np.mean(errors) if errors else np.nan
    return {
        "noise": noise,
        "response": response,
        "rmse": rmse,
        "reference": ref,
        "has_steps": np.array([has_steps]),
    }


def _steps(inputs: ReplayInputs, angle: np.ndarray, holds) -> list[float]:
    try:
        responses = step_responses(inputs.t, angle, holds, reference=inputs.truth)
    except DataError:
        return []
    return [s.settling_time_s if s.settling_time_s is not None else np.inf for s in responses]


def tune(files: list[Path], options: TuneOptions, *, show_progress: bool = False) -> TuneResult:
    if not files:
        raise ConfigError("Give at least one recording to tune on.")
    configs = options.configs()
    per_trial = []
    with progress("tuning", total=len(files), enabled=show_progress) as step:
        for path in files:
            per_trial.append(_score_trial(prepare(open_recording(path)), configs))
            step()
    stack = {
        k: np.vstack([t[k] for t in per_trial]) for k in ("noise", "response", "rmse", "reference")
    }
    mean = {k: v.mean(axis=0) for k, v in stack.items()}
    score = _objective(options, mean)
    candidates = [
        Candidate(
            config=c,
            noise_deg=float(mean["noise"][i]),
            response_s=float(mean["response"][i]),
            rmse_deg=None if np.isnan(mean["rmse"][i]) else float(mean["rmse"][i]),
            reference_error_deg=None
            if np.isnan(mean["reference"][i])
            else float(mean["reference"][i]),
            score=float(score[i]),
        )
        for i, c in enumerate(configs)
    ]
    candidates.sort(key=lambda c: c.score)
    has_steps = all(bool(t["has_steps"][0]) for t in per_trial)
    return TuneResult(
        options.objective,
        tuple(candidates),
        "step settling" if has_steps else "convergence",
        len(files),
    )


def _objective(options: TuneOptions, mean: dict[str, np.ndarray]) -> np.ndarray:
    """Each candidate's score under the objective (smaller is better, inf: cannot win)."""
    if options.objective == "truth":
        if np.isnan(mean["rmse"]).any():
            raise TuneError(
                "The truth objective needs ground truth in every recording; it is only in "
                "simulated ones (tiltlog simulate). Use --objective noise or reference instead."
            )
        score = mean["rmse"]
    elif options.objective == "reference":
        if np.isnan(mean["reference"]).all():
            raise TuneError(
                "The reference objective needs holds with reference angles (record with "
                "--ref-angles or mark them while recording); none were found."
            )
        score = np.where(np.isnan(mean["reference"]), np.inf, mean["reference"])
    else:
        score = np.where(mean["response"] <= options.max_settling_s, mean["noise"], np.inf)
        if not np.isfinite(score).any():
            raise TuneError(
                f"No configuration responds within {options.max_settling_s:g} s; allow a "
                "longer --max-settling or widen the search (--q, --q-bias, --r)."
            )
    # A filter still starting up when a recording ends has not shown how it behaves: it may
    # score well only by ignoring the accelerometer. It cannot win any objective.
    score = np.where(np.isfinite(mean["noise"]), score, np.inf)
    if not np.isfinite(score).any():
        raise TuneError(
            "No configuration settles within these recordings; record longer or widen the "
            "search (--q, --q-bias, --r)."
        )
    return score


def format_tune(result: TuneResult, *, top: int = 10) -> str:
    best = result.best
    lines = [
        f"Best configuration for objective '{result.objective}' over {result.trials} "
        f"recording(s), {len(result.candidates)} candidates:",
        f"  --q {best.config.q_angle:.6g} --q-bias {best.config.q_bias:.6g} "
        f"--r {best.config.r_measure:.6g}",
        f"  noise {best.noise_deg:.4f}°, {result.response_kind} {best.response_s:.3f} s"
        + (f", RMSE vs truth {best.rmse_deg:.4f}°" if best.rmse_deg is not None else "")
        + (
            f", reference error {best.reference_error_deg:.4f}°"
            if best.reference_error_deg is not None
            else ""
        ),
        "",
        f"Top {min(top, len(result.candidates))}:",
    ]
    for c in result.candidates[:top]:
        lines.append(
            f"  {config_label(c.config):<34} score {c.score:.5g}  noise "
            f"{c.noise_deg:.4f}°  {result.response_kind} {c.response_s:.3f} s"
        )
    lines += ["", f"Trade-off (Pareto front: noise against {result.response_kind} time):"]
    for c in result.pareto()[:15]:
        lines.append(f"  {c.response_s:8.3f} s  {c.noise_deg:.4f}°  {config_label(c.config)}")
    return "\n".join(lines)
