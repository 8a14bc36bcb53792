"""The study's Exp 3 procedure in replay: the filters restarted at each hold from the TKJ
library's start (angle 0), scored beside the continuous filter (ReplayOptions.restart_at_holds,
``tiltlog replay --restart-at-holds``).

The recordings are ``tiltlog simulate angles --seed 1..3`` (the datasheet profile, holds at 0,
30, 45 and 60°). The restarted holds are checked against the board's own Kalman class started
by hand at each hold's first sample; the trend against the study's finding (what the restart
adds grows with the angle); and that nothing else changes when the option is off.
"""

from __future__ import annotations

import dataclasses
import json
import re

import numpy as np
import pytest

from tests.helpers.cli import assert_one_sentence_error, run
from tests.helpers.recordings import record_bytes, simulated_on_first_use
from tests.helpers.streams import HELLO, raw_for
from tiltlog.errors import ConfigError
from tiltlog.estimation.sweep import kalman_grid
from tiltlog.firmware import binary_protocol as bp
from tiltlog.firmware import kalman as firmware_kalman
from tiltlog.kalman import KalmanConfig, kalman_filter
from tiltlog.metrics.holds import Hold, hold_accuracy
from tiltlog.outputs.report import format_results, results_json
from tiltlog.recording.reader import open_recording
from tiltlog.recording.session import Session
from tiltlog.replay import ReplayOptions, board_config, prepare, replay_recording, restart_plan

SEEDS = (1, 2, 3)
ANGLES = [0.0, 30.0, 45.0, 60.0]
OTHER = KalmanConfig(q_angle=0.004, q_bias=0.0005, r_measure=0.1)
RESTART = ReplayOptions(restart_at_holds=True)
TITLE = "Accuracy, filter restarted at each hold from 0°"


@pytest.fixture(scope="module")
def recordings(tmp_path_factory):
    scenarios = {f"seed{s}": ("angles", {"seed": str(s)}) for s in SEEDS}
    return simulated_on_first_use(tmp_path_factory.mktemp("restarts"), scenarios)


@pytest.fixture(scope="module")
def inputs(recordings):
    return {s: prepare(open_recording(recordings(f"seed{s}"))) for s in SEEDS}


@pytest.fixture(scope="module")
def restarted(inputs):
    return {s: replay_recording(inputs[s], RESTART) for s in SEEDS}


def errors_by_angle(result, metric: str, label: str = "kalman") -> dict[float, float]:
    return {h.hold.reference_deg: h.error_deg for h in result.metrics[metric][label]}


def added_by_restart(results) -> dict[float, float]:
    """Restarted minus continuous error of the default Kalman, mean of the trials, by angle."""
    added: dict[float, list[float]] = {}
    for r in results:
        on, off = errors_by_angle(r, "accuracy_restarted"), errors_by_angle(r, "accuracy")
        for ref in off:
            added.setdefault(ref, []).append(on[ref] - off[ref])
    return {ref: float(np.mean(v)) for ref, v in sorted(added.items())}


def test_what_the_restart_adds_grows_with_the_angle(restarted):
    added = added_by_restart(restarted.values())
    assert list(added) == ANGLES
    values = list(added.values())
    assert abs(values[0]) < 0.02  # at 0° the fresh filter starts where the board already is
    assert all(v > 0.02 for v in values[1:])
    assert all(b - a >= 0.005 for a, b in zip(values, values[1:])), added
    # ... while the continuous filter's error does not grow (it follows the accelerometer's,
    # which the simulated part's misalignment and zero-g offsets make fall with the angle)
    continuous = [np.mean([errors_by_angle(r, "accuracy")[a] for r in restarted.values()])
                  for a in ANGLES]  # fmt: skip
    assert continuous[-1] < continuous[0]


def by_hand(inputs, config, lo, hi):
    """The firmware's Kalman class as the study's program started it at each hold: a fresh
    object (angle 0, bias 0, P = 0) whose first update is sample lo, with the interval of the
    hold's first pair of samples."""
    board = firmware_kalman.Kalman(config.q_angle, config.q_bias, config.r_measure)
    acc, rate, dt = inputs.acc_angle, inputs.gyro_rate, inputs.dt
    steps = [float(dt[lo + 1])] + [float(dt[i]) for i in range(lo + 1, hi)]
    return np.array([board.update(float(acc[i]), float(rate[i]), d)
                     for i, d in zip(range(lo, hi), steps)])  # fmt: skip


def test_each_hold_is_the_board_filter_started_afresh_at_its_first_sample(inputs, restarted):
    data, result = inputs[1], restarted[1]
    t = data.t
    scored = result.metrics["accuracy_restarted"]
    assert list(scored) == ["board", "kalman"]  # the report's order
    holds = [h.hold for h in scored["kalman"]]
    assert [h.reference_deg for h in holds] == ANGLES
    assert holds == [h.hold for h in result.metrics["accuracy"]["kalman"]]  # the same holds
    for name, config in (("kalman", KalmanConfig()), ("board", board_config(data.device))):
        for hold, got in zip(holds, scored[name]):
            inside = np.flatnonzero((t >= hold.start_s) & (t <= hold.end_s))
            lo, hi = int(inside[0]), int(inside[-1]) + 1
            want = hold_accuracy(t[lo:hi], by_hand(data, config, lo, hi), (hold,))[0]
            assert got.n == want.n and got.n < hi - lo  # the IQR rule took the start-up out
            assert got.mean_deg == pytest.approx(want.mean_deg, abs=1e-9)
            assert got.error_deg == pytest.approx(want.error_deg, abs=1e-9)
            assert got.std_deg == pytest.approx(want.std_deg, abs=1e-9)


def test_without_the_option_nothing_changes(inputs, restarted):
    assert ReplayOptions().restart_at_holds is False
    data, on = inputs[1], restarted[1]
    off = replay_recording(data)
    assert "accuracy_restarted" not in off.metrics
    # the continuous accuracy is the filter run once over the recording, as before
    angle = kalman_filter(data.acc_angle, data.gyro_rate, data.dt, KalmanConfig()).angle[0]
    holds = [h.hold for h in off.metrics["accuracy"]["kalman"]]
    assert off.metrics["accuracy"]["kalman"] == hold_accuracy(data.t, angle, holds)
    # every other figure, in text and JSON, is the same with the option on
    on_json = results_json([on])
    del on_json["trials"][0]["metrics"]["accuracy_restarted"]
    assert results_json([off]) == on_json
    on_text = format_results([on]).split("\n\n")
    assert sum(part.startswith(TITLE) for part in on_text) == 1
    assert format_results([off]) == "\n\n".join(p for p in on_text if not p.startswith(TITLE))
    assert "restarted" not in format_results([off])


def alone_restarted(result, name: str):
    return result.metrics["accuracy_restarted"][name]


def test_a_sweep_gives_each_configuration_its_numbers_alone(inputs):
    data = inputs[1]
    sweep = replay_recording(data, ReplayOptions(configs=(KalmanConfig(), OTHER),
                                                 restart_at_holds=True))  # fmt: skip
    for label, config in zip(sweep.labels, sweep.configs):
        alone = replay_recording(data, ReplayOptions(configs=(config,), restart_at_holds=True))
        assert sweep.metrics["accuracy_restarted"][label] == alone_restarted(alone, "kalman")
    board_alone = replay_recording(data, RESTART)
    assert sweep.metrics["accuracy_restarted"]["board"] == alone_restarted(board_alone, "board")
    # the restarted filter of a larger sweep runs inside its blocks, whatever their size
    grid = kalman_grid("1e-4:1e-2:4log", "0.001,0.01", "0.01,0.1")  # 16 configurations
    blocks = []
    small = replay_recording(
        data,
        ReplayOptions(configs=grid, restart_at_holds=True, memory_budget_bytes=1 << 20),
        series=lambda labels, angle, bias: blocks.append(labels),
        keep_series=False,
    )
    whole = replay_recording(data, ReplayOptions(configs=grid, restart_at_holds=True))
    assert len(blocks) > 1
    assert small.metrics["accuracy_restarted"] == whole.metrics["accuracy_restarted"]


def test_a_hold_ending_where_the_next_begins_leaves_it_its_restart(inputs):
    data = inputs[1]
    plan = restart_plan(data, (Hold(1.0, 5.0, 0.0), Hold(5.0, 9.0, 30.0)))  # as markers make
    (a_lo, a_hi), (b_lo, b_hi) = plan.ranges
    assert data.t[a_lo] >= 1.0 and data.t[b_lo] >= 5.0 > data.t[a_hi - 1]
    assert a_hi == b_lo and data.t[b_hi - 1] <= 9.0 < data.t[b_hi]
    assert plan.segments == plan.ranges  # one boot: nothing to cut


def rotating_stream(n: int, rate_dps: float = 90.0) -> bytes:
    """A board turning steadily the whole time, without truth or markers: no hold anywhere."""
    enc = bp.Encoder()
    out = bytearray(enc.hello(HELLO))
    counts = round(rate_dps * HELLO["gyro_lsb_per_dps"])
    for k in range(n):
        angle = (rate_dps * k / 100.0 + 180.0) % 360.0 - 180.0
        out += enc.sample(1000 + k * 10_000, raw_for(angle, rate_counts=counts, k=k), angle)
    return bytes(out)


@pytest.fixture(scope="module")
def turning(tmp_path_factory):
    path = tmp_path_factory.mktemp("turning") / "turning.mcap"
    record_bytes(path, rotating_stream(600), session=Session(experiment="free"))
    return path


def test_a_recording_without_holds_is_one_sentence(turning):
    data = prepare(open_recording(turning))
    replay_recording(data)  # replays as ever without the option
    with pytest.raises(ConfigError, match="has no holds to restart the filter at"):
        replay_recording(data, RESTART)
    assert run("replay", str(turning)).returncode == 0
    assert_one_sentence_error(run("replay", str(turning), "--restart-at-holds"),
                              "has no holds", "--restart-at-holds")  # fmt: skip
    with pytest.raises(ConfigError, match="has no holds"):
        restart_plan(dataclasses.replace(data, holds=()), ())


def test_the_command_prints_the_second_table_and_its_json(recordings, restarted):
    path = recordings("seed1")
    done = run("replay", str(path), "--restart-at-holds")
    assert done.returncode == 0, done.stderr
    section = next(p for p in done.stdout.split("\n\n") if p.startswith(TITLE))
    assert "(the study's procedure" in section
    line = re.search(r"restarted − continuous, angle_kalman: (.*)", section).group(1)
    printed = {float(a): float(v) for a, v in re.findall(r"(\d+)° ([+-]\d+\.\d{3})", line)}
    on = errors_by_angle(restarted[1], "accuracy_restarted")
    off = errors_by_angle(restarted[1], "accuracy")
    assert printed == {a: round(on[a] - off[a], 3) for a in ANGLES}
    data = json.loads(run("replay", str(path), "--restart-at-holds", "--json").stdout)
    holds = data["trials"][0]["metrics"]["accuracy_restarted"]["kalman"]
    assert [h["error_deg"] for h in holds] == pytest.approx([on[a] for a in ANGLES], abs=1e-12)
    plain = json.loads(run("replay", str(path), "--json").stdout)
    assert "accuracy_restarted" not in plain["trials"][0]["metrics"]
