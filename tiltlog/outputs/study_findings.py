"""The study's findings as checks of tiltlog's trials: one definition of each, for the demo's
closing table (tiltlog.outputs.study_summary) and for tests.

Each experiment's findings are the study's figures where it gave figures (Exp 1 and 2, from
tiltlog.experiments) and its words where it did not (Exp 3–5, also from there). A check says
what tiltlog's trials show beside the study and whether the two agree, by the rule stated on its
constant below; a check whose figure tiltlog did not measure says so and judges nothing.

- Exp 1, 2: each std (IQR outliers out, the mean of the trials, as the demo prints it) within
  ±``FIGURE_TOLERANCE`` of the study's; the Kalman's below the accelerometer's; and the gyro's
  over 120 s (Exp 2) above its own over 30 s (Exp 1).
- Exp 3: the Kalman's error at each reference angle (the mean of the trials) grows from the
  smallest angle to the largest, judged with the study's procedure (the filter restarted at each
  hold, ``metrics["accuracy_restarted"]``); the filter run continuously is shown beside it.
- Exp 4: the Kalman "needs time to recover" after every step: each step's settling time exceeds
  ``RECOVERY_S``.
- Exp 5: the accelerometer angle "resembles a sine wave" and the Kalman's is "almost a perfect
  sinusoid" (the share of each one's variance a sinusoid explains where the wheel rocks,
  tiltlog.metrics.sinusoid; ``SINE_LIKE`` and ``NEAR_PERFECT_SINE``); a gyro axis
  perpendicular to the board sees "little or no change" (its axis-check score,
  ``BLIND_AXIS_SCORE``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from tiltlog.errors import DataError
from tiltlog.experiments import Experiment
from tiltlog.metrics.axis import AxisCheckOptions
from tiltlog.metrics.sinusoid import roughness_deg, sinusoid_fit, swinging_stretch
from tiltlog.replay import TrialResult

#: A figure agrees with the study's within this fraction of it (the issue's ±20 %).
FIGURE_TOLERANCE = 0.20
#: Settling into ±0.5° (tiltlog.metrics.steps) later than this after a step's start is "needs
#: time to recover": twice the steps scenario's 0.15 s move, so an estimate that follows the
#: board settles well within it, and one that has to recover does not.
RECOVERY_S = 0.3
#: "Resembles a sine wave": a sinusoid explains at least this share of each swing's variance.
SINE_LIKE = 0.9
#: "Almost a perfect sinusoid": at least this share (a swing that dies away within its period
#: is not a perfect sinusoid itself), and no less than the accelerometer's, less ``SINE_MARGIN``.
NEAR_PERFECT_SINE = 0.95
SINE_MARGIN = 0.01
#: "Many instances of spikes" that the Kalman "smooths out": the accelerometer's angle at least
#: this many times rougher (RMS second difference) than the Kalman's where the wheel rocks.
SMOOTHER = 5.0
#: A sinusoid is fitted where the wheel rocks about its heavy side (at 0°, the angle it rests
#: at): the longest stretch of the Kalman's angle that never passes over the top; fewer cycles
#: than this there, and the wheel turns (or rests) rather than rocks.
MIN_CYCLES = 2.0
#: "Little or no change": an axis scoring below this matches no motion (tiltlog.metrics.axis).
BLIND_AXIS_SCORE = AxisCheckOptions().min_score
#: The gyro axis perpendicular to the board: the MPU6050's z axis is normal to its package.
BOARD_NORMAL_AXIS = "z"


@dataclass(frozen=True)
class Check:
    """One finding of the study beside what tiltlog's trials show."""

    experiment: Experiment
    what: str  # the finding, in a few words
    study: str  # the study's figure, or its words
    tiltlog: str  # tiltlog's figure(s), or why there is none
    agrees: bool | None  # None: not judged (shown beside a judged one, or not measured)
    # the numbers behind ``tiltlog`` (for tests and scripts): "acc" …, or "30" (an angle) …
    figures: Mapping[str, float] = field(default_factory=dict)


def study_checks(results: Sequence[TrialResult]) -> tuple[Check, ...]:
    """Every finding of the study that ``results`` has trials for, in the study's order."""
    by_experiment = {
        e: sorted((r for r in results if r.experiment == e), key=lambda r: r.trial)
        for e in Experiment.study()
    }
    checks: list[Check] = []
    for experiment, trials in by_experiment.items():
        if not trials:
            continue
        if experiment.study_noise_deg:
            checks.extend(noise_checks(experiment, trials))
        if experiment == Experiment.LONG and by_experiment[Experiment.STATIC]:
            checks.append(gyro_longer_check(by_experiment[Experiment.STATIC], trials))
        if experiment == Experiment.ANGLES:
            checks.extend(error_trend_checks(trials))
        if experiment == Experiment.STEPS:
            checks.append(recovery_check(trials))
        if experiment == Experiment.WHEEL:
            checks.extend(wheel_checks(trials))
    return tuple(checks)


# ---- Exp 1 and 2: the noise figures ----


def mean_noise(trials: Sequence[TrialResult], signal: str) -> float:
    """The std (IQR outliers out) of ``signal`` ("acc", "gyro", "kalman"), mean of trials."""
    return float(np.mean([r.metrics["noise"][signal].std_iqr for r in trials]))


def within(value: float, study: float, tolerance: float = FIGURE_TOLERANCE) -> bool:
    return abs(value - study) <= tolerance * abs(study)


def noise_checks(experiment: Experiment, trials: Sequence[TrialResult]) -> list[Check]:
    study = experiment.study_noise_deg
    ours = {k: mean_noise(trials, k) for k in ("acc", "gyro", "kalman")}
    checks = [
        Check(
            experiment,
            f"{name} std °",
            f"{study[k]:.3f}",
            f"{ours[k]:.3f} ({100 * (ours[k] - study[k]) / study[k]:+.1f} %)",
            within(ours[k], study[k]),
            {"study": study[k], "tiltlog": ours[k]},
        )
        for k, name in (("acc", "acc"), ("gyro", "gyro"), ("kalman", "Kalman"))
    ]
    checks.append(
        Check(
            experiment,
            "Kalman std < acc std",
            f"{study['kalman']:.3f} < {study['acc']:.3f}",
            f"{ours['kalman']:.3f} {'<' if ours['kalman'] < ours['acc'] else '≥'} "
            f"{ours['acc']:.3f}",
            ours["kalman"] < ours["acc"],
            {"kalman": ours["kalman"], "acc": ours["acc"]},
        )
    )
    return checks


def gyro_longer_check(short: Sequence[TrialResult], long: Sequence[TrialResult]) -> Check:
    """Exp 2's finding: the gyro angle's std over 120 s is above its std over 30 s (Exp 1)."""
    study_short = Experiment.STATIC.study_noise_deg["gyro"]
    study_long = Experiment.LONG.study_noise_deg["gyro"]
    ours_short, ours_long = mean_noise(short, "gyro"), mean_noise(long, "gyro")
    return Check(
        Experiment.LONG,
        "gyro std 120 s > 30 s",
        f"{study_long:.3f} > {study_short:.3f}",
        f"{ours_long:.3f} {'>' if ours_long > ours_short else '≤'} {ours_short:.3f}",
        ours_long > ours_short,
        {"long": ours_long, "short": ours_short},
    )


# ---- Exp 3: the error against the angle ----


def error_by_angle(trials: Sequence[TrialResult], metric: str) -> dict[float, float] | None:
    """The Kalman's mean error (degrees) at each reference angle, mean of trials, from
    ``metrics[metric]``; None when a trial lacks that metric."""
    errors: dict[float, list[float]] = {}
    for r in trials:
        accuracy = r.metrics.get(metric)
        if accuracy is None:
            return None
        for hold in accuracy[_kalman(r)]:
            if hold.error_deg is not None and hold.hold.reference_deg is not None:
                errors.setdefault(hold.hold.reference_deg, []).append(hold.error_deg)
    return {ref: float(np.mean(errors[ref])) for ref in sorted(errors)} or None


def grows(errors: dict[float, float]) -> bool:
    """The error's size at the largest angle is above its size at the smallest."""
    angles = sorted(errors)
    return len(angles) > 1 and abs(errors[angles[-1]]) > abs(errors[angles[0]])


def error_trend_checks(trials: Sequence[TrialResult]) -> list[Check]:
    """The restart's own share of the error, judged: what restarting the filter at each hold
    adds to the continuous filter's error grows with the angle (the study's "drifts further away
    as the angle increases"). The part's own error (its offsets and misalignment, the same for
    both) is taken out that way; both series are shown."""
    study = Experiment.ANGLES.study_words["error_trend"]
    restarted = error_by_angle(trials, "accuracy_restarted")
    continuous = error_by_angle(trials, "accuracy")
    if restarted is None or continuous is None or set(restarted) != set(continuous):
        return [Check(Experiment.ANGLES, "Kalman error, restarted", study, "not measured", None)]
    added = {a: restarted[a] - continuous[a] for a in restarted}
    return [
        Check(
            Experiment.ANGLES, "restart adds to error", study, _errors(added), grows(added),
            _by_angle(added),
        ),
        Check(
            Experiment.ANGLES, "… error, restarted", "(the study's procedure)",
            _errors(restarted), None, _by_angle(restarted),
        ),
        Check(
            Experiment.ANGLES, "… error, not restarted", "(filter run throughout)",
            _errors(continuous), None, _by_angle(continuous),
        ),
    ]  # fmt: skip


def _by_angle(errors: dict[float, float]) -> dict[str, float]:
    return {f"{a:g}": e for a, e in errors.items()}


def _errors(errors: dict[float, float]) -> str:
    """Each angle's error, smallest angle first, e.g. "+0.18 +0.13 +0.10 +0.07 °"."""
    return " ".join(f"{errors[a]:+.2f}" for a in sorted(errors)) + " °"


# ---- Exp 4: the recovery after each step ----


def recovery_check(trials: Sequence[TrialResult]) -> Check:
    study = Experiment.STEPS.study_words["recovery"]
    settling = [s.settling_time_s for r in trials for s in r.metrics["steps"][_kalman(r)]]
    if not settling:
        return Check(Experiment.STEPS, "Kalman settling s", study, "no steps measured", None)
    slow = [s for s in settling if s is None or s > RECOVERY_S]  # None: it never settled
    known = [s for s in settling if s is not None]
    spread = f"{min(known):.2f}–{max(known):.2f} s" if known else "never settles"
    return Check(
        Experiment.STEPS,
        f"Kalman settling > {RECOVERY_S:g} s",
        study,
        f"{spread}; {len(slow)} of {len(settling)} steps",
        len(slow) == len(settling),
        {"slowest_s": max(known) if known else float("inf"), "steps": len(settling),
         "recovering": len(slow)},
    )  # fmt: skip


# ---- Exp 5: the wheel ----


def swing_fits(r: TrialResult) -> tuple[float, float, float, float] | None:
    """(acc's, Kalman's) share of variance a sinusoid explains, swing by swing, where the wheel
    rocks, and (acc's, Kalman's) roughness there (tiltlog.metrics.sinusoid.roughness_deg: the
    spikes). The swings die away between pushes, so each period is fitted on its own, at the
    Kalman's dominant frequency over the stretch. None when it rocks fewer than
    ``MIN_CYCLES`` there. A KeyError when the trial did not keep the series."""
    t, kalman, acc = r.t, r.estimates[_kalman(r)], r.estimates["acc"]
    start, end = swinging_stretch(t, kalman, heavy_deg=0.0)
    inside = (t >= start) & (t <= end)
    try:
        frequency = sinusoid_fit(t[inside], kalman[inside]).frequency_hz
        cycles = int(frequency * (end - start))
        if cycles < MIN_CYCLES:
            return None
        shares = {"acc": [], "kalman": []}
        for k in range(cycles):
            lo = start + k / frequency
            one = (t >= lo) & (t < lo + 1.0 / frequency)
            for name, series in (("acc", acc), ("kalman", kalman)):
                fit = sinusoid_fit(t[one], series[one], frequency_hz=frequency)
                shares[name].append(fit.explained)
    except DataError:  # too short, or constant: no swing
        return None
    return (
        float(np.mean(shares["acc"])),
        float(np.mean(shares["kalman"])),
        roughness_deg(acc[inside]),
        roughness_deg(kalman[inside]),
    )


def wheel_checks(trials: Sequence[TrialResult]) -> list[Check]:
    words = Experiment.WHEEL.study_words
    try:
        fits = [swing_fits(r) for r in trials]
    except KeyError:
        fits = None
    if fits is None or None in fits:
        text = "not measured" if fits is None else f"rocks < {MIN_CYCLES:g} cycles"
        agrees = None if fits is None else False  # a wheel that only turns is not the study's
        checks = [
            Check(Experiment.WHEEL, "acc angle, sine R²", words["acc_sine"], text, agrees),
            Check(Experiment.WHEEL, "Kalman angle, sine R²", words["kalman_sine"], text, agrees),
            Check(Experiment.WHEEL, "acc/Kalman roughness", words["acc_spikes"], text,
                  agrees),
        ]  # fmt: skip
    else:
        acc, kalman, acc_rough, kalman_rough = (
            float(np.mean([f[i] for f in fits])) for i in range(4)
        )
        smoother = acc_rough / kalman_rough if kalman_rough > 0 else float("inf")
        checks = [
            _sine_check("acc angle, sine R²", words["acc_sine"], acc, SINE_LIKE, True),
            # almost perfect, and smoother than the accelerometer's angle it came from
            _sine_check(
                "Kalman angle, sine R²",
                words["kalman_sine"],
                kalman,
                NEAR_PERFECT_SINE,
                kalman >= acc - SINE_MARGIN,
            ),
            Check(
                Experiment.WHEEL,
                "acc/Kalman roughness",
                words["acc_spikes"],
                f"{acc_rough:.3f}/{kalman_rough:.3f} ° (×{smoother:.3g})",
                smoother >= SMOOTHER,
                {"acc": acc_rough, "kalman": kalman_rough, "ratio": smoother},
            ),
        ]
    what = f"gyro ±{BOARD_NORMAL_AXIS} (⊥ board)"
    blind = [_normal_axis_score(r) for r in trials]
    if any(score is None for score in blind):
        checks.append(Check(Experiment.WHEEL, what, words["gyro_blind"], "not measured", None))
    else:
        score = float(np.mean(blind))
        checks.append(
            Check(
                Experiment.WHEEL,
                what,
                words["gyro_blind"],
                f"score {score:.2f} (1 sees all)",
                score < BLIND_AXIS_SCORE,
                {"score": score},
            )
        )
    return checks


def _sine_check(what: str, study: str, share: float, least: float, also: bool) -> Check:
    agrees = share >= least and also
    return Check(Experiment.WHEEL, what, study, f"{share:.2f} (≥ {least:g})", agrees,
                 {"share": share})  # fmt: skip


def _normal_axis_score(r: TrialResult) -> float | None:
    """The better of ±z's axis-check scores: how much of the rotation that axis sees."""
    scores = getattr(r.metrics.get("axis"), "scores", None) or {}
    pair = [scores.get(f"{sign}{BOARD_NORMAL_AXIS}") for sign in "+-"]
    return None if None in pair else max(pair)


def _kalman(r: TrialResult) -> str:
    """The default Kalman configuration's estimate name."""
    return r.labels[0] if r.labels else "kalman"
