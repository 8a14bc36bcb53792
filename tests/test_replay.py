"""Replay over recordings made from protocol streams: sweeps, outputs, board reproduction."""

from __future__ import annotations

import json
import math
import re
import struct

import numpy as np
import pytest

from tests.helpers.realclients import check_csv_in_r, check_mcap
from tests.helpers.recordings import record_bytes
from tests.helpers.streams import HELLO, board_stream
from tiltlog.errors import ConfigError, TiltlogError
from tiltlog.estimation.sweep import kalman_grid
from tiltlog.firmware import binary_protocol as bp
from tiltlog.firmware.kalman import Kalman
from tiltlog.kalman import KalmanConfig
from tiltlog.outputs.replay_run import ReplayRequest, run_replay
from tiltlog.outputs.report import _plain, format_results, results_json
from tiltlog.recording import layout
from tiltlog.recording.reader import open_recording
from tiltlog.recording.session import Session
from tiltlog.replay import ReplayOptions, prepare, replay_recording


@pytest.fixture(scope="module")
def recordings(tmp_path_factory):
    folder = tmp_path_factory.mktemp("rec")
    paths = []
    for trial in (1, 2, 3):
        data, _ = board_stream(1500, truth=True, angle_deg=10.0 * trial)
        path = folder / f"static-{trial}.mcap"
        record_bytes(path, data, session=Session(experiment="static", trial=trial))
        paths.append(path)
    return paths


def test_a_sweep_equals_single_runs(recordings):
    inputs = prepare(open_recording(recordings[0]))
    grid = kalman_grid("0.0005,0.001,0.004", "0.003,0.01", None)
    sweep = replay_recording(inputs, ReplayOptions(configs=grid))
    assert len(sweep.labels) == 6
    for label, config in zip(sweep.labels, grid):
        single = replay_recording(inputs, ReplayOptions(configs=(config,)))
        assert np.array_equal(single.estimates["kalman"], sweep.estimates[label])


def test_every_configuration_of_a_sweep_is_scored_as_if_it_ran_alone(recordings):
    """A configuration's figures depend on the recording and on itself only: adding a slow
    configuration (q_bias 1e-5 takes far longer to start up) changes nobody else's window."""
    inputs = prepare(open_recording(recordings[0]))
    grid = kalman_grid("0.0005,0.001", "0.003,0.03,0.00001", None)
    sweep = replay_recording(inputs, ReplayOptions(configs=grid))
    starts = {sweep.noise_from_s[label] for label in sweep.labels}
    assert len(starts) == 5  # each its own window (q_bias 1e-5: the whole file, with a warning)
    slow = [label for label in sweep.labels if "qb=1e-05" in label]
    assert {sweep.noise_from_s[label] for label in slow} == {0.0}
    warning = next(w for w in sweep.warnings if "too short to leave out the start-up" in w)
    assert slow[0] in warning
    # their start-up outlasts the file (43 s and more against 15 s): the advice says so
    needed = float(re.search(r"Record at least (\d+) s", warning).group(1))
    assert needed >= 2 * inputs.t[-1]
    for label, config in zip(sweep.labels, grid):
        single = replay_recording(inputs, ReplayOptions(configs=(config,)))
        assert single.metrics["noise"]["kalman"] == sweep.metrics["noise"][label]
        assert _plain(single.metrics["truth"]["kalman"]) == _plain(sweep.metrics["truth"][label])
        assert single.noise_from_s["kalman"] == sweep.noise_from_s[label]
        for baseline in ("acc", "gyro", "board"):  # from the board filter's window, always
            assert single.metrics["noise"][baseline] == sweep.metrics["noise"][baseline]
    # the default's window, by hand: 100 Hz, the gain within 1 % of its final value and the
    # slowest closed-loop mode decayed to 1 % take about 4.9 s (docs/replay.md)
    default = sweep.labels[grid.index(KalmanConfig())]
    assert 4.0 < sweep.noise_from_s[default] < 6.0
    assert sweep.noise_from_s["acc"] == sweep.noise_from_s[default]  # the board runs the default
    by_hand = np.asarray(sweep.estimates[default])[inputs.t >= sweep.noise_from_s[default]]
    assert sweep.metrics["noise"][default].std == pytest.approx(np.std(by_hand, ddof=1))


def test_from_gives_every_estimate_one_window(recordings):
    inputs = prepare(open_recording(recordings[0]))
    result = replay_recording(inputs, ReplayOptions(score_from_s=10.0))
    assert all(10.0 <= s < 10.011 for s in result.noise_from_s.values())  # the first sample
    assert "--from" in result.noise_window
    with pytest.raises(ConfigError, match="fewer than 4 samples"):
        replay_recording(inputs, ReplayOptions(score_from_s=1e6))


def test_static_metrics_and_truth_are_reported_per_estimate(recordings):
    result = replay_recording(prepare(open_recording(recordings[1])))
    noise = result.metrics["noise"]
    assert set(noise) == {"acc", "gyro", "board", "kalman"}
    # the stream's acc angle wobbles by ±2 counts of 16384: tiny but non-zero noise
    assert 0 < noise["acc"].std_iqr < 0.02
    assert noise["kalman"].std_iqr < noise["acc"].std_iqr  # the filter smooths
    truth = result.metrics["truth"]["kalman"]
    assert truth.rmse_deg < 0.05  # the stream's truth is its nominal 20°


def test_board_reproduction_is_exact_for_the_board_filter(tmp_path):
    """A stream whose angles come from the firmware's own filter is reproduced bit for bit."""
    enc = bp.Encoder()
    hello = dict(HELLO)
    out = bytearray(enc.hello(hello))
    rng = np.random.default_rng(4)
    filt = Kalman(
        np.float32(hello["q_angle"]), np.float32(hello["q_bias"]), np.float32(hello["r_measure"])
    )
    t = 5000
    for k in range(800):
        ay = int(8000 + rng.integers(-30, 30))
        az = int(14000 + rng.integers(-30, 30))
        gx = int(12 + rng.integers(-5, 5))
        raw = struct.pack(bp.RAW_FMT, 0, ay, az, -1000, gx, 0, 0)
        acc = np.arctan2(np.float32(ay), np.float32(az)) * (np.float32(180.0) / np.float32(math.pi))
        rate = (np.float32(1) * (np.float32(gx) - np.float32(hello["gyro_bias_x"]))) / np.float32(
            hello["gyro_lsb_per_dps"]
        )
        if k == 0:
            filt.reset(acc)
            angle = acc
        else:
            angle = filt.update(acc, rate, np.float32(10000) / np.float32(1_000_000.0))
        out += enc.sample(t, raw, float(angle))
        t += 10000
    path = tmp_path / "board.mcap"
    record_bytes(path, bytes(out))
    match = replay_recording(prepare(open_recording(path))).board_match
    assert match.compared == 800
    assert match.identical == 800, match.sentence()
    assert match.max_abs_diff_deg == 0.0


def test_trials_are_summarised_beside_the_study(recordings):
    run = run_replay(
        ReplayRequest(files=tuple(recordings), options=ReplayOptions()), show_progress=False
    )
    text = run.report(as_json=False)
    assert "Experiment 1 — static, short: 3 trials" in text
    assert "trial 3" in text and "study" in text and "0.192" in text
    data = json.loads(run.report(as_json=True))
    assert [t["trial"] for t in data["trials"]] == [1, 2, 3]
    assert data["trials"][0]["kalman"][0]["q_angle"] == 0.001
    assert data["study"]["static"]["kalman"] == 0.075
    assert format_results(run.results) == text
    assert results_json(run.results) == data


def test_replayed_mcap_has_the_original_topics_and_one_per_configuration(recordings, tmp_path):
    out = tmp_path / "replayed.mcap"
    options = ReplayOptions(
        configs=kalman_grid("0.001,0.01", None, None), filters=("kalman", "complementary")
    )
    run_replay(
        ReplayRequest(files=(recordings[0],), options=options, mcap_out=out), show_progress=False
    )
    report = check_mcap(out)  # Foxglove's reader opens it; every message fits its schema
    counts = open_recording(out).topic_counts
    original = open_recording(recordings[0]).topic_counts
    for topic, count in original.items():
        assert counts[topic] == count  # every original channel, also the empty ones
    assert counts["/replay/kalman_00"] == counts["/replay/kalman_01"] == 1500
    assert counts["/replay/complementary"] == 1500
    names = {m["name"] for m in report["metadata"]}
    assert layout.META_REPLAY in names and layout.META_DEVICE in names
    # the replayed file is itself a recording replay can read
    again = open_recording(out)
    assert len(again.load_samples()) == 1500


def test_replay_csv_reads_in_r(recordings, tmp_path):
    out = tmp_path / "series.csv"
    run_replay(
        ReplayRequest(files=(recordings[0],), options=ReplayOptions(), csv_out=out),
        show_progress=False,
    )
    spec = [
        ("time_s", "numeric", 0),
        ("angle_acc_deg", "numeric", 0),
        ("angle_gyro_deg", "numeric", 0),
        ("angle_board_kalman_deg", "numeric", 0),
        ("truth_angle_deg", "numeric", 0),
        ("replay_kalman_deg", "numeric", 0),
    ]
    check_csv_in_r(out, spec, 1500)


def test_outputs_for_several_files_need_a_folder_and_are_not_overwritten(recordings, tmp_path):
    with pytest.raises(TiltlogError, match="must be an existing folder"):
        run_replay(
            ReplayRequest(
                files=tuple(recordings), options=ReplayOptions(), mcap_out=tmp_path / "nofolder"
            ),
            show_progress=False,
        )
    existing = tmp_path / "x.mcap"
    existing.write_bytes(b"keep me")
    with pytest.raises(TiltlogError, match="already exists"):
        run_replay(
            ReplayRequest(files=(recordings[0],), options=ReplayOptions(), mcap_out=existing),
            show_progress=False,
        )
    assert existing.read_bytes() == b"keep me"


def test_bad_options_are_refused():
    with pytest.raises(ConfigError, match="Unknown filter"):
        ReplayOptions(filters=("ekf",))
    with pytest.raises(ConfigError, match="alpha"):
        ReplayOptions(alpha=1.5)


def test_ahrs_roll_is_a_replay_filter(recordings):
    result = replay_recording(
        prepare(open_recording(recordings[0])), ReplayOptions(filters=("kalman", "ahrs"))
    )
    # the stream rests at 10° about x: the AHRS roll settles there as the Kalman does
    assert abs(np.median(result.estimates["ahrs"][-300:]) - 10.0) < 0.5
    assert "ahrs" in result.metrics["noise"]


def test_a_saturated_gyro_is_reported(tmp_path):
    enc = bp.Encoder()
    hello = dict(HELLO)
    out = bytearray(enc.hello(hello))
    for k in range(300):
        gx = 32767 if 100 <= k < 110 else 12  # a jolt faster than ±250 °/s
        out += enc.sample(1000 + 10_000 * k, struct.pack(bp.RAW_FMT, 0, 0, 16384, 0, gx, 0, 0), 0.0)
    path = tmp_path / "jolt.mcap"
    record_bytes(path, bytes(out), session=Session(experiment="static"))
    result = replay_recording(prepare(open_recording(path)))
    assert any("gyro saturated on 10 samples" in w for w in result.warnings)
    assert not any("accelerometer saturated" in w for w in result.warnings)
    assert "WARNING: The gyro saturated" in format_results([result])


def test_the_gyro_angle_is_one_quantity_everywhere_on_a_recording_with_a_reset(tmp_path):
    """Replay's gyro estimate, the export's angle_gyro_deg and the recorder's /tilt are the one
    function of tiltlog.wire.units: equal to the bit (to /tilt's 9 digits), restarting at the
    board's reset at that sample's accelerometer angle (they differed by 0.297° after a reset)."""
    from tiltlog.cli.simulate import simulate_to_file
    from tiltlog.outputs.export import export_columns

    path = tmp_path / "reset.mcap"
    simulate_to_file("steps", path, options={"seed": "3", "faults": "reset:5"})
    inputs = prepare(open_recording(path))
    assert set(inputs.boot.tolist()) == {0, 1}
    replayed = replay_recording(inputs).estimates["gyro"]
    exported = export_columns(open_recording(path))["angle_gyro_deg"]
    assert np.array_equal(replayed, exported)
    with path.open("rb") as f:
        from mcap.reader import make_reader

        tilt = [
            json.loads(m.data)["angle_gyro_deg"]
            for _, _, m in make_reader(f).iter_messages(topics=[layout.TILT.topic])
        ]
    restart = int(np.argmax(inputs.boot == 1))
    # each boot converted with its own calibration, as the recorder did while recording
    assert ["%.9g" % v for v in replayed] == ["%.9g" % v for v in tilt]
    assert replayed[restart] == inputs.acc_angle[restart]
    # and it integrates the rate over the device clock from there, by hand
    by_hand = inputs.acc_angle[restart] + np.cumsum(
        inputs.gyro_rate[restart + 1 :] * np.diff(inputs.device_time_ns[restart:]) / 1e9
    )
    np.testing.assert_allclose(replayed[restart + 1 :], by_hand, rtol=0, atol=1e-9)
