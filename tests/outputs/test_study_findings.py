"""Each of the study's findings checked against trials made here with a known answer: one that
agrees and one that does not, and what the check says when tiltlog did not measure it."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from tiltlog.experiments import Experiment
from tiltlog.kalman import KalmanConfig
from tiltlog.metrics.axis import AxisCheck
from tiltlog.metrics.holds import Hold, HoldAccuracy
from tiltlog.metrics.noise import NoiseStats
from tiltlog.metrics.steps import StepResponse
from tiltlog.outputs import study_findings as sf
from tiltlog.replay import TrialResult

STUDY_1 = Experiment.STATIC.study_noise_deg  # acc 0.192, gyro 0.136, kalman 0.075
STUDY_2 = Experiment.LONG.study_noise_deg  # acc 0.172, gyro 0.217, kalman 0.063


def _trial(experiment: Experiment, number: int = 1, *, metrics=None, estimates=None, t=None):
    t = np.arange(10) * 0.01 if t is None else t
    return TrialResult(
        path=Path(f"{experiment}-trial{number}.mcap"),
        experiment=experiment,
        trial=number,
        n_samples=len(t),
        duration_s=float(t[-1]),
        labels=("kalman",),
        configs=(KalmanConfig(),),
        metrics=metrics or {},
        board_match=None,
        warnings=(),
        settled_s=0.0,
        noise_from_s={},
        noise_window="",
        names=("acc", "gyro", "kalman"),
        estimates=estimates or {},
        bias={},
        bias_series={},
        t=t,
    )


def _noise(std_iqr: float) -> NoiseStats:
    return NoiseStats(std_iqr, std_iqr, 6 * std_iqr, 0.0, 100, 0, 0)


def _noisy(experiment, number, acc, gyro, kalman):
    noise = {"acc": _noise(acc), "gyro": _noise(gyro), "kalman": _noise(kalman)}
    return _trial(experiment, number, metrics={"noise": noise})


def _checks(results, experiment) -> list[sf.Check]:
    return [c for c in sf.study_checks(results) if c.experiment == experiment]


# ---- Exp 1 and 2 ----


def test_each_noise_figure_is_the_mean_of_the_trials_and_agrees_within_20_percent():
    # acc: trials 0.182, 0.202 → mean 0.192, the study's; gyro 0.136 × 1.19 (inside ±20 %);
    # Kalman 0.075 × 0.79 (outside)
    trials = [
        _noisy(Experiment.STATIC, 1, 0.182, 0.136 * 1.19, 0.075 * 0.79),
        _noisy(Experiment.STATIC, 2, 0.202, 0.136 * 1.19, 0.075 * 0.79),
    ]
    acc, gyro, kalman, order = _checks(trials, Experiment.STATIC)
    assert (acc.what, acc.study, acc.agrees) == ("acc std °", "0.192", True)
    assert acc.tiltlog == "0.192 (+0.0 %)"
    assert acc.figures == {"study": 0.192, "tiltlog": pytest.approx(0.192)}
    assert gyro.agrees is True and gyro.tiltlog == f"{0.136 * 1.19:.3f} (+19.0 %)"
    assert kalman.agrees is False and kalman.tiltlog == f"{0.075 * 0.79:.3f} (-21.0 %)"
    assert order.what == "Kalman std < acc std" and order.agrees is True
    assert order.study == f"{STUDY_1['kalman']:.3f} < {STUDY_1['acc']:.3f}"


def test_a_kalman_no_steadier_than_the_accelerometer_disagrees_with_the_study():
    (trial,) = [_noisy(Experiment.STATIC, 1, 0.10, 0.136, 0.12)]
    *_, order = _checks([trial], Experiment.STATIC)
    assert order.agrees is False and order.tiltlog == "0.120 ≥ 0.100"


def test_the_gyro_over_120_s_must_be_worse_than_over_30_s():
    short = _noisy(Experiment.STATIC, 1, 0.19, 0.136, 0.07)
    worse = _noisy(Experiment.LONG, 1, 0.17, 0.217, 0.06)
    better = _noisy(Experiment.LONG, 1, 0.17, 0.100, 0.06)
    check = _checks([short, worse], Experiment.LONG)[-1]
    assert check.what == "gyro std 120 s > 30 s" and check.agrees is True
    assert check.study == f"{STUDY_2['gyro']:.3f} > {STUDY_1['gyro']:.3f}"
    assert check.tiltlog == "0.217 > 0.136"
    check = _checks([short, better], Experiment.LONG)[-1]
    assert check.agrees is False and check.tiltlog == "0.100 ≤ 0.136"
    # without Exp 1's trials there is nothing to compare with: no such check
    assert [c.what for c in _checks([better], Experiment.LONG)][-1] == "Kalman std < acc std"


def test_the_within_rule_is_relative_to_the_studys_figure():
    assert sf.within(1.2, 1.0) and sf.within(0.8, 1.0)
    assert not sf.within(1.2001, 1.0) and not sf.within(0.7999, 1.0)


# ---- Exp 3 ----


def _holds(errors: dict[float, float]) -> tuple[HoldAccuracy, ...]:
    return tuple(
        HoldAccuracy(Hold(i * 10.0, i * 10.0 + 9, ref), ref + err, err, 0.03, 900)
        for i, (ref, err) in enumerate(errors.items())
    )


def _angles(number, continuous, restarted=None):
    """An Exp 3 trial with the Kalman's error at each angle, run throughout (``continuous``,
    ``metrics["accuracy"]``) and restarted at each hold (``metrics["accuracy_restarted"]``);
    None leaves that metric out."""
    metrics = {}
    for key, errors in (("accuracy", continuous), ("accuracy_restarted", restarted)):
        if errors is not None:
            metrics[key] = {"acc": _holds(errors), "kalman": _holds(errors)}
    return _trial(Experiment.ANGLES, number, metrics=metrics)


def test_exp3_judges_what_the_restart_adds_the_mean_of_the_trials_at_each_angle():
    # continuous: mean of trials {0: 0.18, 30: 0.13, 45: 0.10, 60: 0.07} (it shrinks);
    # restarted: mean of trials {0: 0.20, 30: 0.18, 45: 0.20, 60: 0.30};
    # the restart adds 0.02, 0.05, 0.10, 0.23: it grows from 0° to 60°
    trials = [
        _angles(
            1,
            {0.0: 0.16, 30.0: 0.12, 45.0: 0.10, 60.0: 0.08},
            {0.0: 0.19, 30.0: 0.16, 45.0: 0.17, 60.0: 0.20},
        ),
        _angles(
            2,
            {0.0: 0.20, 30.0: 0.14, 45.0: 0.10, 60.0: 0.06},
            {0.0: 0.21, 30.0: 0.20, 45.0: 0.23, 60.0: 0.40},
        ),
    ]
    added, restarted, continuous = _checks(trials, Experiment.ANGLES)
    assert (added.what, added.study, added.agrees) == (
        "restart adds to error",
        "grows with the angle",
        True,
    )
    assert added.figures == pytest.approx({"0": 0.02, "30": 0.05, "45": 0.10, "60": 0.23})
    assert added.tiltlog == "+0.02 +0.05 +0.10 +0.23 °"
    # both series shown beside it, not judged
    assert (restarted.what, restarted.study, restarted.agrees) == (
        "… error, restarted",
        "(the study's procedure)",
        None,
    )
    assert restarted.figures == pytest.approx({"0": 0.20, "30": 0.18, "45": 0.20, "60": 0.30})
    assert restarted.tiltlog == "+0.20 +0.18 +0.20 +0.30 °"
    assert (continuous.what, continuous.study, continuous.agrees) == (
        "… error, not restarted",
        "(filter run throughout)",
        None,
    )
    assert continuous.figures == pytest.approx({"0": 0.18, "30": 0.13, "45": 0.10, "60": 0.07})
    assert continuous.tiltlog == "+0.18 +0.13 +0.10 +0.07 °"


def test_exp3_takes_the_parts_own_error_out_before_judging():
    # The restarted error alone shrinks (0.32 → 0.10), but the part's own error, the same run
    # throughout, shrinks more (0.30 → -0.10): what the restart adds, 0.02 → 0.20, grows.
    trials = [_angles(1, {0.0: 0.30, 60.0: -0.10}, {0.0: 0.32, 60.0: 0.10})]
    added, restarted, _ = _checks(trials, Experiment.ANGLES)
    assert added.agrees is True and added.figures == pytest.approx({"0": 0.02, "60": 0.20})
    assert restarted.figures == pytest.approx({"0": 0.32, "60": 0.10})
    assert not sf.grows({0.0: 0.32, 60.0: 0.10})  # the old rule, on the restarted error alone
    # The restarted error alone grows (0.10 → 0.35), but it is the part's: the restart adds
    # 0.10 at 0° and only 0.05 at 60°.
    trials = [_angles(1, {0.0: 0.0, 60.0: 0.30}, {0.0: 0.10, 60.0: 0.35})]
    added, restarted, _ = _checks(trials, Experiment.ANGLES)
    assert added.agrees is False and added.figures == pytest.approx({"0": 0.10, "60": 0.05})
    assert restarted.figures == pytest.approx({"0": 0.10, "60": 0.35})
    assert sf.grows({0.0: 0.10, 60.0: 0.35})  # the old rule would have agreed


def test_exp3_judges_the_size_of_what_the_restart_adds_smallest_angle_against_largest():
    # adds -0.30 at 0° and +0.20 at 60°: a smaller shift at the largest angle
    trials = [_angles(1, {0.0: 0.1, 30.0: 0.1, 60.0: 0.1}, {0.0: -0.20, 30.0: 0.1, 60.0: 0.30})]
    added, _, _ = _checks(trials, Experiment.ANGLES)
    assert added.agrees is False and added.figures == pytest.approx(
        {"0": -0.30, "30": 0.0, "60": 0.20}
    )
    # a shift the other way that grows is growth too
    trials = [_angles(1, {0.0: 0.1, 60.0: 0.1}, {0.0: 0.05, 60.0: -0.20})]
    added, _, _ = _checks(trials, Experiment.ANGLES)
    assert added.agrees is True and added.tiltlog == "-0.05 -0.30 °"
    assert not sf.grows({0.0: 0.1}) and sf.grows({0.0: -0.1, 60.0: -0.2})
    assert not sf.grows({0.0: 0.2, 60.0: -0.2})  # the same size is not growth


@pytest.mark.parametrize(
    "trials",
    [
        # no restarted replay at all
        [_angles(1, {0.0: 0.18, 60.0: 0.07})],
        # no continuous one
        [_angles(1, None, {0.0: 0.02, 60.0: 0.20})],
        # one trial of two without the restarted replay
        [_angles(1, {0.0: 0.18, 60.0: 0.07}, {0.0: 0.2, 60.0: 0.3}), _angles(2, {0.0: 0.1})],
        # the two at different angles: nothing to subtract at 30°
        [_angles(1, {0.0: 0.1, 60.0: 0.1}, {0.0: -0.30, 30.0: 0.0, 60.0: 0.20})],
    ],
)
def test_exp3_without_both_replays_at_the_same_angles_says_it_was_not_measured(trials):
    (check,) = _checks(trials, Experiment.ANGLES)
    assert (check.what, check.tiltlog, check.agrees) == (
        "Kalman error, restarted",
        "not measured",
        None,
    )
    assert check.study == "grows with the angle" and check.figures == {}


# ---- Exp 4 ----


def _step(settling: float | None) -> StepResponse:
    return StepResponse(5.0, 0.0, 30.0, 0.1, settling, 0.2, 0.7, 0.01)


def _steps(number, settling):
    steps = {"acc": (), "kalman": tuple(_step(s) for s in settling)}
    return _trial(Experiment.STEPS, number, metrics={"steps": steps})


def test_exp4_agrees_when_every_step_of_every_trial_needs_time_to_recover():
    # None: it never settled into the band, the longest recovery of all
    trials = [_steps(1, [0.45, 1.2]), _steps(2, [0.31, None])]
    (check,) = _checks(trials, Experiment.STEPS)
    assert check.what == "Kalman settling > 0.3 s" and check.study == "needs time to recover"
    assert check.agrees is True and check.tiltlog == "0.31–1.20 s; 4 of 4 steps"


def test_exp4_disagrees_when_one_step_settles_within_the_threshold():
    (check,) = _checks([_steps(1, [0.45, 0.30, 0.9])], Experiment.STEPS)  # 0.30 is not above
    assert check.agrees is False and check.tiltlog == "0.30–0.90 s; 2 of 3 steps"
    assert check.figures == {"slowest_s": 0.9, "steps": 3, "recovering": 2}
    (check,) = _checks([_steps(1, [])], Experiment.STEPS)
    assert (check.tiltlog, check.agrees) == ("no steps measured", None)


# ---- Exp 5 ----

RATE_HZ, SWING_HZ, AMPLITUDE = 100.0, 0.5, 10.0
SPIKE_EVERY = 50  # samples between the accelerometer's spikes, when it has them


def _wheel(acc_noise: float, kalman_noise: float, scores=None, *, number=1, spikes=0.0):
    """A wheel rocking ±10° about its heavy side at 0.5 Hz for 30 s (sampled at 100 Hz), each
    angle with white noise σ, the accelerometer's with a one-sample spike of ``spikes``° every
    0.5 s besides: a sinusoid explains A²/2 / (A²/2 + σ² + spikes' share) of it."""
    rng = np.random.default_rng(4 + number)
    t = np.arange(3000) / RATE_HZ
    wave = AMPLITUDE * np.sin(2 * math.pi * SWING_HZ * t)
    spiked = np.where(np.arange(t.size) % SPIKE_EVERY == SPIKE_EVERY // 2, spikes, 0.0)
    estimates = {
        "acc": wave + rng.normal(0, acc_noise, t.size) + spiked,
        "kalman": wave + rng.normal(0, kalman_noise, t.size),
    }
    scores = {"+x": 0.99, "-x": -3.0, "+y": 0.0, "-y": 0.0, "+z": 0.02, "-z": -0.01} | (
        scores or {}
    )
    axis = AxisCheck(scores, "x", 1, "x", 1, "ok", "matches")
    return _trial(Experiment.WHEEL, number, metrics={"axis": axis}, estimates=estimates, t=t)


def _expected_share(noise: float, spikes: float = 0.0) -> float:
    """The share of variance the swing is: A²/2 over A²/2 + σ² + the spikes' mean square."""
    swing = AMPLITUDE**2 / 2
    return swing / (swing + noise**2 + spikes**2 / SPIKE_EVERY)


def _expected_roughness(noise: float, spikes: float = 0.0) -> float:
    """RMS second difference: the swing's, 4·sin²(πf/fs)·A/√2; white noise's, √6·σ; a lone
    spike S's, S·(1, -2, 1), every ``SPIKE_EVERY`` samples."""
    swing = 4 * math.sin(math.pi * SWING_HZ / RATE_HZ) ** 2 * AMPLITUDE / math.sqrt(2)
    return math.sqrt(swing**2 + 6 * noise**2 + 6 * spikes**2 / SPIKE_EVERY)


def _share_per_swing(trial: TrialResult, name: str) -> float:
    """The share of each 2 s swing's variance that is the wave itself (its noise is the rest),
    the mean over the swings."""
    series = trial.estimates[name]
    wave = AMPLITUDE * np.sin(2 * math.pi * SWING_HZ * trial.t)
    swing = np.floor(trial.t * SWING_HZ)
    shares = [
        1.0 - float(np.var((series - wave)[swing == k]) / np.var(series[swing == k]))
        for k in range(int(trial.t[-1] * SWING_HZ))
    ]
    return float(np.mean(shares))


def test_exp5_agrees_with_a_sine_like_acc_a_near_perfect_smoother_kalman_and_a_blind_z_axis():
    # acc σ 2 → 50 / 54 = 0.926; Kalman σ 0.3 → 50 / 50.09 = 0.998; roughness ≈ √6·σ each,
    # acc's 2 / 0.3 = 6.7 times the Kalman's
    trial = _wheel(2.0, 0.3)
    acc, kalman, spikes, gyro = _checks([trial], Experiment.WHEEL)
    assert acc.study == "resembles a sine wave" and kalman.study == "almost a perfect sinusoid"
    assert acc.what == "acc angle, sine R²" and kalman.what == "Kalman angle, sine R²"
    assert acc.agrees is True and acc.figures["share"] == pytest.approx(50 / 54, abs=0.01)
    assert acc.figures["share"] == pytest.approx(_share_per_swing(trial, "acc"), abs=0.005)
    assert acc.tiltlog == f"{acc.figures['share']:.2f} (≥ 0.9)"
    assert kalman.agrees is True and kalman.figures["share"] == pytest.approx(50 / 50.09, abs=0.002)
    assert kalman.figures["share"] == pytest.approx(_share_per_swing(trial, "kalman"), abs=0.002)
    assert kalman.tiltlog == f"{kalman.figures['share']:.2f} (≥ 0.95)"
    assert spikes.what == "acc/Kalman roughness"
    assert spikes.study == "many spikes, smoothed out" and spikes.agrees is True
    rough = spikes.figures
    assert rough["acc"] == pytest.approx(_expected_roughness(2.0), rel=0.05)
    assert rough["kalman"] == pytest.approx(_expected_roughness(0.3), rel=0.05)
    assert rough["ratio"] == pytest.approx(rough["acc"] / rough["kalman"])
    assert rough["ratio"] == pytest.approx(2.0 / 0.3, rel=0.07)
    assert spikes.tiltlog == f"{rough['acc']:.3f}/{rough['kalman']:.3f} ° (×{rough['ratio']:.3g})"
    assert gyro.what == "gyro ±z (⊥ board)" and gyro.study == "little or no change"
    assert gyro.agrees is True and gyro.figures == {"score": 0.02}


def test_exp5_agrees_with_an_accelerometer_whose_spikes_the_kalman_smooths_out():
    # Spikes of 8° every 0.5 s barely touch the share (50 / (50 + 0.09 + 64 / 50) = 0.973)
    # but make the accelerometer's angle √(6·0.09 + 6·64/50) / √(6·0.01) ≈ 11.6 times rougher.
    trial = _wheel(0.3, 0.1, spikes=8.0)
    acc, kalman, spikes, _ = _checks([trial], Experiment.WHEEL)
    assert acc.agrees is True and acc.figures["share"] == pytest.approx(
        _expected_share(0.3, 8.0), abs=0.01
    )
    assert kalman.agrees is True and kalman.figures["share"] >= acc.figures["share"]
    assert spikes.agrees is True
    assert spikes.figures["acc"] == pytest.approx(_expected_roughness(0.3, 8.0), rel=0.05)
    assert spikes.figures["ratio"] == pytest.approx(
        _expected_roughness(0.3, 8.0) / _expected_roughness(0.1), rel=0.07
    )


def test_exp5_disagrees_with_a_noisy_kalman_a_noise_like_acc_or_a_z_axis_that_sees():
    # Kalman σ 2 → 50 / 54 = 0.926 < 0.95
    acc, kalman, _, _ = _checks([_wheel(2.0, 2.0)], Experiment.WHEEL)
    assert acc.agrees is True and kalman.agrees is False
    assert kalman.figures["share"] == pytest.approx(_expected_share(2.0), abs=0.005)
    # acc σ 3 → 50 / 59 = 0.847 < 0.9
    noisy = _wheel(3.0, 0.3)
    acc, kalman, _, _ = _checks([noisy], Experiment.WHEEL)
    assert acc.agrees is False and kalman.agrees is True
    assert acc.figures["share"] == pytest.approx(_expected_share(3.0), abs=0.01)
    assert acc.figures["share"] == pytest.approx(_share_per_swing(noisy, "acc"), abs=0.005)
    *_, gyro = _checks([_wheel(2.0, 0.3, {"-z": 0.8})], Experiment.WHEEL)
    assert gyro.agrees is False and gyro.tiltlog == "score 0.80 (1 sees all)"


def test_exp5_disagrees_when_the_kalman_is_not_five_times_smoother():
    # acc σ 2, Kalman σ 0.5: both sine-like enough (0.926, 0.995), but only ≈ 4 times smoother
    acc, kalman, spikes, _ = _checks([_wheel(2.0, 0.5)], Experiment.WHEEL)
    assert acc.agrees is True and kalman.agrees is True
    assert spikes.agrees is False
    assert spikes.figures["ratio"] == pytest.approx(
        _expected_roughness(2.0) / _expected_roughness(0.5), rel=0.07
    )
    assert spikes.figures["ratio"] < sf.SMOOTHER == 5.0


def test_exp5_kalman_must_be_about_as_sine_like_as_the_accelerometer():
    # acc σ 0.1 (0.9998), Kalman σ 1.4 (50 / 51.96 = 0.962): above 0.95, but more than
    # SINE_MARGIN below the accelerometer's: not the study's smoothing (nor smoother)
    _, kalman, spikes, _ = _checks([_wheel(0.1, 1.4)], Experiment.WHEEL)
    assert kalman.figures["share"] >= sf.NEAR_PERFECT_SINE and kalman.agrees is False
    assert spikes.agrees is False and spikes.figures["ratio"] < 1
    # within the margin of the accelerometer's, it agrees: σ 0.1 and 0.3 (0.998)
    _, kalman, _, _ = _checks([_wheel(0.1, 0.3)], Experiment.WHEEL)
    assert kalman.agrees is True


def test_exp5_figures_are_the_mean_of_the_trials_and_the_ratio_that_of_the_means():
    # one trial's Kalman ≈ 20 times smoother, the other's ≈ 2.2: the mean of the ratios would
    # agree (≈ 11), the ratio of the mean roughnesses, 2·√24 / (√0.06 + √4.86) ≈ 4.0, does not
    one, two = _wheel(2.0, 0.1, number=1), _wheel(2.0, 0.9, number=2)
    acc, kalman, spikes, _ = _checks([one, two], Experiment.WHEEL)
    alone = [_checks([r], Experiment.WHEEL) for r in (one, two)]
    for i, check in enumerate((acc, kalman)):
        assert check.figures["share"] == pytest.approx(
            np.mean([a[i].figures["share"] for a in alone])
        )
    for name in ("acc", "kalman"):
        assert spikes.figures[name] == pytest.approx(np.mean([a[2].figures[name] for a in alone]))
    assert [a[2].agrees for a in alone] == [True, False]
    ratio = 2 * _expected_roughness(2.0) / (_expected_roughness(0.1) + _expected_roughness(0.9))
    assert spikes.figures["ratio"] == pytest.approx(ratio, rel=0.07)
    assert spikes.agrees is False


def test_exp5_a_wheel_that_only_turns_does_not_rock_as_the_studys_did():
    """A wheel turning at 30 rpm passes over the top every 2 s: no stretch holds 2 swings."""
    trial = _wheel(0.2, 0.05)
    t = trial.t
    turning = 180.0 * t + 30.0
    trial.estimates.update(acc=turning + 0.2, kalman=turning)
    acc, kalman, spikes, _ = _checks([trial], Experiment.WHEEL)
    assert (acc.tiltlog, acc.agrees) == ("rocks < 2 cycles", False)
    assert (kalman.tiltlog, kalman.agrees) == ("rocks < 2 cycles", False)
    assert (spikes.tiltlog, spikes.agrees) == ("rocks < 2 cycles", False)


def test_exp5_without_the_kalman_series_says_it_was_not_measured():
    trial = _wheel(5.0, 1.0)
    del trial.estimates["kalman"]
    acc, kalman, spikes, gyro = _checks([trial], Experiment.WHEEL)
    assert (acc.tiltlog, acc.agrees) == ("not measured", None)
    assert (kalman.tiltlog, kalman.agrees) == ("not measured", None)
    assert (spikes.tiltlog, spikes.agrees) == ("not measured", None)
    assert gyro.agrees is True


# ---- all five ----


def test_the_checks_follow_the_studys_order_and_skip_experiments_without_trials():
    trials = [
        _wheel(2.0, 0.3),
        _steps(1, [0.5]),
        _noisy(Experiment.STATIC, 1, 0.19, 0.136, 0.075),
    ]
    order = [c.experiment for c in sf.study_checks(trials)]
    assert order == [Experiment.STATIC] * 4 + [Experiment.STEPS] + [Experiment.WHEEL] * 4
    assert sf.study_checks([]) == ()
