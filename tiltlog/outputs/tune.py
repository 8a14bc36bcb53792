"""`tiltlog tune`: search the Kalman configuration space for the best trade-off.

A grid of candidates runs in one vectorised pass per recording (tiltlog.kalman's sweep); the best
of them are then refined by Nelder-Mead (scipy's steps, the searches in lockstep:
tiltlog.outputs.nelder_mead), so an optimum between grid points is found too. Objectives:

    truth      least RMSE against the simulator's ground truth, averaged over the recordings
    reference  least mean |error| of the holds against their reference angles
    noise      least noise whose settling stays within --max-settling

For the noise objective each recording gives what it can measure:

- a static recording (no steps between holds) gives the noise: the std after the filter's
  start-up in each boot (tiltlog.metrics.noise.settled_mask, replay's window; IQR outliers
  excluded), and, when there is no step recording, the response time: that start-up (the
  convergence time);
- a recording with steps between holds (markers, the simulator's truth, or still stretches
  found in the data, as the metrics find them) gives the settling: the slowest of its steps'
  settling times into ±0.5° (tiltlog.metrics.steps), and, when there is no static recording,
  the noise: each hold's std (tiltlog.metrics.holds) from the moment it is settled (the step
  into it has settled, the filter's start-up is over; the first hold is left out when the
  start-up takes more than half of it), never the motion between holds.

Noise is averaged over the recordings that give it; settling is the maximum over those that
give it, so --max-settling bounds every step. A configuration that cannot be judged cannot win:
one still starting up at half of a recording, a step that never settles, or a hold settled for
less than half its length (judged on less, it would win by ignoring the accelerometer).

The Kalman filter depends only on the ratios Q_angle/R_measure and Q_bias/R_measure (scaling
all three by one factor changes no gain: the covariance starts at zero and scales with them),
so the refinement searches those two ratios in log10, R_measure kept at its seed's value.

The trade-off printed beside the best configuration is the Pareto front of noise against
response time over every configuration evaluated: no configuration on it is both quieter and
faster than another.
"""

from __future__ import annotations

import dataclasses
import math
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from tiltlog.errors import ConfigError, DataError, TuneError
from tiltlog.estimation.sweep import config_label, kalman_grid
from tiltlog.kalman import KalmanConfig
from tiltlog.metrics.holds import Hold, detect_holds, hold_accuracy, hold_accuracy_rows
from tiltlog.metrics.noise import noise_stats_rows, settled_window
from tiltlog.metrics.steps import SETTLING_BAND_DEG, step_responses_rows
from tiltlog.metrics.truth import against_truth_rows
from tiltlog.outputs.nelder_mead import minimize_together, nelder_mead
from tiltlog.outputs.progress import progress
from tiltlog.recording.reader import open_recording
from tiltlog.replay import ReplayInputs, filter_rows, prepare, unwraps

OBJECTIVES = ("truth", "reference", "noise")
# A configuration must have settled by this share of a recording (and of a hold it is scored
# on): judged on less than the rest, it would win by ignoring the accelerometer.
MAX_SETTLING_SHARE = 0.5
DEFAULT_GRID = {"q": "1e-5:1e-1:9log", "q_bias": "1e-5:1e-1:5log", "r": "1e-3:1:7log"}
GRID_BLOCK = 64  # distinct configurations scored side by side
REFINE_SEEDS = 3  # distinct best candidates of the grid that Nelder-Mead starts from
REFINE_EVALUATIONS = 60  # per seed
REFINE_MARGIN_DECADES = 1.0  # how far beyond the grid's ratios the refinement may go
SIGNIFICANT = 4  # digits of a refined parameter: what is scored is exactly what is printed

# Why a configuration cannot win (Candidate.excluded).
STARTING_UP = "still starting up at half a recording"
NEVER_SETTLES = "a step that never settles"
HOLD_UNSETTLED = "settled for less than half a hold"
NO_SCORE = "no score (nothing the objective measures could be measured)"


def too_slow(max_settling_s: float) -> str:
    return f"slower than --max-settling {max_settling_s:g} s"


@dataclass(frozen=True, kw_only=True)
class TuneOptions:
    objective: str = "noise"
    max_settling_s: float = 1.0
    q: str | None = None
    q_bias: str | None = None
    r: str | None = None
    refine: bool = True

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
    noise_deg: float  # mean over the recordings that give the noise; inf: cannot be judged
    response_s: float  # the slowest step's settling (or start-up convergence); inf: never
    rmse_deg: float | None  # against truth (truth objective)
    reference_error_deg: float | None  # mean |hold error| (reference objective)
    score: float  # the objective's value (smaller is better); inf when excluded
    excluded: str | None = None  # why it cannot win; None if it can
    refined: bool = False  # found by the optimiser, not on the grid


@dataclass(frozen=True)
class TuneResult:
    objective: str
    candidates: tuple[Candidate, ...]  # every configuration evaluated, best first
    response_kind: str  # "step settling" or "convergence"
    trials: int
    sources: tuple[str, ...] = ()  # which recordings gave what, one sentence each
    grid_size: int = 0
    max_settling_s: float | None = None  # the noise objective's bound
    # the library's default configuration (KalmanConfig()), scored like the candidates but
    # not one of them unless the search found it: the figure marks where it stands
    default: Candidate | None = None

    @property
    def ranked(self) -> tuple[Candidate, ...]:
        """The candidates that can win, best first."""
        return tuple(c for c in self.candidates if c.excluded is None)

    @property
    def best(self) -> Candidate | None:
        ranked = self.ranked
        return ranked[0] if ranked else None

    def exclusions(self) -> Counter:
        return Counter(c.excluded for c in self.candidates if c.excluded is not None)

    def pareto(self) -> list[Candidate]:
        """Noise against response time over every judged configuration (within
        --max-settling or not: the front shows the best that exists)."""
        judged = [
            c
            for c in self.candidates
            if math.isfinite(c.noise_deg)
            and math.isfinite(c.response_s)
            and (c.excluded is None or c.excluded.startswith("slower than"))
        ]
        front, best_noise = [], math.inf
        for c in sorted(judged, key=lambda c: (c.response_s, c.noise_deg)):
            if c.noise_deg < best_noise:
                front.append(c)
                best_noise = c.noise_deg
        return front


# ---- one recording ----------------------------------------------------------------------------


@dataclass
class _Scores:
    """One recording's figures for each of a list of configurations."""

    noise: np.ndarray
    response: np.ndarray
    rmse: np.ndarray
    reference: np.ndarray
    starting_up: np.ndarray  # bool: not converged by half the recording
    unjudged: list = field(default_factory=list)  # per config: why its noise/settling is unknown


class _RowBuffer:
    """The memory of a block of rows (configuration, sample), lent to one block after another:
    a block of 64 configurations over 10 minutes at 1 kHz is 300 MB, and a fresh one each time
    costs its page faults (about what the filter takes to fill it)."""

    def __init__(self) -> None:
        self._flat = np.empty(0)

    def take(self, k: int, n: int) -> np.ndarray:
        """(k, n) float64 rows, C-contiguous; what the previous block held is overwritten."""
        if self._flat.size < k * n:
            self._flat = np.empty(0)  # let the old block go before the larger one is made
            self._flat = np.empty(k * n)
        return self._flat[: k * n].reshape(k, n)


def _front_rows(rows: np.ndarray, picked: list[int]) -> np.ndarray:
    """rows[picked] (ascending indices) as the first len(picked) rows of ``rows`` itself, moved
    there in place: the same values as the copy numpy would make, without a second block."""
    for j, i in enumerate(picked):
        if i != j:  # i > j: row i is moved down before anything overwrites it
            rows[j] = rows[i]
    return rows[: len(picked)]


class _Trial:
    """A recording prepared for scoring: its inputs, its holds, the steps between them."""

    def __init__(self, inputs: ReplayInputs) -> None:
        self.inputs = inputs
        self.path = inputs.path
        self.unwrap = unwraps(inputs)
        self.holds = _holds(inputs)
        self.steps = _steps_between(inputs, self.holds)  # k: holds[k] → holds[k + 1] is a step
        self.kind = "steps" if self.steps else "static"
        self.has_references = any(h.reference_deg is not None for h in self.holds)
        self.boot_starts = [span.lo for span in inputs.spans]

    def score(
        self,
        configs: tuple[KalmanConfig, ...],
        *,
        hold_noise: bool,
        truth: bool,
        reference: bool,
        scored: Callable[[float], None] | None = None,
        rows: _RowBuffer | None = None,
    ) -> _Scores:
        """Every configuration's figures on this recording: filtered as one block of rows, the
        noise, truth and hold figures of all rows at once (tiltlog.metrics' row functions).
        ``rows`` lends the block its memory (a fresh block costs its page faults each time)."""
        inputs = self.inputs
        n_cfg, n = len(configs), len(inputs.t)
        block = (rows or _RowBuffer()).take(n_cfg, n)
        angles, _bias, _final = filter_rows(inputs, configs, unwrap=self.unwrap,
                                            buffers=(block, None))  # fmt: skip
        out = _Scores(
            noise=np.full(n_cfg, np.inf),
            response=np.full(n_cfg, np.inf),
            rmse=np.full(n_cfg, np.nan),
            reference=np.full(n_cfg, np.nan),
            starting_up=np.zeros(n_cfg, dtype=bool),
            unjudged=[None] * n_cfg,
        )
        # past the filter's start-up in each boot (replay's noise window, the same rule)
        windows = [settled_window(inputs.dt, self.boot_starts, [c] * len(self.boot_starts))
                   for c in configs]  # fmt: skip
        if truth and inputs.truth is not None:
            out.rmse[:] = [c.rmse_deg for c in against_truth_rows(inputs.t, angles, inputs.truth)]
        if reference and self.has_references:
            out.reference[:] = self._reference_errors(angles)
        judged = [i for i, w in enumerate(windows) if w.count >= MAX_SETTLING_SHARE * n]
        for i in set(range(n_cfg)) - set(judged):
            out.starting_up[i] = True
            out.unjudged[i] = STARTING_UP
        if scored is not None:
            scored(0.5)
        # from here on only the judged rows: row j of `kept` is configuration judged[j]
        kept = _front_rows(angles, judged)
        if judged and self.kind == "static":
            stats = noise_stats_rows(kept, [windows[i] for i in judged])
            for i, noise in zip(judged, stats):
                out.noise[i] = noise.std_iqr
                out.response[i] = inputs.t[windows[i].first]
        elif judged:
            settling = self._step_settling(kept)
            for j, (i, (settled_from, reason)) in enumerate(zip(judged, settling)):
                if reason is None:
                    out.response[i] = max(
                        settled_from[k + 1] - self.holds[k].end_s for k in self.steps
                    )
                    if hold_noise:
                        out.noise[i], reason = self._hold_noise(
                            kept[j], windows[i].first, settled_from
                        )
                out.unjudged[i] = reason
        if scored is not None:
            scored(1.0)
        return out

    def _step_settling(self, angles: np.ndarray) -> list[tuple[dict[int, float], str | None]]:
        """For each row, when each hold entered by a step is settled (the steps metric's
        settling time after the hold before ends), or why it never is."""
        t = self.inputs.t
        out = []
        for responses in step_responses_rows(t, angles, self.holds):
            by_start = {r.start_s: r for r in responses}
            settled_from, reason = {}, None
            for k in self.steps:
                response = by_start.get(float(self.holds[k].end_s))
                # no response: the estimate does not step at all; None: it never settles
                if response is None or response.settling_time_s is None:
                    settled_from, reason = {}, NEVER_SETTLES
                    break
                settled_from[k + 1] = self.holds[k].end_s + response.settling_time_s
            out.append((settled_from, reason))
        return out

    def _hold_noise(
        self, angle: np.ndarray, settled: int, settled_from: dict[int, float]
    ) -> tuple[float, str | None]:
        """Mean of the holds' std (tiltlog.metrics.holds), each from when it is settled: a hold
        a step leads into from that step's settling, every hold after the filter's start-up.
        A hold no step leads into (the first) is left out when the start-up takes more than
        half of it: the start-up is no response to a step."""
        t = self.inputs.t
        start_up = float(t[settled])
        scored = []
        for k, hold in enumerate(self.holds):
            end = min(hold.end_s, float(t[-1]))
            entered = settled_from.get(k)
            start = max(hold.start_s, start_up, -math.inf if entered is None else entered)
            if end - start < MAX_SETTLING_SHARE * (end - hold.start_s):
                if entered is None:
                    continue
                return math.inf, HOLD_UNSETTLED
            # from the sample it settled at, whatever the rounding of the sum that found it
            scored.append(Hold(start - 1e-9, end, hold.reference_deg))
        if not scored:
            return math.inf, HOLD_UNSETTLED
        try:
            held = hold_accuracy(t, angle, scored)
        except DataError:  # a hold of too few samples
            return math.inf, HOLD_UNSETTLED
        return float(np.mean([h.std_deg for h in held])), None

    def _reference_errors(self, angles: np.ndarray) -> np.ndarray:
        """Each row's mean |error| of the holds with a reference angle (NaN: none measurable)."""
        held = [h for h in self.holds if h.reference_deg is not None]
        try:
            rows = hold_accuracy_rows(self.inputs.t, angles, held)
        except DataError:
            return np.full(len(angles), np.nan)
        return np.array([
            float(np.mean([abs(h.error_deg) for h in row])) if row else np.nan for row in rows
        ])  # fmt: skip

    def describe(self) -> str:
        name = self.path.name
        if self.kind == "static":
            return f"{name} (static)"
        return f"{name} ({len(self.steps)} step{'s' if len(self.steps) != 1 else ''})"


def _holds(inputs: ReplayInputs) -> tuple[Hold, ...]:
    """The recording's holds as the metrics take them: given (markers, the truth), else, for an
    experiment that moves between holds, the still stretches found in the data."""
    if inputs.holds or not inputs.session.experiment.steps_between_holds:
        return tuple(inputs.holds)
    try:
        return detect_holds(
            inputs.t, inputs.gyro_rate, inputs.acc_angle, references=inputs.references
        )
    except DataError:
        return ()


def _steps_between(inputs: ReplayInputs, holds: tuple[Hold, ...]) -> tuple[int, ...]:
    """Indices k where the board steps from holds[k] to holds[k + 1]: their reference angles
    (or, without them, their accelerometer levels) differ by more than the settling band."""
    steps = []
    t, acc = inputs.t, inputs.acc_angle
    for k, (before, after) in enumerate(zip(holds, holds[1:])):
        if before.reference_deg is not None and after.reference_deg is not None:
            size = after.reference_deg - before.reference_deg
        else:
            size = _mean_between(t, acc, after.start_s, after.end_s) - _mean_between(
                t, acc, before.start_s, before.end_s
            )
        if abs(size) >= 2 * SETTLING_BAND_DEG:
            steps.append(k)
    return tuple(steps)


def _mean_between(t: np.ndarray, values: np.ndarray, start: float, end: float) -> float:
    inside = values[(t >= start) & (t <= end)]
    return float(np.mean(inside)) if inside.size else math.nan


# ---- over every recording ---------------------------------------------------------------------


class _Scorer:
    """Scores configurations over every recording under the options' objective."""

    def __init__(self, trials: list[_Trial], options: TuneOptions) -> None:
        self.trials = trials
        self.options = options
        static = [t for t in trials if t.kind == "static"]
        steps = [t for t in trials if t.kind == "steps"]
        if options.objective == "truth" and any(t.inputs.truth is None for t in trials):
            raise TuneError(
                "The truth objective needs ground truth in every recording; it is only in "
                "simulated ones (tiltlog simulate). Use --objective noise or reference instead."
            )
        if options.objective == "reference" and not any(t.has_references for t in trials):
            raise TuneError(
                "The reference objective needs holds with reference angles (record with "
                "--ref-angles or mark them while recording); none were found."
            )
        if options.objective == "noise":
            for trial in trials:
                experiment = trial.inputs.session.experiment
                if trial.kind == "static" and (
                    experiment.unwraps or experiment.steps_between_holds
                ):
                    raise TuneError(
                        f"{trial.path} is a {experiment} recording but holds no steps between "
                        "holds to score, so it gives neither the noise nor a settling time; "
                        "tune the noise objective on static and step recordings, or use "
                        "--objective truth."
                    )
        self.noise_from = static or steps
        self.settling_from = steps or static
        self.response_kind = "step settling" if steps else "convergence"
        self.rows = _RowBuffer()  # every block's rows, one recording and block after another

    def sources(self) -> tuple[str, ...]:
        if self.options.objective != "noise":
            names = ", ".join(t.path.name for t in self.trials)
            return (f"{self.options.objective}: averaged over {names}",)
        noise_names = ", ".join(t.describe() for t in self.noise_from)
        settle_names = ", ".join(t.describe() for t in self.settling_from)
        if self.noise_from[0].kind == "static":
            noise = f"noise: std after the filter's start-up, from {noise_names}"
        else:
            noise = f"noise: each hold's std once it has settled, from {noise_names}"
        if self.settling_from[0].kind == "steps":
            settle = f"settling: the slowest step into ±{SETTLING_BAND_DEG:g}°, from {settle_names}"
        else:
            settle = f"response: the filter's start-up (no steps), from {settle_names}"
        return (noise, settle)

    def evaluate(
        self,
        configs: tuple[KalmanConfig, ...],
        *,
        refined: bool,
        done: Callable[[float], None] | None = None,
    ) -> list[Candidate]:
        """The candidates of these configurations, each on a row of its own (in the scorer's
        one block of memory), whatever their ratios. done(share) hears how much of the work is
        done (0 to 1) as each configuration of each recording is scored."""
        objective = self.options.objective
        scores = {}
        for k, trial in enumerate(self.trials):
            # each recording's share of the work, as its block of configurations goes on
            told = (
                None if done is None else (lambda share, k=k: done((k + share) / len(self.trials)))
            )
            scores[id(trial)] = trial.score(
                configs,
                hold_noise=trial.kind == "steps" and trial in self.noise_from,
                truth=objective == "truth",
                reference=objective == "reference",
                scored=told,
                rows=self.rows,
            )
        candidates = []
        for i, config in enumerate(configs):
            noise = float(np.mean([scores[id(t)].noise[i] for t in self.noise_from]))
            response = float(max(scores[id(t)].response[i] for t in self.settling_from))
            rmse = reference = None
            excluded = next(
                (STARTING_UP for t in self.trials if scores[id(t)].starting_up[i]), None
            )
            if objective == "truth":
                rmse = float(np.mean([scores[id(t)].rmse[i] for t in self.trials]))
                score = rmse
            elif objective == "reference":
                errors = [scores[id(t)].reference[i] for t in self.trials if t.has_references]
                reference = float(np.nanmean(errors)) if not np.isnan(errors).all() else None
                score = math.inf if reference is None else reference
            else:
                score = noise
                if excluded is None:
                    reasons = [scores[id(t)].unjudged[i] for t in self.settling_from]
                    reasons += [scores[id(t)].unjudged[i] for t in self.noise_from]
                    excluded = next((r for r in reasons if r is not None), None)
                # settling times are differences of sample times: allow their rounding
                if excluded is None and response > self.options.max_settling_s + 1e-9:
                    excluded = too_slow(self.options.max_settling_s)
            if excluded is not None or not math.isfinite(score):
                excluded = excluded or NO_SCORE
                score = math.inf
            candidates.append(
                Candidate(
                    config=config,
                    noise_deg=noise,
                    response_s=response,
                    rmse_deg=rmse,
                    reference_error_deg=reference,
                    score=score,
                    excluded=excluded,
                    refined=refined,
                )
            )
        return candidates

    def merit(self, candidate: Candidate) -> float:
        """What the optimiser minimises: the score where the candidate can win; else, above
        every score, how far it is from the --max-settling bound (so the search walks towards
        it); above that, a candidate that cannot be judged."""
        if candidate.excluded is None:
            return candidate.score
        if candidate.excluded == too_slow(self.options.max_settling_s):
            excess = candidate.response_s / self.options.max_settling_s - 1.0
            return 1e3 * (1.0 + excess) + candidate.noise_deg
        return 1e9


# ---- the search -------------------------------------------------------------------------------


def tune(files: list[Path], options: TuneOptions, *, show_progress: bool = False) -> TuneResult:
    if not files:
        raise ConfigError("Give at least one recording to tune on.")
    grid = options.configs()
    trials = []
    with progress("reading", total=len(files), enabled=show_progress) as step:
        for path in files:
            trials.append(_Trial(prepare(open_recording(path))))
            step()
    scorer = _Scorer(trials, options)
    # Configurations with equal ratios filter identically (the module docstring): the first of
    # each in grid order is scored and stands for the others, which get its figures. So twins
    # tie exactly, and which of them the report prints does not depend on the blocks.
    firsts: dict[tuple[float, float], KalmanConfig] = {}
    for config in grid:
        firsts.setdefault(_ratio_key(config), config)
    distinct = tuple(firsts.values())
    with progress("grid", total=len(distinct), enabled=show_progress) as step:
        by_ratios: dict[tuple[float, float], Candidate] = {}
        shown = 0.0  # of the grid: the bar moves with each configuration of a chunk

        def to(position: float) -> None:
            nonlocal shown
            step(position - shown)
            shown = position

        # The library's default is scored in the grid's last block unless the grid has it: the
        # figure marks where it stands, and a block of its own would cost a pass of its own.
        spare = () if any(c.is_default for c in grid) else (KalmanConfig(),)
        fallback = None
        for lo in range(0, len(distinct), GRID_BLOCK):
            chunk = distinct[lo : lo + GRID_BLOCK]
            size = len(chunk)
            last = lo + GRID_BLOCK >= len(distinct)
            scored = scorer.evaluate(
                chunk + (spare if last else ()),
                refined=False,
                done=lambda share, lo=lo, size=size: to(lo + share * size),
            )
            by_ratios.update((_ratio_key(c.config), c) for c in scored[:size])
            fallback = scored[size] if last and spare else fallback
            to(lo + size)
    pool = [dataclasses.replace(by_ratios[_ratio_key(c)], config=c) for c in grid]
    if options.refine:
        pool += _refine(scorer, pool, grid, show_progress=show_progress)
    pool.sort(key=lambda c: (c.score, scorer.merit(c)))
    default = next((c for c in pool if c.config.is_default), fallback)
    return TuneResult(
        options.objective,
        tuple(pool),
        scorer.response_kind,
        len(files),
        # what a recording lost to damage comes first: the scores are of what survived
        sources=tuple(p for t in trials for p in t.inputs.file_problems) + scorer.sources(),
        grid_size=len(grid),
        max_settling_s=options.max_settling_s if options.objective == "noise" else None,
        default=default,
    )


def _ratio_key(config: KalmanConfig) -> tuple[float, float]:
    """Equal for configurations that filter identically (equal ratios to R_measure)."""
    q, q_bias = _ratios(config)
    return (round(q, 9), round(q_bias, 9))


def _ratios(config: KalmanConfig) -> tuple[float, float]:
    return (
        math.log10(config.q_angle / config.r_measure),
        math.log10(config.q_bias / config.r_measure),
    )


def _config_at(x: np.ndarray, r: float) -> KalmanConfig:
    def rounded(value: float) -> float:
        return float(f"{value:.{SIGNIFICANT}g}")

    return KalmanConfig(
        q_angle=rounded(r * 10.0 ** float(x[0])),
        q_bias=rounded(r * 10.0 ** float(x[1])),
        r_measure=rounded(r),
    )


def _refine(
    scorer: _Scorer, pool: list[Candidate], grid, *, show_progress: bool
) -> list[Candidate]:
    """Nelder-Mead from the best few distinct grid candidates, over the log10 ratios
    Q_angle/R and Q_bias/R (the filter depends on nothing else). The searches run in lockstep
    (tiltlog.outputs.nelder_mead): each round scores the point every search waits on in one
    block, each on its own row, for little more than one filter run costs; each search takes
    the same steps as it would alone. The refined candidates are listed as searching one seed
    after another would find them."""
    ranked = sorted((c for c in pool if scorer.merit(c) < 1e9), key=scorer.merit)
    seeds = _distinct(tuple(ranked), REFINE_SEEDS, apart_decades=0.25)
    if not seeds:
        return []
    ratios = np.array([_ratios(c) for c in grid])
    bounds = list(
        zip(
            ratios.min(axis=0) - REFINE_MARGIN_DECADES,
            ratios.max(axis=0) + REFINE_MARGIN_DECADES,
        )
    )
    found: dict[KalmanConfig, Candidate] = {c.config: c for c in pool}
    fresh: set[KalmanConfig] = set()
    asked: list[list[KalmanConfig]] = [[] for _ in seeds]  # each search's points, in order
    searches = []
    for seed in seeds:
        x0 = np.array(_ratios(seed.config))
        simplex = np.array([x0, x0 + [0.5, 0.0], x0 + [0.0, 0.5]])
        searches.append(
            nelder_mead(
                np.clip(simplex, *np.array(bounds).T),
                bounds,
                maxfev=REFINE_EVALUATIONS,
                xatol=10.0**-SIGNIFICANT,
                fatol=1e-6,
            )
        )
    with progress("refining", total=len(seeds) * REFINE_EVALUATIONS, enabled=show_progress) as step:

        def evaluate(points: list[tuple[int, np.ndarray]]) -> list[float]:
            configs = [_config_at(x, seeds[k].config.r_measure) for k, x in points]
            for (k, _x), config in zip(points, configs):
                asked[k].append(config)
            missing = tuple(dict.fromkeys(c for c in configs if c not in found))
            if missing:
                for candidate in scorer.evaluate(missing, refined=True):
                    found[candidate.config] = candidate
                fresh.update(missing)
                step(len(missing))
            return [scorer.merit(found[c]) for c in configs]

        minimize_together(searches, evaluate)
    new: list[Candidate] = []
    for config in (c for sequence in asked for c in sequence):
        if config in fresh:
            fresh.discard(config)
            new.append(found[config])
    return new


# ---- the report -------------------------------------------------------------------------------


def _seconds(value: float) -> str:
    return f"{value:.3f} s" if math.isfinite(value) else "never"


def _degrees(value: float) -> str:
    return f"{value:.4f}°" if math.isfinite(value) else "—"


def _options_text(config: KalmanConfig) -> str:
    return f"--q {config.q_angle:.6g} --q-bias {config.q_bias:.6g} --r {config.r_measure:.6g}"


def record_command(config: KalmanConfig) -> str:
    """The command that records with this configuration on the board."""
    return f"tiltlog record --port auto {_options_text(config)}"


def no_winner_sentence(result: TuneResult) -> str:
    """Why a tune has no best configuration (one sentence)."""
    if result.max_settling_s is not None:
        front = result.pareto()
        fastest = f"; the fastest found settles in {front[0].response_s:.3f} s" if front else ""
        return (
            f"No configuration found responds within {result.max_settling_s:g} s"
            f"{fastest}; allow a longer --max-settling or widen the search (--q, --q-bias, --r)."
        )
    return (
        "No configuration settles within these recordings; record longer or widen the "
        "search (--q, --q-bias, --r)."
    )


def format_tune(result: TuneResult, *, top: int = 10) -> str:
    best = result.best
    kind = result.response_kind
    refined = sum(c.refined for c in result.candidates)
    searched = f"{result.grid_size} on the grid" + (f", {refined} refined" if refined else "")
    lines = [
        f"Objective '{result.objective}' over {result.trials} recording(s), "
        f"{len(result.candidates)} configurations ({searched}):",
        *(f"  {s}" for s in result.sources),
        "",
    ]
    if best is None:
        lines.append("No configuration can win: see why below, and the trade-off that exists.")
    else:
        extra = ""
        if best.rmse_deg is not None:
            extra += f", RMSE vs truth {best.rmse_deg:.4f}°"
        if best.reference_error_deg is not None:
            extra += f", reference error {best.reference_error_deg:.4f}°"
        lines += [
            "Best configuration" + (" (refined off the grid)" if best.refined else "") + ":",
            f"  {_options_text(best.config)}",
            f"  noise {_degrees(best.noise_deg)}, {kind} {_seconds(best.response_s)}{extra}",
            "",
            f"Top {min(top, len(result.ranked))} (nearly equal filters listed once):",
        ]
        for c in _distinct(result.ranked, top):
            lines.append(
                f"  {config_label(c.config):<34} score {c.score:.5g}  noise "
                f"{_degrees(c.noise_deg)}  {kind} {_seconds(c.response_s)}"
            )
    exclusions = result.exclusions()
    if exclusions:
        reasons = "; ".join(f"{n} {why}" for why, n in exclusions.most_common())
        lines.append(
            f"Excluded {sum(exclusions.values())} of {len(result.candidates)} (cannot win): "
            f"{reasons}."
        )
    front = _thin(result.pareto(), 15)
    lines += ["", f"Trade-off (Pareto front: noise against {kind} time):"]
    if not front:
        lines.append("  (no configuration could be judged)")
    for c in front:
        mark = "" if c.excluded is None else "  (too slow)"
        lines.append(
            f"  {_seconds(c.response_s):>9}  {_degrees(c.noise_deg)}  {config_label(c.config)}"
            f"{mark}"
        )
    if best is not None:
        lines += ["", "Record with it on the board:", f"  {record_command(best.config)}"]
    return "\n".join(lines)


def _distinct(
    candidates: tuple[Candidate, ...], count: int, *, apart_decades: float = 0.02
) -> list[Candidate]:
    """The first count candidates whose filters differ: Q_angle/R or Q_bias/R by more than
    ``apart_decades`` in log10 (0.02: 5 %) from every one listed before."""
    listed: list[Candidate] = []
    for c in candidates:
        x = np.array(_ratios(c.config))
        if all(np.max(np.abs(x - np.array(_ratios(o.config)))) > apart_decades for o in listed):
            listed.append(c)
            if len(listed) == count:
                break
    return listed


def _thin(front: list[Candidate], count: int) -> list[Candidate]:
    """At most count points of the front, spread evenly along it (its ends kept)."""
    if len(front) <= count:
        return front
    keep = np.unique(np.linspace(0, len(front) - 1, count).round().astype(int))
    return [front[i] for i in keep]
