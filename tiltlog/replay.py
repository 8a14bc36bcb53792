"""The replay engine: any filter configuration over any recording → the study's metrics.

prepare() turns a recording into filter inputs from the lossless raw counts (accelerometer
angle, bias-corrected rate of the tilt axis, dt from the device clock); replay_recording()
runs the baselines (accelerometer, gyro integration, the board's own filter), the Kalman
configurations (a sweep is one vectorised pass) and, if asked, a complementary filter, then the
metrics the session's experiment calls for. It also re-runs the board's filter in float32 from
the recording's HELLO and says how closely that reproduces the board's angle.

Pure computation over arrays: no printing, no files written (tiltlog.outputs does that).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from tiltlog.errors import ConfigError, ReplayError
from tiltlog.estimation.angles import unwrap_deg, wrapped_difference
from tiltlog.estimation.baselines import ComplementaryConfig, complementary_filter
from tiltlog.estimation.sweep import config_label
from tiltlog.experiments import Experiment
from tiltlog.kalman import (
    KalmanConfig,
    KalmanResult,
    board_acc_angle,
    board_dt,
    board_gyro_rate,
    kalman_filter,
)
from tiltlog.metrics.holds import Hold
from tiltlog.metrics.noise import kalman_convergence
from tiltlog.metrics.references import recording_holds
from tiltlog.metrics.registry import MetricInputs, compute_metrics, metric_names
from tiltlog.recording.reader import Recording
from tiltlog.recording.session import Session
from tiltlog.wire import units
from tiltlog.wire.clock import boot_spans
from tiltlog.wire.device_info import AXES, DeviceInfo

FILTERS = ("kalman", "complementary", "ahrs")  # ahrs: roll from a full AHRS (imufusion)


@dataclass(frozen=True, kw_only=True)
class ReplayOptions:
    configs: tuple[KalmanConfig, ...] = (KalmanConfig(),)
    filters: tuple[str, ...] = ("kalman",)
    alpha: float = 0.98  # complementary filter
    precision: str = "float64"
    metrics: tuple[str, ...] | None = None  # None: the experiment's defaults
    unwrap: bool | None = None  # None: unwrap for the wheel, where the angle passes ±180°

    def __post_init__(self) -> None:
        unknown = [f for f in self.filters if f not in FILTERS]
        if unknown:
            raise ConfigError(f"Unknown filter {unknown[0]!r}; choose from {', '.join(FILTERS)}.")
        if not self.configs and "kalman" in self.filters:
            raise ConfigError("The Kalman filter needs at least one configuration.")
        ComplementaryConfig(alpha=self.alpha)  # validates alpha


@dataclass(frozen=True)
class ReplayInputs:
    """One recording's samples as filter inputs (row i = i-th sample)."""

    path: Path
    session: Session
    device: DeviceInfo
    t: np.ndarray  # s, device clock since the first sample
    device_time_ns: np.ndarray  # the same, in integer ns (monotonic across board resets)
    dt: np.ndarray  # s, the interval ending at each sample (dt[0] = 0, unused)
    acc_angle: np.ndarray  # degrees, atan2 of the configured axes
    gyro_rate: np.ndarray  # °/s, the configured axis and sign, calibrated bias removed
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


@dataclass(frozen=True)
class BoardMatch:
    """How closely a host replay of the board's filter reproduces the board's angle."""

    precision: str  # of the replay that matched best: float32 (an RP2040) or float64 (sim)
    compared: int
    identical: int  # bit-for-bit equal float32 angles
    max_abs_diff_deg: float
    rms_diff_deg: float
    frames_lost: int  # on the link: samples the board filtered that the host never got

    def sentence(self) -> str:
        share = 100.0 * self.identical / self.compared if self.compared else 0.0
        text = (
            f"host replay of the board's filter ({self.precision}): {share:.1f} % of "
            f"{self.compared} "
            f"samples bit-identical, max |difference| {self.max_abs_diff_deg:.3g}°, "
            f"RMS {self.rms_diff_deg:.3g}°"
        )
        if self.frames_lost:
            text += f" ({self.frames_lost} frames lost on the link: the board's state differs)"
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
    settled_s: float
    estimates: dict = field(repr=False)  # name -> angle series (not in JSON)
    bias: dict = field(repr=False)  # Kalman label -> final bias estimate, °/s
    t: np.ndarray = field(repr=False)


def prepare(recording: Recording) -> ReplayInputs:
    """Filter inputs from a recording's raw counts (the lossless source)."""
    device = recording.require_device()
    samples = recording.load_samples()
    session = Session.from_metadata(recording.session)
    t = samples.time_s
    truth_rec = recording.load_truth()
    truth = None
    if truth_rec is not None and len(truth_rec.angle_deg):
        truth, _rate = truth_rec.aligned_to(samples.device_time_ns)
    return ReplayInputs(
        path=recording.path,
        session=session,
        device=device,
        t=t,
        device_time_ns=samples.device_time_ns,
        dt=units.sample_intervals_s(samples.device_time_ns),
        acc_angle=units.acc_angle_deg(samples.raw, device),
        gyro_rate=units.tilt_rate_dps(samples.raw, device),
        gyro_xyz=units.gyro_dps(samples.raw, device),
        raw=samples.raw,
        t_us=samples.t_us,
        boot=samples.boot,
        seq=samples.seq,
        board_angle=samples.board_angle,
        truth=truth,
        holds=recording_holds(t, truth, recording.load_markers()),
        references=session.ref_angles,
        frames_lost=int(recording.link_summary.get("frames_lost", "0") or 0),
    )


def replay_recording(inputs: ReplayInputs, options: ReplayOptions = ReplayOptions()) -> TrialResult:
    """Runs every estimate and the metrics; see the module docstring."""
    unwrap = unwraps(inputs, options)
    estimates, labels, bias = _estimates(inputs, options, unwrap)
    configs = options.configs if "kalman" in options.filters else ()
    settled, warnings = _scoring_start(inputs, configs)
    metrics = _metrics(inputs, options, estimates, bias.get(labels[0]) if labels else None,
                       settled, unwrap)  # fmt: skip
    axis = metrics.get("axis")
    if axis is not None and getattr(axis, "status", "") == "mismatch":
        warnings.append(axis.message)
    warnings.extend(saturation_warnings(inputs))
    t = inputs.t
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
        settled_s=float(t[settled]) if len(t) else 0.0,
        estimates=estimates,
        bias=bias,
        t=t,
    )


def unwraps(inputs: ReplayInputs, options: ReplayOptions = ReplayOptions()) -> bool:
    """Whether estimates are made continuous: as asked, else as the experiment does (the wheel
    turns through ±180°)."""
    return options.unwrap if options.unwrap is not None else inputs.session.experiment.unwraps


def run_kalman(
    inputs: ReplayInputs,
    configs: tuple[KalmanConfig, ...],
    *,
    precision: str = "float64",
    unwrap: bool = False,
) -> KalmanResult:
    """The Kalman configurations over a recording, one vectorised pass (replay and tune)."""
    return kalman_filter(inputs.acc_angle, inputs.gyro_rate, inputs.dt, configs,
                         precision=precision, unwrap_output=unwrap)  # fmt: skip


def _estimates(
    inputs: ReplayInputs, options: ReplayOptions, unwrap: bool
) -> tuple[dict[str, np.ndarray], tuple[str, ...], dict[str, float]]:
    """Every angle series by name (the baselines, then the filters asked for), the Kalman
    labels in config order, and each Kalman label's final bias estimate."""
    board = inputs.board_angle.astype(np.float64)
    estimates = {
        "acc": unwrap_deg(inputs.acc_angle) if unwrap else inputs.acc_angle,
        "gyro": units.gyro_angle_deg(
            inputs.device_time_ns, inputs.boot, inputs.acc_angle, inputs.gyro_rate
        ),  # fmt: skip
        "board": unwrap_deg(board) if unwrap else board,
    }
    labels: tuple[str, ...] = ()
    bias: dict[str, float] = {}
    configs = options.configs if "kalman" in options.filters else ()
    if configs:
        result = run_kalman(inputs, configs, precision=options.precision, unwrap=unwrap)
        labels = tuple(_kalman_name(c, len(configs)) for c in configs)
        for label, angle, b in zip(labels, result.angle, result.final_bias):
            estimates[label] = np.asarray(angle, dtype=np.float64)
            bias[label] = float(b)
    if "ahrs" in options.filters:
        estimates["ahrs"] = _ahrs_tilt(inputs, unwrap)
    if "complementary" in options.filters:
        estimates["complementary"] = complementary_filter(
            inputs.acc_angle,
            inputs.gyro_rate,
            inputs.dt,
            ComplementaryConfig(alpha=options.alpha),
            unwrap_output=unwrap,
        )
    return estimates, labels, bias


def _scoring_start(inputs: ReplayInputs, configs: tuple[KalmanConfig, ...]) -> tuple[int, list]:
    """The first sample the noise figures count (after the slowest Kalman start-up), and a
    warning when the recording is too short to leave that start-up out."""
    settled = max(
        (kalman_convergence(inputs.dt, c, n_samples=len(inputs.t)).index for c in configs),
        default=0,
    )
    if settled <= len(inputs.t) // 2:
        return settled, []
    # Too short to leave the start-up out: score it all, and say so.
    needed = float(np.sum(inputs.dt[: min(settled, len(inputs.dt))]))
    return 0, [
        f"The recording ({inputs.t[-1]:.1f} s) is too short to leave out the Kalman "
        f"filter's start-up ({needed:.1f} s); its noise figures include it. Record at least "
        f"{2 * needed:.0f} s."
    ]


def _metrics(inputs, options, estimates, kalman_bias, settled: int, unwrap: bool) -> dict:
    """The experiment's metrics (or those asked for), and the truth where there is one."""
    truth = inputs.truth
    if truth is not None and unwrap:
        truth = unwrap_deg(truth)
    names = list(metric_names(inputs.session.experiment, options.metrics))
    if truth is not None and "truth" not in names:
        names.append("truth")
    metrics = compute_metrics(
        names,
        MetricInputs(
            t=inputs.t,
            estimates=estimates,
            gyro_rate=inputs.gyro_rate,
            gyro_xyz=inputs.gyro_xyz,
            gyro_axis=AXES[inputs.device.gyro_axis],
            gyro_sign=inputs.device.gyro_sign,
            settled_index=settled,
            kalman_bias_dps=kalman_bias,
            holds=inputs.holds,
            references=inputs.references,
            truth=truth,
        ),
    )
    if "accuracy" in metrics and not any(
        h.error_deg is not None for holds in metrics["accuracy"].values() for h in holds
    ):
        raise ReplayError(
            f"{inputs.path} has no reference angles for the accuracy metric; record with "
            "--ref-angles 0,30,45,60 (or set reference markers with the digit keys while "
            "recording), or leave accuracy out with --metrics."
        )
    return metrics


def _kalman_name(config: KalmanConfig, count: int) -> str:
    return "kalman" if count == 1 else f"kalman[{config_label(config)}]"


def board_reproduction(inputs: ReplayInputs) -> BoardMatch | None:
    """The board's own filter re-run from HELLO's parameters, per boot, in both precisions.

    A real RP2040 computes in float32 (MicroPython's floats); the simulator runs the same
    firmware on CPython, in float64. Both replays are compared with the board's angles and the
    closer one is reported, with its precision. Each boot restarts the board's filter at its
    first sample (docs/protocol.md); the same restart happens here. Samples lost on the link
    were still filtered on the board, so after a loss the two can differ; the losses are
    reported with the match.
    """
    device = inputs.device
    n = len(inputs.t)
    if n < 2:
        return None
    config = KalmanConfig(q_angle=device.q_angle, q_bias=device.q_bias, r_measure=device.r_measure)
    board = inputs.board_angle.astype(np.float32)
    spans = boot_spans(inputs.boot)
    matches = []
    for precision, (acc, rate, dt) in _board_inputs(inputs).items():
        replayed = np.empty(n, dtype=np.float32)  # the board sends float32 angles
        for lo, hi in spans:
            if hi - lo < 2:
                replayed[lo:hi] = acc[lo:hi]
                continue
            result = kalman_filter(
                acc[lo:hi], rate[lo:hi], dt[lo:hi], config, precision=precision, unwrap_output=True
            )
            replayed[lo:hi] = result.angle[0]
        diff = wrapped_difference(replayed, board)
        matches.append(
            BoardMatch(
                precision=precision,
                compared=n,
                identical=int(np.count_nonzero(replayed == board)),
                max_abs_diff_deg=float(np.max(np.abs(diff))),
                rms_diff_deg=float(np.sqrt(np.mean(diff**2))),
                frames_lost=inputs.frames_lost,
            )
        )
    return max(matches, key=lambda m: (m.identical, -m.max_abs_diff_deg))


def _board_inputs(inputs: ReplayInputs) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """The board filter's inputs (acc angle, rate, dt) as an RP2040 computes them (float32) and
    as the simulator's CPython does (float64), from the raw counts and the board's own ticks."""
    device = inputs.device
    raw = inputs.raw
    # dt as the board's loop takes it: ticks_diff of its own µs clock, not the host's unwrap
    t_us = inputs.t_us.astype(np.int64)
    period = device.ticks_period
    dt_us = np.diff(t_us, prepend=t_us[0]) % period
    dt_us[dt_us > period // 2] -= period
    dt_us = np.maximum(dt_us, 1)
    return {
        "float32": (
            board_acc_angle(raw[:, device.acc_num_axis], raw[:, device.acc_den_axis]),
            board_gyro_rate(
                raw[:, units.GX + device.gyro_axis],
                bias_counts=device.gyro_bias_counts[device.gyro_axis],
                lsb_per_dps=device.gyro_lsb_per_dps,
                sign=device.gyro_sign,
            ),
            board_dt(dt_us),
        ),
        # the firmware's own formulas in Python floats: units.py follows them exactly
        "float64": (inputs.acc_angle, inputs.gyro_rate, dt_us / 1e6),
    }


def saturation_warnings(inputs: ReplayInputs) -> list[str]:
    """Sentences for sensors that hit the end of their range: the counts there are clipped."""
    out = []
    device = inputs.device
    for name, cols, full_scale in (
        ("gyro", slice(units.GX, units.GZ + 1), f"±{device.gyro_range_dps} °/s"),
        ("accelerometer", slice(units.AX, units.AZ + 1), f"±{device.accel_range_g} g"),
    ):
        block = inputs.raw[:, cols]
        clipped = int(np.count_nonzero(np.any((block >= 32767) | (block <= -32768), axis=1)))
        if clipped:
            out.append(
                f"The {name} saturated on {clipped} samples (its range is {full_scale}): "
                f"angles through those stretches are wrong; set a larger range in "
                f"firmware/config.py for motions this fast."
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
    result = orientation(inputs.gyro_xyz, units.accel_g(inputs.raw, device), inputs.dt)
    angle = result.roll if device.gyro_axis == 0 else result.pitch
    angle = device.gyro_sign * np.asarray(angle, dtype=np.float64)
    return unwrap_deg(angle) if unwrap else angle
