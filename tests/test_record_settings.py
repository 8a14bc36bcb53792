"""What `tiltlog record` sets before it streams, through the simulated board (the firmware's own
loop on the emulated MPU6050, behind sim://): the on-board filter (CMD_SET_FILTER, confirmed by
the HELLO that follows), and the session's experiment from the scenario the board plays."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from tests.helpers.cli import assert_one_sentence_error, run
from tiltlog.errors import BoardError, ConfigError
from tiltlog.experiments import Experiment
from tiltlog.firmware import binary_protocol as bp
from tiltlog.firmware.main import Firmware
from tiltlog.kalman import KalmanConfig, kalman_filter
from tiltlog.record import RecordOptions, parse_filter_value, record_session
from tiltlog.recording.reader import open_recording
from tiltlog.recording.session import Session
from tiltlog.replay import board_reproduction, prepare
from tiltlog.wire.clock import boot_spans

WANTED = {"q_angle": 0.0213, "q_bias": 0.00041, "r_measure": 0.0712}  # far from the defaults


def f32(value: float) -> float:
    return struct.unpack("<f", struct.pack("<f", value))[0]


def host_replay(inputs, config: KalmanConfig) -> np.ndarray:
    """The Kalman filter over the recording's inputs, restarted at each boot, as float32."""
    out = np.empty(len(inputs.t), dtype=np.float32)
    for lo, hi in boot_spans(inputs.boot):
        run = kalman_filter(inputs.acc_angle[lo:hi], inputs.gyro_rate[lo:hi], inputs.dt[lo:hi],
                            config)  # fmt: skip
        out[lo:hi] = run.angle[0]
    return out


def assert_board_ran(path, wanted: dict[str, float]) -> None:
    rec = open_recording(path)
    device = rec.require_device()
    assert {k: getattr(device, k) for k in wanted} == {k: f32(v) for k, v in wanted.items()}
    inputs = prepare(rec)
    match = board_reproduction(inputs)
    assert match.identical == match.compared == len(inputs.t) > 0, match
    # Independently: the filter with the board's (float32) parameters gives the board's angle,
    # the defaults do not: the board really ran the new parameters from the first sample.
    ran = KalmanConfig(**{k: f32(v) for k, v in wanted.items()})
    assert np.array_equal(host_replay(inputs, ran), inputs.board_angle)
    assert not np.array_equal(host_replay(inputs, KalmanConfig()), inputs.board_angle)


def test_the_filter_tune_finds_runs_on_the_board_and_is_in_the_recording(tmp_path):
    path = tmp_path / "tuned.mcap"
    result = record_session(
        RecordOptions(port="sim://static?duration=8&seed=3", output=path, **WANTED)
    )
    assert result.samples == 800
    assert_board_ran(path, WANTED)


def test_a_reset_board_gets_the_filter_again(tmp_path):
    path = tmp_path / "reset.mcap"
    result = record_session(
        RecordOptions(port="sim://static?duration=8&seed=3&faults=reset:4", output=path, **WANTED)
    )
    assert result.resets == 1
    assert len(boot_spans(prepare(open_recording(path)).boot)) == 2
    assert_board_ran(path, WANTED)


def test_a_parameter_not_given_keeps_the_boards_own(tmp_path):
    path = tmp_path / "q-only.mcap"
    record_session(RecordOptions(port="sim://static?duration=3", output=path, q_angle=0.02))
    default = KalmanConfig()  # the firmware's defaults are the Arduino library's
    assert_board_ran(
        path, {"q_angle": 0.02, "q_bias": default.q_bias, "r_measure": default.r_measure}
    )


def test_record_on_the_command_line_sets_the_filter(tmp_path):
    path = tmp_path / "cli.mcap"
    done = run("record", "--port", "sim://static?duration=3&seed=5", "-o", str(path), "--no-live",
               "--q", "0.0213", "--q-bias", "0.00041", "--r", "0.0712")  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert_board_ran(path, WANTED)


@pytest.mark.parametrize(
    ("value", "fragment"),
    [
        ("0.001,0.01", "takes one value when recording"),
        ("1e-4:1e-2:5log", "takes one value when recording"),
        ("abc", "must be a number"),
        ("-1", "positive finite"),
        ("1e40", "32-bit floats"),
    ],
)
def test_a_filter_value_the_board_cannot_run_is_one_sentence(tmp_path, value, fragment):
    path = tmp_path / "no.mcap"
    done = run("record", "--port", "sim://static?duration=1", "-o", str(path), "--no-live",
               "--q", value)  # fmt: skip
    assert_one_sentence_error(done, "--q", fragment)
    assert not path.exists()


def test_parse_filter_value_takes_one_number():
    assert parse_filter_value("--r", " 0.025 ") == 0.025
    assert parse_filter_value("--r", None) is None
    with pytest.raises(ConfigError, match="one value"):
        parse_filter_value("--r", "0.01,0.02")


def test_a_board_that_refuses_the_filter_stops_the_recording_in_one_sentence(tmp_path):
    # 1e35 fits a float32 (the host sends it) but the firmware takes only values below 1e30.
    path = tmp_path / "refused.mcap"
    done = run("record", "--port", "sim://static?duration=1", "-o", str(path), "--no-live",
               "--r", "1e35")  # fmt: skip
    assert_one_sentence_error(done, "The board refused to set its filter", "r 1e+35")
    assert not path.exists()  # nothing was streamed: no file left behind


def test_a_board_that_never_confirms_the_filter_is_refused(tmp_path, monkeypatch):
    """A firmware that ACKs SET_FILTER but sends no HELLO: the recording cannot say what the
    board runs, so it does not start."""

    def ack_only(self, seq, payload, now):
        self.filter.q_angle, self.filter.q_bias, self.filter.r_measure = struct.unpack(
            bp.SET_FILTER_FMT, payload
        )
        self._restart_schedule(now)
        self._ack(bp.CMD_SET_FILTER, seq)

    monkeypatch.setattr(Firmware, "_set_filter", ack_only)
    monkeypatch.setattr("tiltlog.record.REPLY_TIMEOUT_S", 0.5)
    path = tmp_path / "silent.mcap"
    with pytest.raises(BoardError, match="sent no HELLO confirming it") as caught:
        record_session(RecordOptions(port="sim://static?duration=1", output=path, **WANTED))
    assert "\n" not in str(caught.value) and str(caught.value).endswith(").")
    assert not path.exists()


# ---- the experiment of a simulated recording ---------------------------------------------------


@pytest.mark.parametrize(
    ("url", "experiment", "references"),
    [
        ("sim://static?duration=1", Experiment.STATIC, (0.0,)),
        ("sim://long?duration=1", Experiment.LONG, (0.0,)),
        ("sim://angles?angles=0,60&hold=1&move=1", Experiment.ANGLES, (0.0, 60.0)),
        ("sim://steps?angles=0,30&hold=1", Experiment.STEPS, (0.0, 30.0)),
        ("sim://wheel?duration=1", Experiment.WHEEL, ()),
    ],
)
def test_a_simulated_recording_is_labelled_with_its_scenarios_experiment(
    tmp_path, url, experiment, references
):
    path = tmp_path / "labelled.mcap"
    record_session(RecordOptions(port=url, output=path))
    session = Session.from_metadata(open_recording(path).session)
    assert session.experiment is experiment
    assert session.ref_angles == references


def test_a_scenario_of_no_experiment_stays_free(tmp_path):
    table = tmp_path / "angles.csv"
    table.write_text("time_s,angle_deg\n0,0\n1,20\n2,20\n")
    path = tmp_path / "file.mcap"
    record_session(RecordOptions(port=f"sim://file?path={table}", output=path))
    assert Session.from_metadata(open_recording(path).session).experiment is Experiment.FREE


def test_an_explicit_experiment_wins_over_the_scenario(tmp_path):
    path = tmp_path / "explicit.mcap"
    done = run("record", "--port", "sim://angles?angles=0,60&hold=1&move=1", "-o", str(path),
               "--no-live", "--experiment", "free", "--ref-angles", "0,45")  # fmt: skip
    assert done.returncode == 0, done.stderr
    session = Session.from_metadata(open_recording(path).session)
    assert session.experiment is Experiment.FREE and session.ref_angles == (0.0, 45.0)


def test_without_experiment_the_command_line_labels_a_simulated_recording(tmp_path):
    """The issue's case: a 0→60° recording labelled free ran only the axis check in replay."""
    path = tmp_path / "angles.mcap"
    done = run("record", "--port", "sim://angles?angles=0,60&hold=3&move=1", "-o", str(path),
               "--no-live")  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert Session.from_metadata(open_recording(path).session).experiment is Experiment.ANGLES
    replayed = run("replay", str(path))
    assert replayed.returncode == 0, replayed.stderr
    assert "Accuracy" in replayed.stdout  # the angles experiment's metric, not just the axis
