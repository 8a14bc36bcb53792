"""`tiltlog tune` on simulated recordings (the firmware's own loop on the emulated MPU6050): what
each objective scores, computed here again from the filter's output with numpy, and the answer
it prints, recorded on the simulated board."""

from __future__ import annotations

import re

import numpy as np
import pytest

from tests.helpers.cli import assert_one_sentence_error, run
from tests.helpers.recordings import simulated_on_first_use
from tiltlog.errors import TuneError
from tiltlog.kalman import KalmanConfig, kalman_filter
from tiltlog.metrics.noise import kalman_convergence, settled_mask
from tiltlog.metrics.steps import SETTLING_BAND_DEG
from tiltlog.outputs.tune import (
    NEVER_SETTLES,
    STARTING_UP,
    TuneOptions,
    _front_rows,
    _RowBuffer,
    format_tune,
    too_slow,
    tune,
)
from tiltlog.recording.reader import open_recording
from tiltlog.replay import ReplayOptions, board_reproduction, prepare, replay_recording

SCENARIOS = {  # name -> (scenario, options): the issue's `tiltlog simulate … --seed 1`
    "static": ("static", {"seed": "1"}),  # 30 s at 0°
    "steps": ("steps", {"seed": "1"}),  # 0, 30, 45, 60°: three steps between 5-s holds
    "static20": ("static", {"seed": "1", "duration": "20"}),
    "static20b": ("static", {"seed": "2", "duration": "20"}),
    "wheel": ("wheel", {"seed": "1", "duration": "6"}),
}


@pytest.fixture(scope="module")
def sim(tmp_path_factory):
    return simulated_on_first_use(tmp_path_factory.mktemp("tune"), SCENARIOS)


def one(value: float) -> str:
    return repr(float(value))


def single(config: KalmanConfig, **options) -> TuneOptions:
    """Tune options that score exactly this configuration."""
    return TuneOptions(q=one(config.q_angle), q_bias=one(config.q_bias),
                       r=one(config.r_measure), refine=False, **options)  # fmt: skip


def filtered(inputs, config: KalmanConfig) -> np.ndarray:
    return kalman_filter(inputs.acc_angle, inputs.gyro_rate, inputs.dt, config).angle[0]


def sd_without_outliers(values: np.ndarray) -> float:
    """R's sd() of the values inside Tukey's fences (quartiles of type 7, numpy's default)."""
    q1, q3 = np.percentile(values, [25, 75])
    inside = values[(values >= q1 - 1.5 * (q3 - q1)) & (values <= q3 + 1.5 * (q3 - q1))]
    return float(np.std(inside, ddof=1))


def settling(t, angle, before, after) -> tuple[float, float]:
    """(settling time after the hold before ends, time it settled): the last sample outside
    ±0.5° of the final level (the mean over the second half of the hold after)."""
    final = angle[(t >= after.start_s + 0.5 * (after.end_s - after.start_s)) & (t <= after.end_s)]
    window = (t >= before.end_s) & (t <= after.end_s)
    tw, aw = t[window], angle[window]
    outside = np.nonzero(np.abs(aw - final.mean()) > SETTLING_BAND_DEG)[0]
    at = tw[outside[-1] + 1]
    return float(at - before.end_s), float(at)


def step_settling(inputs, angle) -> list[float]:
    holds = inputs.holds
    return [settling(inputs.t, angle, a, b)[0] for a, b in zip(holds, holds[1:])]


# ---- what the noise objective scores -----------------------------------------------------------


def test_on_a_recording_with_motion_the_noise_is_the_holds_not_the_motion(sim):
    config = KalmanConfig(q_angle=0.01, q_bias=0.01, r_measure=0.01)
    result = tune([sim("steps")], single(config))
    (candidate,) = result.candidates
    inputs = prepare(open_recording(sim("steps")))
    t, angle = inputs.t, filtered(inputs, config)
    holds = inputs.holds
    assert [h.reference_deg for h in holds] == [0.0, 30.0, 45.0, 60.0]
    # Each hold a step leads into from when that step has settled, its std without Tukey
    # outliers; the mean of those. The first hold is the filter's start-up (6.1 s by
    # kalman_convergence, longer than the hold): it is left out.
    step = float(np.median(inputs.dt[1:]))
    start_up = float(t[kalman_convergence(step, config, n_samples=len(t)).index])
    assert start_up > holds[0].end_s
    stds = []
    for before, after in zip(holds, holds[1:]):
        start = max(after.start_s, settling(t, angle, before, after)[1], start_up)
        assert start < after.start_s + 0.5 * (after.end_s - after.start_s)  # settled by half
        stds.append(sd_without_outliers(angle[(t >= start) & (t <= after.end_s)]))
    assert candidate.noise_deg == pytest.approx(np.mean(stds), rel=1e-12)
    # Noise while holding is the sensor's (as on a static recording), not the 0→60° motion.
    assert candidate.noise_deg < 0.1 < 5 < np.std(angle)
    assert candidate.response_s == pytest.approx(max(step_settling(inputs, angle)), abs=1e-9)
    assert result.sources[0].startswith("noise: each hold's std once it has settled")


def test_static_and_step_recordings_tune_together_and_meet_the_issues_target(sim):
    """Static files give the noise, step files the settling; the issue's target: static std
    ≤ 0.05° with every step settling within 0.3 s."""
    result = tune([sim("static"), sim("steps")], TuneOptions(max_settling_s=0.3))
    best = result.best
    assert best is not None and best.excluded is None
    static = prepare(open_recording(sim("static")))
    angle = filtered(static, best.config)
    (boot,) = static.spans  # one boot: the noise counts from the end of the filter's start-up
    window = settled_mask(static.dt, [boot.lo], [best.config])
    start = kalman_convergence(float(np.median(static.dt[1:])), best.config, n_samples=len(angle))
    assert np.array_equal(window, np.arange(len(angle)) >= start.index)
    assert best.noise_deg == pytest.approx(sd_without_outliers(angle[window]), rel=1e-12)
    steps = prepare(open_recording(sim("steps")))
    settled = step_settling(steps, filtered(steps, best.config))
    assert len(settled) == 3
    assert best.response_s == pytest.approx(max(settled), abs=1e-9)
    assert best.noise_deg <= 0.05 and max(settled) <= 0.3 + 1e-9, (best, settled)
    assert result.sources == (
        "noise: std after the filter's start-up, from static.mcap (static)",
        f"settling: the slowest step into ±{SETTLING_BAND_DEG:g}°, from steps.mcap (3 steps)",
    )
    text = format_tune(result)
    assert "from static.mcap (static)" in text and "from steps.mcap (3 steps)" in text


def test_max_settling_bounds_the_slowest_step_not_the_mean(sim):
    config = KalmanConfig()  # the Arduino library's defaults: steps settle unevenly
    steps = prepare(open_recording(sim("steps")))
    settled = step_settling(steps, filtered(steps, config))
    bound = (np.mean(settled) + max(settled)) / 2
    assert np.mean(settled) < bound < max(settled), settled
    files = [sim("static"), sim("steps")]
    (slow,) = tune(files, single(config, max_settling_s=bound)).candidates
    assert slow.excluded == too_slow(bound) and slow.response_s == pytest.approx(max(settled))
    (ok,) = tune(files, single(config, max_settling_s=max(settled))).candidates
    assert ok.excluded is None


def test_no_excluded_configuration_is_listed_among_the_best(sim):
    result = tune([sim("static"), sim("steps")], TuneOptions(max_settling_s=0.3, refine=False))
    exclusions = result.exclusions()
    assert exclusions[too_slow(0.3)] > 0 and exclusions[STARTING_UP] > 0
    assert len(result.ranked) + sum(exclusions.values()) == len(result.candidates) == 315
    text = format_tune(result, top=400)
    listed = text.split("Top ")[1].split("Excluded")[0].splitlines()[1:]
    assert len(listed) > 5 and all(re.search(r"score \d", line) for line in listed), listed
    assert "inf" not in "\n".join(listed)
    (excluded,) = [line for line in text.splitlines() if line.startswith("Excluded")]
    assert excluded.startswith(f"Excluded {sum(exclusions.values())} of 315 (cannot win): ")
    assert f"{exclusions[too_slow(0.3)]} slower than --max-settling 0.3 s" in excluded
    assert f"{exclusions[STARTING_UP]} still starting up at half a recording" in excluded


def test_a_filter_that_never_follows_the_step_cannot_win(sim):
    # Almost no trust in the accelerometer: the estimate lags the steps for many seconds.
    config = KalmanConfig(q_angle=1e-7, q_bias=1e-7, r_measure=10.0)
    (candidate,) = tune([sim("steps")], single(config, max_settling_s=100)).candidates
    assert candidate.excluded in (NEVER_SETTLES, STARTING_UP)
    assert candidate.score == np.inf


def test_nothing_within_max_settling_prints_the_trade_off_and_says_so(sim, tmp_path):
    files = [str(sim("static")), str(sim("steps"))]
    done = run("tune", *files, "--max-settling", "0.05", "--no-refine")
    assert_one_sentence_error(done, "No configuration found responds within 0.05 s",
                              "the fastest found settles in")  # fmt: skip
    assert "Trade-off (Pareto front" in done.stdout and "(too slow)" in done.stdout
    assert "Top " not in done.stdout and "tiltlog record" not in done.stdout


def test_a_recording_that_never_holds_still_is_refused_for_noise(sim):
    with pytest.raises(TuneError, match="wheel recording but holds no steps"):
        tune([sim("wheel")], TuneOptions())


# ---- the search ------------------------------------------------------------------------------


def test_refinement_finds_the_optimum_between_grid_points(sim):
    """Four grid points, none of them within 0.05°: the optimiser finds the off-grid optimum.
    A brute-force search of these two recordings (0.05-decade steps of Q_angle/R and Q_bias/R
    from 1e-2 to 1e2, 6561 configurations, `tune(..., refine=False)`) found 0.04620° at most
    0.300 s as its best (the motion timed from the end of the board's boot, the host's commands
    taken one at a time)."""
    files = [sim("static"), sim("steps")]
    coarse = {"q": "1e-3,1e-1", "q_bias": "1e-3,1e-1", "r": "1e-2", "max_settling_s": 0.3}
    grid = tune(files, TuneOptions(refine=False, **coarse))
    assert grid.best.noise_deg > 0.07
    result = tune(files, TuneOptions(**coarse))
    best = result.best
    assert best.refined and best.response_s <= 0.3 + 1e-9
    assert best.noise_deg <= 0.0466, best
    assert result.grid_size == 4 and len(result.candidates) > 4


def test_configurations_with_equal_ratios_filter_identically(sim):
    """What the refinement relies on: scaling Q_angle, Q_bias and R_measure together changes
    nothing (the covariance starts at zero and scales with them)."""
    inputs = prepare(open_recording(sim("steps")))
    a = filtered(inputs, KalmanConfig(q_angle=0.002, q_bias=0.0005, r_measure=0.04))
    b = filtered(inputs, KalmanConfig(q_angle=0.02, q_bias=0.005, r_measure=0.4))
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-9)


def test_equal_ratio_twins_tie_exactly_whatever_the_blocks(sim, monkeypatch):
    """Twins (equal ratios to R) are scored once, as the first of them in grid order: they tie
    to the bit, the report prints that first one, and no figure depends on how the grid is cut
    into blocks. Each figure is the one that configuration gets when scored alone."""
    import tiltlog.outputs.tune as tune_module

    files = [sim("static")]
    options = TuneOptions(q="1e-4,1e-3", q_bias="1e-3,1e-2", r="1e-2,1e-1", refine=False)
    first = KalmanConfig(q_angle=1e-4, q_bias=1e-3, r_measure=1e-2)
    twin = KalmanConfig(q_angle=1e-3, q_bias=1e-2, r_measure=1e-1)
    runs = []
    for block in (1, 3, 64):
        monkeypatch.setattr(tune_module, "GRID_BLOCK", block)
        result = tune(files, options)
        runs.append({c.config: (c.score, c.noise_deg, c.response_s) for c in result.candidates})
    assert runs[0] == runs[1] == runs[2]
    assert len(runs[0]) == 8 and runs[0][first] == runs[0][twin]
    alone = tune(files, single(first)).candidates[0]
    assert runs[0][first] == (alone.score, alone.noise_deg, alone.response_s)
    listed = format_tune(result)
    assert "q=0.0001,qb=0.001,r=0.01 " in listed and "q=0.001,qb=0.01,r=0.1 " not in listed


def test_tune_against_truth_does_at_least_as_well_as_the_default(sim):
    files = [sim("static20"), sim("static20b")]
    result = tune(files, TuneOptions(objective="truth"))
    default = np.mean(
        [
            replay_recording(prepare(open_recording(f)), ReplayOptions())
            .metrics["truth"]["kalman"]
            .rmse_deg
            for f in files
        ]
    )
    assert result.best.rmse_deg is not None
    assert result.best.rmse_deg <= default, (result.best, default)
    assert result.best.score == min(c.score for c in result.candidates)


# ---- the answer reaches the board --------------------------------------------------------------


def test_tune_ends_with_the_record_command_that_puts_its_answer_on_the_board(sim, tmp_path):
    done = run("tune", str(sim("static")), str(sim("steps")), "--max-settling", "0.3")
    assert done.returncode == 0, done.stderr
    lines = done.stdout.rstrip().splitlines()
    best = re.search(r"--q (\S+) --q-bias (\S+) --r (\S+)", done.stdout.split("Best")[1])
    q, q_bias, r = best.groups()
    assert lines[-1].strip() == f"tiltlog record --port auto --q {q} --q-bias {q_bias} --r {r}"
    # That very line, on the simulated board instead of a real one:
    path = tmp_path / "tuned.mcap"
    args = lines[-1].split()[2:]  # after "tiltlog record"
    args[args.index("--port") + 1] = "sim://static?duration=10&seed=7"
    recorded = run("record", *args, "-o", str(path), "--no-live")
    assert recorded.returncode == 0, recorded.stderr
    inputs = prepare(open_recording(path))
    config = KalmanConfig(q_angle=float(q), q_bias=float(q_bias), r_measure=float(r))
    assert inputs.device.q_angle == pytest.approx(config.q_angle, rel=1e-7)
    assert inputs.device.q_bias == pytest.approx(config.q_bias, rel=1e-7)
    assert inputs.device.r_measure == pytest.approx(config.r_measure, rel=1e-7)
    match = board_reproduction(inputs)
    assert match.identical == match.compared == len(inputs.t)
    board = KalmanConfig(q_angle=inputs.device.q_angle, q_bias=inputs.device.q_bias,
                         r_measure=inputs.device.r_measure)  # fmt: skip
    assert np.array_equal(filtered(inputs, board).astype(np.float32), inputs.board_angle)


# ---- the block's memory -------------------------------------------------------------------------


def test_rows_picked_in_place_are_numpys_copy_of_them():
    values = np.random.default_rng(1).normal(size=(9, 50))
    for picked in ([], [0, 1, 2], [3], [1, 4, 5, 8], list(range(9))):
        rows = values.copy()
        assert np.array_equal(_front_rows(rows, picked), values[picked])
    buffer = _RowBuffer()
    big = buffer.take(4, 50)
    small = buffer.take(2, 30)  # the same memory lent again
    assert small.flags.c_contiguous and small.shape == (2, 30)
    assert np.shares_memory(big, small)
