"""The replay engine: any filter configuration over any recording → the study's metrics.

prepare() turns a recording into filter inputs from the lossless raw counts (accelerometer
angle, bias-corrected rate of the tilt axis, dt from the device clock); replay_recording()
runs the baselines (accelerometer, gyro integration, the board's own filter), the Kalman
configurations (a sweep is one vectorised pass) and, if asked, a complementary filter, then the
metrics the session's experiment calls for. It also re-runs the board's filter in float32 from
the recording's HELLO and says how closely that reproduces the board's angle.

With ``restart_at_holds`` it also scores the study's Exp 3 procedure: the study explains its
error growing with the angle by its filter calibrating anew at each angle, with only the Tukey
rule taking that start-up out of each hold's mean (paper 5.3.2). The Kalman configurations (and
the board's filter, from its HELLO) are run once more, each started afresh at the first sample of
each hold from the TKJ library's start, angle 0 (tiltlog.estimation.restarts; docs/replay.md says
why), and the accuracy metric is computed over those series into
``metrics["accuracy_restarted"]``, beside the continuous filter's ``metrics["accuracy"]``.

A sweep runs in blocks of configurations sized to a memory budget (tiltlog.estimation.blocks):
each block is filtered in one pass, scored for all its configurations at once
(tiltlog.metrics.registry.compute_estimate_metrics) and handed to an optional ``series``
callback (the MCAP and CSV writers stream it to disk), then dropped, so memory follows the
samples and the budget, not the number of configurations. The Kalman series are kept in the
result only when they all fit in half the budget (``keep_series``).

Pure computation over arrays: no printing, no files written (tiltlog.outputs does that). A long
replay says how far it has got only through an optional callback, ``progress(stage, done,
total)``: "filtering" counts the configurations filtered and scored (then each other filter),
"scoring" the baselines' metrics; a few calls per block, none per sample.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from tiltlog.errors import ConfigError, DataError, ReplayError
from tiltlog.estimation.angles import unwrap_deg, wrapped_difference
from tiltlog.estimation.baselines import ComplementaryConfig, complementary_filter
from tiltlog.estimation.blocks import DEFAULT_BUDGET_BYTES, MIN_BUDGET_BYTES, block_sizes
from tiltlog.estimation.restarts import START_ZERO, restarted_kalman, segments_within
from tiltlog.estimation.sweep import config_label
from tiltlog.experiments import Experiment
from tiltlog.kalman import (
    KalmanConfig,
    board_acc_angle,
    board_dt,
    board_gyro_rate,
    board_replica,
    kalman_filter,
    usable_cores,
)
from tiltlog.metrics.holds import Hold, HoldAccuracy, hold_accuracy_rows
from tiltlog.metrics.noise import Window, settled_window, settled_windows
from tiltlog.metrics.references import recording_holds
from tiltlog.metrics.registry import (
    METRICS,
    MetricInputs,
    compute_estimate_metrics,
    compute_metrics,
    metric_names,
    resolve_holds,
)
from tiltlog.metrics.rows import EstimateBlock
from tiltlog.recording.reader import Recording
from tiltlog.recording.session import Session
from tiltlog.wire import units
from tiltlog.wire.device_info import AXES, DeviceInfo, DeviceSpan

FILTERS = ("kalman", "complementary", "ahrs")  # ahrs: roll from a full AHRS (imufusion)

# progress(stage, done, total): see the module docstring (tiltlog.outputs.progress draws it)
Progress = Callable[[str, float, "float | None"], None]
# series(labels, angles, bias): one block of Kalman series, angles (k, n) in degrees as scored
# (continuous when the replay unwraps), bias (k, n) °/s or None; the arrays are reused for the
# next block, so a callback writes or copies what it needs before it returns.
SeriesSink = Callable[[tuple[str, ...], np.ndarray, "np.ndarray | None"], None]


@dataclass(frozen=True, kw_only=True)
class ReplayOptions:
    configs: tuple[KalmanConfig, ...] = (KalmanConfig(),)
    filters: tuple[str, ...] = ("kalman",)
    alpha: float = 0.98  # complementary filter
    precision: str = "float64"
    metrics: tuple[str, ...] | None = None  # None: the experiment's defaults
    unwrap: bool | None = None  # None: unwrap for the wheel, where the angle passes ±180°
    # noise counts from this device second for every estimate; None: each estimate from the
    # end of its own filter's start-up (the baselines from the board's), per boot
    score_from_s: float | None = None
    # bytes the Kalman series of one block may take (tiltlog.estimation.blocks)
    memory_budget_bytes: int = DEFAULT_BUDGET_BYTES
    # the study's Exp 3 procedure as well: accuracy of the filters restarted at each hold
    # (metrics["accuracy_restarted"]; the module docstring)
    restart_at_holds: bool = False

    def __post_init__(self) -> None:
        unknown = [f for f in self.filters if f not in FILTERS]
        if unknown:
            raise ConfigError(f"Unknown filter {unknown[0]!r}; choose from {', '.join(FILTERS)}.")
        if not self.configs and "kalman" in self.filters:
            raise ConfigError("The Kalman filter needs at least one configuration.")
        ComplementaryConfig(alpha=self.alpha)  # validates alpha
        if self.score_from_s is not None and not self.score_from_s >= 0:
            raise ConfigError(f"--from must be 0 s or later, not {self.score_from_s:g} s.")
        if self.memory_budget_bytes < MIN_BUDGET_BYTES:
            raise ConfigError(
                f"The memory budget must be at least {MIN_BUDGET_BYTES >> 20} MB, not "
                f"{self.memory_budget_bytes} bytes."
            )


@dataclass(frozen=True)
class ReplayInputs:
    """One recording's samples as filter inputs (row i = i-th sample)."""

    path: Path
    session: Session
    device: DeviceInfo  # the latest device record: names and axes for reports
    spans: tuple[DeviceSpan, ...]  # each boot (and device record) with its own calibration
    t: np.ndarray  # s, device clock since the first sample
    device_time_ns: np.ndarray  # the same, in integer ns (monotonic across board resets)
    dt: np.ndarray  # s, the interval ending at each sample (dt[0] = 0, unused)
    acc_angle: np.ndarray  # degrees, atan2 of the configured axes
    gyro_rate: np.ndarray  # °/s, the configured axis and sign, its boot's calibrated bias removed
    gyro_xyz: np.ndarray  # (n, 3) °/s, bias not removed
    raw: np.ndarray  # (n, 7) int16 as recorded
    t_us: np.ndarray
    boot: np.ndarray
    seq: np.ndarray
    board_angle: np.ndarray  # float32, the board's own filter
    truth: np.ndarray | None  # degrees, aligned to the samples; None for real hardware
    holds: tuple[Hold, ...]
    references: tuple[float, ...]
    frames_lost: int  # from the link summary
    # samples the file lost to damage (tiltlog.recording.reader) and its one-sentence problems
    samples_lost_to_damage: int = 0
    file_problems: tuple[str, ...] = ()


@dataclass(frozen=True)
class BoardMatch:
    """How closely a host replay of the board's filter reproduces the board's angle."""

    precision: str  # of the replay that matched best: float32 (an RP2040) or float64 (sim)
    compared: int
    identical: int  # bit-for-bit equal float32 angles
    max_abs_diff_deg: float
    rms_diff_deg: float
    frames_lost: int  # on the link: samples the board filtered that the host never got
    samples_lost_to_damage: int = 0  # in the file: the same consequence for the reproduction
    per_boot: tuple[tuple[int, int, int], ...] = ()  # (boot, compared, identical) per stretch

    def sentence(self) -> str:
        share = 100.0 * self.identical / self.compared if self.compared else 0.0
        text = (
            f"host replay of the board's filter ({self.precision}): {share:.1f} % of "
            f"{self.compared} "
            f"samples bit-identical, max |difference| {self.max_abs_diff_deg:.3g}°, "
            f"RMS {self.rms_diff_deg:.3g}°"
        )
        if len(self.per_boot) > 1:
            text += " (" + ", ".join(
                f"boot {b}: {100.0 * same / count if count else 0.0:.1f} %"
                for b, count, same in self.per_boot
            ) + ")"  # fmt: skip
        if self.frames_lost:
            text += f" ({self.frames_lost} frames lost on the link: the board's state differs)"
        if self.samples_lost_to_damage:
            text += (
                f" ({self.samples_lost_to_damage} samples lost to damage in the file: the "
                "board's state differs after them)"
            )
        return text


@dataclass(frozen=True)
class TrialResult:
    path: Path
    experiment: Experiment
    trial: int
    n_samples: int
    duration_s: float
    labels: tuple[str, ...]  # the Kalman estimates, in config order
    configs: tuple[KalmanConfig, ...]
    metrics: dict
    board_match: BoardMatch | None
    warnings: tuple[str, ...]
    settled_s: float  # the baselines' noise window starts here (the board filter's start-up)
    noise_from_s: dict  # estimate -> device second its noise window starts (then per boot)
    noise_window: str  # how the windows were chosen, for the report
    # every estimate scored, in report order: the baselines, the Kalman labels, the other filters
    names: tuple[str, ...]
    # name -> angle series (not in JSON): the baselines always, the Kalman configurations when
    # kept (ReplayOptions' budget; a sweep too large for it streams them to ``series`` instead)
    estimates: dict = field(repr=False)
    bias: dict = field(repr=False)  # Kalman label -> final bias estimate, °/s
    bias_series: dict = field(repr=False)  # Kalman label -> bias at each sample, °/s, when kept
    t: np.ndarray = field(repr=False)


def prepare(recording: Recording) -> ReplayInputs:
    """Filter inputs from a recording's raw counts (the lossless source)."""
    device = recording.require_device()
    samples = recording.load_samples()
    spans = recording.device_spans(samples)
    session = Session.from_metadata(recording.session)
    t = samples.time_s
    truth_rec = recording.load_truth()
    recording.release_payload()  # the columns are loaded: the frames need not stay in memory
    truth = None
    if truth_rec is not None and len(truth_rec.angle_deg):
        truth, _rate = truth_rec.aligned_to(samples.device_time_ns)
    del truth_rec
    inputs = ReplayInputs(
        path=recording.path,
        session=session,
        device=device,
        spans=spans,
        t=t,
        device_time_ns=samples.device_time_ns,
        dt=units.sample_intervals_s(samples.device_time_ns),
        acc_angle=units.per_span(units.acc_angle_deg, samples.raw, spans),
        gyro_rate=units.per_span(units.tilt_rate_dps, samples.raw, spans),
        gyro_xyz=units.per_span(units.gyro_dps, samples.raw, spans),
        raw=samples.raw,
        t_us=samples.t_us,
        boot=samples.boot,
        seq=samples.seq,
        board_angle=samples.board_angle,
        truth=truth,
        holds=recording_holds(t, truth, recording.load_markers()),
        references=session.ref_angles,
        frames_lost=int(recording.link_summary.get("frames_lost", "0") or 0),
        samples_lost_to_damage=sum(x.count or 0 for x in recording.sample_losses()),
        file_problems=tuple(recording.problems()),
    )
    return_freed_memory()
    return inputs


def replay_recording(
    inputs: ReplayInputs,
    options: ReplayOptions = ReplayOptions(),
    *,
    progress: Progress | None = None,
    series: SeriesSink | None = None,
    with_bias: bool = False,
    keep_series: bool | None = None,
) -> TrialResult:
    """Runs every estimate and the metrics; see the module docstring.

    ``series`` hears each block of Kalman series (SeriesSink), with the bias estimates when
    ``with_bias``. ``keep_series``: keep the Kalman series (and their bias) in the result;
    None keeps them when they all fit in half the memory budget."""
    unwrap = unwraps(inputs, options)
    configs, labels = kalman_configs(options), kalman_labels(options)
    n = len(inputs.t)
    if keep_series is None:  # the angles and their bias, 8 bytes a sample each
        keep_series = n * len(configs) * 16 <= options.memory_budget_bytes // 2
    others = [name for name in ("ahrs", "complementary") if name in options.filters]
    filtering = _Stage(progress, "filtering", len(configs) + len(others))
    baselines = _baselines(inputs, options, unwrap, filtering)
    windows, window_text, warnings = noise_windows(inputs, dict(zip(labels, configs)),
                                                   [*baselines, *labels],
                                                   options.score_from_s)  # fmt: skip
    truth = inputs.truth
    if truth is not None and unwrap:
        truth = unwrap_deg(truth)
    names = _metric_names(inputs, options, truth)
    # the baselines first: their metrics check the recording itself (a step to measure, a
    # motion to fit), so a recording that cannot be scored says so before any sweep runs
    scoring = _Stage(progress, "scoring", 1)
    metrics = _metrics(inputs, [m for m in names if m != "drift"], baselines, None, windows,
                       truth)  # fmt: skip
    scoring.advance()
    restarts = None
    if options.restart_at_holds:  # before the sweep: a recording without holds says so first
        holds = resolve_holds(_metric_inputs(inputs, baselines, windows, truth, lookup=baselines))
        restarts = restart_plan(inputs, holds)
    kalman = _KalmanRun(labels=labels)
    if configs:
        kalman = _kalman_blocks(inputs, options, labels, unwrap, windows, truth, names, baselines,
                                series=series, with_bias=with_bias or keep_series,
                                keep=keep_series, filtering=filtering,
                                restarts=restarts)  # fmt: skip
    if "drift" in names:  # beside the gyro's drift, the (first) Kalman filter's bias estimate
        first_bias = kalman.final_bias.get(labels[0]) if labels else None
        metrics.update(_metrics(inputs, ["drift"], baselines, first_bias, windows, truth))
    metrics = _merged({m: metrics[m] for m in names}, kalman.metrics, _order(baselines, labels))
    _check_accuracy(inputs, metrics)
    if restarts is not None:
        restarted = {"board": _board_restarted(inputs, restarts, options.precision),
                     **kalman.restarted}  # fmt: skip
        metrics = _with_restarted(metrics, restarted)
    axis = metrics.get("axis")
    if axis is not None and getattr(axis, "status", "") == "mismatch":
        warnings.append(axis.message)
    warnings[:0] = inputs.file_problems  # first: every figure below is of what survived
    warnings.extend(saturation_warnings(inputs))
    warnings.extend(boot_warnings(inputs))
    t = inputs.t
    estimates = {name: baselines[name] for name in ("acc", "gyro", "board") if name in baselines}
    estimates.update(kalman.kept)
    estimates.update({name: baselines[name] for name in others})
    return TrialResult(
        path=inputs.path,
        experiment=inputs.session.experiment,
        trial=inputs.session.trial,
        n_samples=len(t),
        duration_s=float(t[-1]) if len(t) else 0.0,
        labels=labels,
        configs=configs,
        metrics=metrics,
        board_match=board_reproduction(inputs),
        warnings=tuple(warnings),
        settled_s=_first_time(t, windows.get("acc")),
        noise_from_s={name: _first_time(t, w) for name, w in windows.items()},
        noise_window=window_text,
        names=_order(baselines, labels),
        estimates=estimates,
        bias=kalman.final_bias,
        bias_series=kalman.kept_bias,
        t=t,
    )


def kalman_configs(options: ReplayOptions) -> tuple[KalmanConfig, ...]:
    """The Kalman configurations a replay runs (none when the Kalman filter is not asked for)."""
    return options.configs if "kalman" in options.filters else ()


def kalman_labels(options: ReplayOptions) -> tuple[str, ...]:
    """Their estimate names, in order: "kalman" for one, "kalman[q=…,qb=…,r=…]" in a sweep."""
    configs = kalman_configs(options)
    return tuple(_kalman_name(c, len(configs)) for c in configs)


def unwraps(inputs: ReplayInputs, options: ReplayOptions = ReplayOptions()) -> bool:
    """Whether estimates are made continuous: as asked, else as the experiment does (the wheel
    turns through ±180°)."""
    return options.unwrap if options.unwrap is not None else inputs.session.experiment.unwraps


def filter_rows(
    inputs: ReplayInputs,
    configs: tuple[KalmanConfig, ...],
    *,
    precision: str = "float64",
    unwrap: bool = False,
    with_bias: bool = False,
    buffers: tuple[np.ndarray, np.ndarray | None] | None = None,
) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
    """The Kalman configurations over a recording as rows (configuration, sample): the angles
    in degrees, the bias estimates when ``with_bias`` (else None), and each configuration's
    final bias (°/s). One vectorised pass per boot: the filters start over at each boot's first
    sample, as the board's does (replay and tune). ``buffers`` (angles, bias) are reused when
    given (a sweep's blocks)."""
    if buffers is None:
        buffers = _block_buffers(len(inputs.t), len(configs), with_bias, precision)
    return _filter_block(inputs, configs, precision, unwrap, buffers)


def _per_span(inputs: ReplayInputs, estimate) -> np.ndarray:
    """``estimate(span)`` for each boot, concatenated: a filter that starts over at each."""
    return np.concatenate([np.asarray(estimate(s), dtype=np.float64)
                           for s in inputs.spans])  # fmt: skip


class _Stage:
    """One stage's calls to a progress callback: done only grows, and ends at total."""

    def __init__(self, progress: Progress | None, name: str, total: int) -> None:
        self._progress = progress
        self.name = name
        self.total = total
        self.done = 0
        if progress is not None:
            progress(name, 0, total)

    def advance(self, n: int = 1) -> None:
        self.to(self.done + n)

    def to(self, done: int) -> None:
        done = min(done, self.total)
        if self._progress is not None and done > self.done:
            self._progress(self.name, done, self.total)
        self.done = max(done, self.done)


def _order(baselines: dict, labels: tuple[str, ...]) -> tuple[str, ...]:
    """Report order: the accelerometer, gyro and board baselines, the Kalman configurations,
    then the other filters (as the estimates have always been listed)."""
    first = [name for name in ("acc", "gyro", "board") if name in baselines]
    rest = [name for name in baselines if name not in first]
    return (*first, *labels, *rest)


def _baselines(
    inputs: ReplayInputs, options: ReplayOptions, unwrap: bool, filtering: _Stage
) -> dict[str, np.ndarray]:
    """The estimates that are not a Kalman configuration of the sweep: the accelerometer angle,
    the integrated gyro, the board's own filter, and the other filters asked for."""
    board = inputs.board_angle.astype(np.float64)
    estimates = {
        "acc": unwrap_deg(inputs.acc_angle) if unwrap else inputs.acc_angle,
        "gyro": units.gyro_angle_deg(
            inputs.device_time_ns, inputs.boot, inputs.acc_angle, inputs.gyro_rate
        ),  # fmt: skip
        "board": unwrap_deg(board) if unwrap else board,
    }
    if "ahrs" in options.filters:
        estimates["ahrs"] = _ahrs_tilt(inputs, unwrap)
        filtering.advance()
    if "complementary" in options.filters:
        config = ComplementaryConfig(alpha=options.alpha)
        estimates["complementary"] = _per_span(
            inputs,
            lambda s: complementary_filter(inputs.acc_angle[s.lo : s.hi],
                                           inputs.gyro_rate[s.lo : s.hi], inputs.dt[s.lo : s.hi],
                                           config, unwrap_output=unwrap),
        )  # fmt: skip
        filtering.advance()
    return estimates


@dataclass
class _KalmanRun:
    """What the blocks of a sweep leave behind: their metrics and final biases, and the series
    when they are kept."""

    labels: tuple[str, ...]
    metrics: dict = field(default_factory=dict)  # metric -> {label: result}
    final_bias: dict = field(default_factory=dict)  # label -> °/s
    kept: dict = field(default_factory=dict)  # label -> angle series
    kept_bias: dict = field(default_factory=dict)  # label -> bias series
    restarted: dict = field(default_factory=dict)  # label -> HoldAccuracy of each hold, restarted


def _kalman_blocks(inputs, options, labels, unwrap, windows, truth, names, baselines, *, series,
                   with_bias, keep, filtering, restarts=None) -> _KalmanRun:  # fmt: skip
    """The sweep in blocks within the memory budget: each filtered, scored for all its
    configurations at once, handed to ``series``, then dropped (or kept). With ``restarts``
    (a RestartPlan) each block is also run restarted at each hold, in one pass, and scored."""
    configs = options.configs
    n = len(inputs.t)
    # the restarted series are one more (k, n) float64 array per block
    per_value = 8 * ((2 if with_bias else 1) + (restarts is not None))
    # blocks small enough that a long sweep's bar moves (~PROGRESS_STEPS of them), never so
    # small that the filter loses its speed (it runs many configurations side by side)
    steps = max(MIN_BLOCK, -(-len(configs) // PROGRESS_STEPS))
    budget = min(block_budget(inputs, baselines, options.memory_budget_bytes),
                 steps * max(1, n) * per_value)  # fmt: skip
    sizes = block_sizes(len(configs), n, bytes_per_value=per_value, budget_bytes=budget)
    run = _KalmanRun(labels=labels)
    per_estimate = [name for name in names if METRICS[name].per_estimate]
    # one allocation for every block (a smaller one uses its first rows): a new one for a
    # block of another size would be allocated while the last is still held
    buffers = None if keep else _block_buffers(n, max(sizes), with_bias, options.precision)
    lo = 0
    for size in sizes:
        block_configs, block_labels = configs[lo : lo + size], labels[lo : lo + size]
        if keep:
            rows = _block_buffers(n, size, with_bias, options.precision)
        else:
            rows = tuple(None if b is None else b[:size] for b in buffers)
        angle, bias, final_bias = filter_rows(inputs, block_configs, precision=options.precision,
                                              unwrap=unwrap, buffers=rows)  # fmt: skip
        run.final_bias.update(zip(block_labels, final_bias.tolist()))
        metric_inputs = _metric_inputs(inputs, EstimateBlock(block_labels, angle), windows,
                                       truth, lookup=baselines)  # fmt: skip
        try:
            scored = compute_estimate_metrics(per_estimate, metric_inputs)
        except DataError as err:  # the metric cannot be computed on this recording: say which
            raise ReplayError(f"{inputs.path}: {err}") from err
        for name, by_label in scored.items():
            run.metrics.setdefault(name, {}).update(by_label)
        if restarts is not None:
            rows = restarted_kalman(inputs.acc_angle, inputs.gyro_rate, inputs.dt, block_configs,
                                    restarts.segments, start=START_ZERO,
                                    precision=options.precision)  # fmt: skip
            run.restarted.update(zip(block_labels, restarted_accuracy(inputs, rows, restarts)))
        if series is not None:
            series(block_labels, angle, bias)
        if keep:
            for i, label in enumerate(block_labels):
                run.kept[label] = angle[i]
                if bias is not None:
                    run.kept_bias[label] = np.asarray(bias[i], dtype=np.float64)
        filtering.advance(size)
        lo += size
    return run


def block_budget(inputs: ReplayInputs, baselines: dict, budget: int) -> int:
    """What one block of a sweep's series may take: the memory budget less what the replay
    holds whatever the sweep (the recording's columns, the baselines, the metrics' scratch),
    so that the whole replay, not its blocks alone, follows ``--memory``. At least one
    configuration a block runs however little is left (block_sizes)."""
    arrays = {id(a): a for a in (*vars(inputs).values(), *baselines.values())
              if isinstance(a, np.ndarray)}  # fmt: skip
    held = sum(a.nbytes for a in arrays.values())
    held += SCRATCH_ROWS * usable_cores() * len(inputs.t) * 8
    return max(0, budget - held)


# float64 rows of scratch per core the metric kernels keep while a sweep runs (the noise
# kernels' workspace: unwrapped, gathered and kept values, tiltlog.metrics.kernels._workspace)
SCRATCH_ROWS = 3


def return_freed_memory() -> None:
    """Hands the C heap's free pages back to the system (glibc's malloc_trim): the loader's
    thousands of freed batches stay resident otherwise (half a gigabyte an hour at 1 kHz) and
    count against the memory budget as if still in use. Nothing where that call is missing."""
    global _malloc_trim
    if _malloc_trim is None:
        try:
            import ctypes

            _malloc_trim = ctypes.CDLL("libc.so.6").malloc_trim
        except (OSError, AttributeError):
            _malloc_trim = False
    if _malloc_trim:
        _malloc_trim(0)


_malloc_trim = None


@dataclass(frozen=True)
class RestartPlan:
    """Where a restarted filter runs (ReplayOptions.restart_at_holds): each hold's samples, and
    the segments the filter is restarted over (the holds, cut where a boot starts: the
    continuous filter starts over there too)."""

    holds: tuple[Hold, ...]
    ranges: tuple[tuple[int, int], ...]  # each hold's samples [lo, hi), sorted and disjoint
    segments: tuple[tuple[int, int], ...]


def restart_plan(inputs: ReplayInputs, holds) -> RestartPlan:
    """The holds' sample ranges, as hold_accuracy selects them (start_s <= t <= end_s). A hold
    from a marker lasts until the next marker, both ends included: their shared sample is the
    next hold's first, where its filter restarts, so the earlier hold ends before it."""
    if not holds:
        raise ConfigError(
            f"{inputs.path} has no holds to restart the filter at (no reference markers, no "
            "still stretch in the truth or the sensor), so leave out --restart-at-holds for it."
        )
    t = inputs.t
    ranges = [[int(np.searchsorted(t, h.start_s, side="left")),
               int(np.searchsorted(t, h.end_s, side="right"))] for h in holds]  # fmt: skip
    for this, following in zip(ranges, ranges[1:]):
        this[1] = min(this[1], following[0])
    for hold, (lo, hi) in zip(holds, ranges):
        if hi - lo < 2:
            raise ReplayError(
                f"{inputs.path}: the hold from {hold.start_s:g} s to {hold.end_s:g} s holds "
                "fewer than 2 samples."
            )
    kept = tuple((lo, hi) for lo, hi in ranges)
    boots = [s.lo for s in inputs.spans]
    return RestartPlan(tuple(holds), kept, tuple(segments_within(kept, boots)))


def restarted_accuracy(
    inputs: ReplayInputs, rows: np.ndarray, plan: RestartPlan
) -> list[tuple[HoldAccuracy, ...]]:
    """The accuracy metric of each restarted row (k, n): each hold scored on its own slice, as
    the metric kernels unwrap a whole row and the NaN between the holds would spoil the later
    holds."""
    t = inputs.t
    per_hold = [hold_accuracy_rows(t[lo:hi], rows[:, lo:hi], (hold,))
                for hold, (lo, hi) in zip(plan.holds, plan.ranges)]  # fmt: skip
    return [tuple(scored[k][0] for scored in per_hold) for k in range(rows.shape[0])]


def _board_restarted(inputs: ReplayInputs, plan: RestartPlan, precision: str):
    """The board's filter (each boot's HELLO parameters) restarted at each hold, on the
    replay's inputs, scored like the Kalman configurations."""
    row = np.full((1, len(inputs.t)), np.nan)
    by_config: dict[KalmanConfig, list[tuple[int, int]]] = {}
    for lo, hi in plan.segments:  # within one span each: segments_within cut them there
        span = next(s for s in inputs.spans if s.lo <= lo < s.hi)
        by_config.setdefault(board_config(span.device), []).append((lo, hi))
    for config, segments in by_config.items():
        part = restarted_kalman(inputs.acc_angle, inputs.gyro_rate, inputs.dt, config, segments,
                                start=START_ZERO, precision=precision)  # fmt: skip
        for lo, hi in segments:
            row[0, lo:hi] = part[0, lo:hi]
    return restarted_accuracy(inputs, row, plan)[0]


def _with_restarted(metrics: dict, restarted: dict) -> dict:
    """``metrics`` with "accuracy_restarted" right after "accuracy" (the report's order), or
    last when the continuous accuracy was not asked for."""
    out = {}
    for name, value in metrics.items():
        out[name] = value
        if name == "accuracy":
            out["accuracy_restarted"] = restarted
    out.setdefault("accuracy_restarted", restarted)
    return out


def _block_buffers(n: int, size: int, with_bias: bool, precision: str = "float64"):
    """The block's series as rows (configuration, sample), C-contiguous: what the metrics and
    writers read, one configuration's samples side by side. The kernel writes them directly
    (configuration-major ``out=``); the bias is in the filter state's precision."""
    angle = np.empty((size, n))
    state = np.float32 if precision == "float32" else np.float64
    bias = np.empty((size, n), dtype=state) if with_bias else None
    return angle, bias


def _filter_block(inputs, configs, precision, unwrap, buffers):
    """One block of configurations over every boot (each starts the filter over), into the
    block's rows: (angles, bias or None, final bias per configuration)."""
    angle, bias = buffers
    final_bias = np.zeros(len(configs))
    filtered = False
    for span in inputs.spans:
        if span.hi <= span.lo:
            continue
        part = slice(span.lo, span.hi)
        result = kalman_filter(
            inputs.acc_angle[part],
            inputs.gyro_rate[part],
            inputs.dt[part],
            configs,
            precision=precision,
            unwrap_output=unwrap,
            out=angle.T[part],
            bias_out=None if bias is None else bias.T[part],
        )
        final_bias = result.final_bias
        filtered = True
    if not filtered:
        raise ReplayError(f"{inputs.path} has no samples to filter.")
    return angle, bias, np.asarray(final_bias, dtype=np.float64)


MIN_BLOCK = 64  # configurations; below this the filter is bound by each step's latency
PROGRESS_STEPS = 20

BASELINES = ("acc", "gyro", "board", "complementary", "ahrs")  # scored from the board's window


def noise_windows(
    inputs: ReplayInputs,
    kalman: dict[str, KalmanConfig],
    estimates,
    from_s: float | None = None,
) -> tuple[dict[str, Window], str, list[str]]:
    """Which samples each estimate's noise counts, how they were chosen, and warnings.

    Each Kalman configuration is scored after its own start-up in each boot
    (tiltlog.metrics.noise.settled_window); the baselines after the board filter's (the study's
    "after the Kalman filter adjusted"), from each boot's own parameters. So an estimate's
    window depends on the recording and on itself only, never on the other configurations of
    a sweep. ``from_s`` (--from) gives every estimate the same window instead. ``estimates``
    are the names (or a mapping by name) to choose windows for.
    """
    t = inputs.t
    n = len(t)
    if from_s is not None:
        first = int(np.searchsorted(t, from_s, side="left"))
        if n - first < 4:
            raise ConfigError(
                f"--from {from_s:g} s leaves fewer than 4 samples; {inputs.path} lasts "
                f"{t[-1] if len(t) else 0:.1f} s."
            )
        window = Window(n, ((0, first),) if first else ())
        return {name: window for name in estimates}, f"from {from_s:g} s (--from)", []
    starts = [s.lo for s in inputs.spans]
    board = settled_window(inputs.dt, starts, [board_config(s.device) for s in inputs.spans])
    windows, unsettled = {}, []
    # every configuration's start-up at once (a sweep's hundreds in one compiled loop)
    distinct = list(dict.fromkeys(c for name in estimates if (c := kalman.get(name)) is not None))
    by_config = dict(zip(distinct, settled_windows(inputs.dt, starts, distinct)))
    for name in estimates:
        config = kalman.get(name)
        window = board if config is None else by_config[config]
        if window.count < n / 2:  # too short to leave the start-up out
            unsettled.append((name, float(np.sum(inputs.dt[: window.first]))))
            window = Window.everything(n)
        windows[name] = window
    text = "each after its own filter's start-up" + (" in each boot" if len(starts) > 1 else "")
    warnings = []
    if unsettled:
        texts = list(dict.fromkeys(_estimate_text(name) for name, _ in unsettled))
        names = ", ".join(texts[:3])
        more = f" and {len(texts) - 3} more" if len(texts) > 3 else ""
        needed = max(s for _, s in unsettled)
        warnings.append(
            f"The recording ({t[-1]:.1f} s) is too short to leave out the start-up of "
            f"{names}{more} (up to {needed:.1f} s); their noise figures include it. Record at "
            f"least {2 * needed:.0f} s, or choose the window with --from."
        )
    return windows, text, warnings


def _estimate_text(name: str) -> str:
    return "the board's filter" if name in BASELINES else name


def _first_time(t: np.ndarray, window: Window | None) -> float:
    if not len(t):
        return 0.0
    if window is None or window.first >= len(t):
        return float(t[0])
    return float(t[window.first])


def _metric_names(inputs: ReplayInputs, options: ReplayOptions, truth) -> list[str]:
    names = list(metric_names(inputs.session.experiment, options.metrics))
    if truth is not None and "truth" not in names:
        names.append("truth")
    return names


def _metric_inputs(inputs, estimates, windows, truth, *, lookup, kalman_bias=None) -> MetricInputs:
    return MetricInputs(
        t=inputs.t,
        estimates=estimates,
        lookup=lookup,
        gyro_rate=inputs.gyro_rate,
        gyro_xyz=inputs.gyro_xyz,
        gyro_axis=AXES[inputs.device.gyro_axis],
        gyro_sign=inputs.device.gyro_sign,
        noise_windows=windows,
        kalman_bias_dps=kalman_bias,
        holds=inputs.holds,
        references=inputs.references,
        truth=truth,
    )


def _metrics(inputs, names, baselines, kalman_bias, windows, truth) -> dict:
    """The experiment's metrics (or those asked for) of the baselines, with the recording's own
    figures (drift, the axis check); the truth where there is one."""
    try:
        metric_inputs = _metric_inputs(
            inputs, baselines, windows, truth, lookup=baselines, kalman_bias=kalman_bias
        )
        return compute_metrics(names, metric_inputs)
    except DataError as err:  # the metric cannot be computed on this recording: say which
        raise ReplayError(f"{inputs.path}: {err}") from err


def _merged(metrics: dict, kalman: dict, order: tuple[str, ...]) -> dict:
    """The baselines' metrics with the Kalman blocks' merged in, each per-estimate metric's
    entries in report order."""
    out = {}
    for name, value in metrics.items():
        if name in kalman and isinstance(value, dict):
            both = {**value, **kalman[name]}
            value = {est: both[est] for est in order if est in both}
        out[name] = value
    return out


def _check_accuracy(inputs: ReplayInputs, metrics: dict) -> None:
    if "accuracy" in metrics and not any(
        h.error_deg is not None for holds in metrics["accuracy"].values() for h in holds
    ):
        raise ReplayError(
            f"{inputs.path} has no reference angles for the accuracy metric; record with "
            "--ref-angles 0,30,45,60 (or set reference markers with the digit keys while "
            "recording), or leave accuracy out with --metrics."
        )


def _kalman_name(config: KalmanConfig, count: int) -> str:
    return "kalman" if count == 1 else f"kalman[{config_label(config)}]"


def board_config(device: DeviceInfo) -> KalmanConfig:
    """The board's own filter parameters, as its HELLO reported them."""
    return KalmanConfig(q_angle=device.q_angle, q_bias=device.q_bias, r_measure=device.r_measure)


def board_reproduction(inputs: ReplayInputs) -> BoardMatch | None:
    """The board's own filter re-run from each boot's HELLO parameters, in both precisions.

    A real RP2040 computes in float32 (MicroPython's floats); the simulator runs the same
    firmware on CPython, in float64. Both replays are compared with the board's angles and the
    closer one is reported, with its precision. Each boot restarts the board's filter at its
    first sample (docs/protocol.md); the same restart happens here. Samples lost on the link
    were still filtered on the board, so after a loss the two can differ; the losses are
    reported with the match.
    """
    n = len(inputs.t)
    if n < 2:
        return None
    board = inputs.board_angle.astype(np.float32)
    matches = []
    ticks = {}  # span -> the board's dt in µs, for both precisions
    for precision in ("float32", "float64"):
        if matches and matches[0].identical == n:
            break  # float32 matched every sample: float64 can at best tie, and a tie is float32's
        replayed = np.empty(n, dtype=np.float32)  # the board sends float32 angles
        for k, span in enumerate(inputs.spans):
            lo, hi = span.lo, span.hi
            if hi == lo:
                continue
            if k not in ticks:
                ticks[k] = _board_ticks(inputs, span)
            acc, rate, dt = _board_inputs(inputs, span, precision, ticks[k])
            config = board_config(span.device)
            replayed[lo:hi] = board_replica(acc, rate, dt, config, precision=precision)
        same = replayed == board
        identical = int(np.count_nonzero(same))
        if identical == n:  # every difference is wrap_deg(0.0) = 0.0
            max_abs, rms = 0.0, 0.0
        else:
            diff = wrapped_difference(replayed, board)
            max_abs, rms = float(np.max(np.abs(diff))), float(np.sqrt(np.mean(diff**2)))
        matches.append(
            BoardMatch(
                precision=precision,
                compared=n,
                identical=identical,
                max_abs_diff_deg=max_abs,
                rms_diff_deg=rms,
                frames_lost=inputs.frames_lost,
                samples_lost_to_damage=inputs.samples_lost_to_damage,
                per_boot=tuple(
                    (s.boot, s.hi - s.lo, int(np.count_nonzero(same[s.lo : s.hi])))
                    for s in inputs.spans
                ),
            )
        )
    return max(matches, key=lambda m: (m.identical, -m.max_abs_diff_deg))


def _board_ticks(inputs: ReplayInputs, span: DeviceSpan) -> np.ndarray:
    """dt in µs over one boot as the board's loop takes it: ticks_diff of its own µs clock,
    not the host's unwrap."""
    t_us = inputs.t_us[span.lo : span.hi].astype(np.int64)
    period = span.device.ticks_period
    dt_us = np.diff(t_us, prepend=t_us[:1]) % period
    dt_us[dt_us > period // 2] -= period
    return np.maximum(dt_us, 1)


def _board_inputs(
    inputs: ReplayInputs, span: DeviceSpan, precision: str, dt_us: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The board filter's inputs (acc angle, rate, dt) over one boot as an RP2040 computes them
    (float32) or as the simulator's CPython does (float64), from the raw counts, that boot's
    calibration and the board's own ticks (``dt_us``, _board_ticks, when already known)."""
    device = span.device
    raw = inputs.raw[span.lo : span.hi]
    if dt_us is None:
        dt_us = _board_ticks(inputs, span)
    if precision == "float64":
        # the firmware's own formulas in Python floats: units.py follows them exactly
        lo, hi = span.lo, span.hi
        return inputs.acc_angle[lo:hi], inputs.gyro_rate[lo:hi], dt_us / 1e6
    return (
        board_acc_angle(raw[:, device.acc_num_axis], raw[:, device.acc_den_axis]),
        board_gyro_rate(
            raw[:, units.GX + device.gyro_axis],
            bias_counts=device.gyro_bias_counts[device.gyro_axis],
            lsb_per_dps=device.gyro_lsb_per_dps,
            sign=device.gyro_sign,
        ),
        board_dt(dt_us),
    )


def saturation_warnings(inputs: ReplayInputs) -> list[str]:
    """Sentences for sensors that hit the end of their range: the counts there are clipped."""
    out = []
    gyro = "/".join(f"±{r}" for r in sorted({s.device.gyro_range_dps for s in inputs.spans}))
    accel = "/".join(f"±{r}" for r in sorted({s.device.accel_range_g for s in inputs.spans}))
    for name, cols, full_scale in (
        ("gyro", slice(units.GX, units.GZ + 1), f"{gyro} °/s"),
        ("accelerometer", slice(units.AX, units.AZ + 1), f"{accel} g"),
    ):
        block = inputs.raw[:, cols]
        clipped = 0
        if len(block) and (block.max() >= 32767 or block.min() <= -32768):  # (rare: count)
            clipped = int(np.count_nonzero(np.any((block >= 32767) | (block <= -32768), axis=1)))
        if clipped:
            out.append(
                f"The {name} saturated on {clipped} samples (its range is {full_scale}): "
                f"angles through those stretches are wrong; set a larger range in "
                f"firmware/config.py for motions this fast."
            )
    return out


# A board's zero-rate offset hardly changes between boots (a few tenths of a °/s with the die's
# temperature); a jump larger than this between calibrations means the board moved during one.
CALIBRATION_JUMP_DPS = 1.0


def boot_warnings(inputs: ReplayInputs) -> list[str]:
    """Sentences for boots whose calibration cannot be trusted: no HELLO of their own, or a
    gyro bias far from the previous boot's (the board moved while it calibrated)."""
    out = []
    for previous, span in zip(inputs.spans, inputs.spans[1:]):
        if span.boot == previous.boot:
            continue
        if not span.own:
            out.append(
                f"Boot {span.boot} has no HELLO of its own (it was lost on the link): its "
                f"samples are converted with boot {previous.boot}'s calibration, whose gyro bias "
                "is probably wrong for it."
            )
            continue
        axis = span.device.gyro_axis
        jump = abs(
            span.device.gyro_bias_counts[axis] - previous.device.gyro_bias_counts[axis]
        ) / float(span.device.gyro_lsb_per_dps)
        if jump > CALIBRATION_JUMP_DPS:
            out.append(
                f"Boot {span.boot}'s gyro calibration differs from boot {previous.boot}'s by "
                f"{jump:.1f} °/s on the {AXES[axis]} axis: the board was probably moving while it "
                f"calibrated after the reset, so the gyro angle and the filters in boot "
                f"{span.boot} are off (from {inputs.t[span.lo]:.1f} s); keep the board still for "
                "the first second after a reset."
            )
    return out


def _ahrs_tilt(inputs: ReplayInputs, unwrap: bool) -> np.ndarray:
    """The tilt angle from a full-orientation AHRS (tiltlog.estimation.baselines.orientation,
    imufusion): roll for a tilt about x, pitch about y — the study's named future work."""
    from tiltlog.estimation.baselines import orientation

    device = inputs.device
    if device.gyro_axis not in (0, 1):
        raise ReplayError(
            "The ahrs filter gives roll (x) and pitch (y); this board tilts "
            f"about {AXES[device.gyro_axis]}."
        )

    def tilt(span: DeviceSpan) -> np.ndarray:
        lo, hi = span.lo, span.hi
        accel = units.accel_g(inputs.raw[lo:hi], span.device)
        result = orientation(inputs.gyro_xyz[lo:hi], accel, inputs.dt[lo:hi])
        return span.device.gyro_sign * np.asarray(
            result.roll if device.gyro_axis == 0 else result.pitch, dtype=np.float64
        )

    angle = _per_span(inputs, tilt)  # the AHRS starts over at each boot
    return unwrap_deg(angle) if unwrap else angle
