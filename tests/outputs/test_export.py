"""tiltlog export --csv: exact values from the lossless samples, NA where nothing is known, and
a file R's plain read.csv() reads with the right names and classes (real Rscript)."""

from __future__ import annotations

import json
import struct
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from tests.helpers.realclients import check_csv_in_r
from tests.helpers.recordings import record_bytes, record_with_markers
from tests.helpers.streams import board_stream
from tiltlog.errors import ExportError, OutputError, RecordingError
from tiltlog.firmware import binary_protocol as bp
from tiltlog.outputs.csv_writer import write_series_csv
from tiltlog.outputs.export import ExportOptions, build_table, export_csv
from tiltlog.recording import layout
from tiltlog.recording.reader import open_recording

ROOT = Path(__file__).resolve().parents[2]
CHECK_R = ROOT / "tests" / "r" / "check_csv.R"
N = 400  # 4 s at 100 Hz
# (sample index, label, reference angle): set while recording, after that sample arrived
MARKERS = ((99, "hold 30", 30.0), (199, "jolt", None), (299, "hold 45", 45.0))

NUMERIC = (
    "time_s accel_x_g accel_y_g accel_z_g gyro_x_dps gyro_y_dps gyro_z_dps temperature_c "
    "angle_acc_deg angle_gyro_deg angle_board_kalman_deg gyro_rate_dps "
    "truth_angle_deg truth_rate_dps reference_angle_deg"
).split()
INTEGER = "raw_ax raw_ay raw_az raw_temp raw_gx raw_gy raw_gz t_us seq boot".split()


@pytest.fixture
def recording(tmp_path):
    data, sent = board_stream(N, truth=True)
    path = tmp_path / "trial.mcap"
    record_with_markers(path, data, MARKERS)
    return path, sent


def _read_csv(path: Path) -> pd.DataFrame:
    return pd.read_csv(path)


# ---- exact values ----
def test_raw_counts_time_and_truth_round_trip_exactly(recording, tmp_path):
    path, sent = recording
    out = tmp_path / "trial.csv"
    result = export_csv(path, out)
    table = _read_csv(out)
    assert result.rows == len(table) == N
    assert list(table.columns) == list(result.columns)
    assert table.columns[0] == "time_s"
    expected_raw = np.array([struct.unpack(bp.RAW_FMT, s[2]) for s in sent])
    raw_names = ["raw_ax", "raw_ay", "raw_az", "raw_temp", "raw_gx", "raw_gy", "raw_gz"]
    assert np.array_equal(table[raw_names].to_numpy(), expected_raw)
    assert table["seq"].tolist() == [s[0] for s in sent]
    assert table["t_us"].tolist() == [s[1] for s in sent]
    assert set(table["boot"]) == {0}
    samples = open_recording(path).load_samples()
    # time_s is the device time to the nanosecond: the parsed value is exactly ns / 1e9
    assert np.array_equal(table["time_s"].to_numpy(), samples.device_time_ns / 1e9)
    assert table["time_s"].iloc[1] == 0.01
    assert (table["truth_angle_deg"] == 30.0).all()
    assert (table["truth_rate_dps"] == 0.0).all()
    # derived values from the counts with the board's scale factors
    assert np.allclose(table["accel_y_g"], expected_raw[:, 1] / 16384, rtol=0, atol=5e-10)
    assert np.allclose(table["gyro_x_dps"], expected_raw[:, 4] / 131.0, rtol=0, atol=5e-10)
    assert np.allclose(table["temperature_c"], expected_raw[:, 3] / 340 + 36.53, rtol=0, atol=5e-7)


def _same_as_tilt_topic(table: pd.DataFrame, tilt: list[dict], column: str) -> None:
    """/tilt stores each value with %.9g: ours must print the same 9 significant digits."""
    ours = ["%.9g" % v for v in table[column]]
    recorded = ["%.9g" % m[column] for m in tilt]
    differ = [i for i, (a, b) in enumerate(zip(ours, recorded, strict=True)) if a != b]
    assert not differ, f"{column} row {differ[0]}: {ours[differ[0]]} != {recorded[differ[0]]}"


def test_tilt_columns_agree_with_the_recorders_tilt_topic(recording):
    path, _ = recording
    table = build_table(open_recording(path))
    tilt = _topic_messages(path, layout.TILT.topic)
    assert len(tilt) == len(table)
    for column in ("angle_acc_deg", "angle_gyro_deg", "angle_board_kalman_deg", "gyro_rate_dps"):
        _same_as_tilt_topic(table, tilt, column)
    drift = table["angle_gyro_deg"].iloc[-1] - table["angle_gyro_deg"].iloc[0]
    assert drift == pytest.approx(-0.5 / 131.0 * (N - 1) * 0.01)  # gx is 0.5 count off bias


def test_gyro_angle_restarts_at_each_boot_as_the_recorder_does(tmp_path):
    first, _ = board_stream(150, angle_deg=10.0)
    second, _ = board_stream(150, angle_deg=50.0, text=False)  # a reset: HELLO with seq 0
    path = tmp_path / "reset.mcap"
    record_bytes(path, first + second)
    table = build_table(open_recording(path))
    assert set(table["boot"]) == {0, 1}
    tilt = _topic_messages(path, layout.TILT.topic)
    _same_as_tilt_topic(table, tilt, "angle_gyro_deg")
    restart = int(np.argmax(table["boot"].to_numpy() == 1))
    assert table["angle_gyro_deg"][restart] == table["angle_acc_deg"][restart]
    assert table["angle_gyro_deg"][restart] == pytest.approx(50.0, abs=0.1)
    assert np.all(np.diff(table["time_s"]) > 0)


def _topic_messages(path: Path, topic: str) -> list[dict]:
    from mcap.reader import make_reader

    with path.open("rb") as f:
        return [json.loads(m.data) for _, _, m in make_reader(f).iter_messages(topics=[topic])]


# ---- NA where nothing is known ----
def test_reference_angle_and_marker_labels_with_na_elsewhere(recording, tmp_path):
    path, _ = recording
    out = tmp_path / "trial.csv"
    export_csv(path, out)
    table = _read_csv(out)
    text = out.read_text(encoding="utf-8")
    assert ",NA," in text  # missing values are written as NA
    rows = table.index[table["marker"].notna()].tolist()
    assert rows == [m[0] for m in MARKERS]  # the sample nearest each marker's time
    assert table["marker"][rows].tolist() == [m[1] for m in MARKERS]
    ref = table["reference_angle_deg"]
    assert ref[:99].isna().all()
    assert (ref[99:299] == 30.0).all()  # the jolt note leaves the reference unchanged
    assert (ref[299:] == 45.0).all()


def test_a_hardware_like_recording_has_no_truth_or_marker_columns(tmp_path):
    data, _ = board_stream(120)
    path = tmp_path / "hw.mcap"
    record_bytes(path, data)
    columns = list(build_table(open_recording(path)).columns)
    assert not {"truth_angle_deg", "truth_rate_dps", "reference_angle_deg", "marker"} & set(columns)
    # asked for explicitly, they are written all NA so every trial has the same columns
    table = build_table(open_recording(path), options=ExportOptions(topics=("truth", "markers")))
    assert list(table.columns) == [
        "time_s", "truth_angle_deg", "truth_rate_dps", "reference_angle_deg", "marker",
        "seq", "boot",
    ]  # fmt: skip
    assert table["truth_angle_deg"].isna().all() and table["marker"].isna().all()


# ---- R reads it ----
def test_r_reads_names_classes_and_na_with_plain_read_csv(recording, tmp_path):
    path, _ = recording
    out = tmp_path / "trial.csv"
    result = export_csv(path, out)
    na = {"reference_angle_deg": 99, "marker": N - len(MARKERS)}
    spec = []
    for name in result.columns:
        cls = "numeric" if name in NUMERIC else "integer" if name in INTEGER else "character"
        spec.append((name, cls, na.get(name, 0)))
    assert {c for _, c, _ in spec} == {"numeric", "integer", "character"}
    summary = check_csv_in_r(out, spec, N)
    assert summary["rows"] == N
    assert summary["time_s"] == [0, pytest.approx((N - 1) * 0.01)]
    assert summary["classes"]["marker"] == "character"


def test_r_check_fails_on_a_wrong_expectation(recording, tmp_path):
    path, _ = recording
    out = tmp_path / "trial.csv"
    result = export_csv(path, out, options=ExportOptions(topics=("/tilt",)))
    spec = [(n, "numeric", 0) for n in result.columns]  # seq and boot are integer, not numeric
    with pytest.raises(AssertionError, match="seq is integer, not numeric"):
        check_csv_in_r(out, spec, N)


def test_write_series_csv_keeps_nan_inf_text_and_digits_for_r(tmp_path):
    out = tmp_path / "series.csv"
    values = np.array([0.0, -1.5e-7, 123456.123456789, np.nan, np.inf, -np.inf, -2.0])
    columns = {
        "time_s": np.arange(7) * 0.001,
        "angle_kalman_deg": values,
        "count": np.array([0, -32768, 32767, 1, 2, 3, 4], np.int16),
        "note": np.array([None, 'say "hi", then', "ünïcode", None, None, "NA?", None], object),
    }
    assert write_series_csv(out, columns) == 7
    lines = out.read_bytes().split(b"\n")
    assert lines[0] == b"time_s,angle_kalman_deg,count,note"
    assert lines[1] == b"0.0,0.0,0,NA"
    assert lines[2] == b'0.001,-0.00000015,-32768,"say ""hi"", then"'
    assert lines[-1] == b""  # every row ends with \n
    parsed = pd.read_csv(out)
    assert parsed["angle_kalman_deg"][2] == 123456.123456789
    assert np.isnan(parsed["angle_kalman_deg"][3])
    assert parsed["note"][2] == "ünïcode"
    spec = [
        ("time_s", "numeric", 0),
        ("angle_kalman_deg", "numeric", 1),
        ("count", "integer", 0),
        ("note", "character", 4),
    ]
    check_csv_in_r(out, spec, 7)


def test_fixed_point_digits_match_the_values_to_half_a_unit(tmp_path):
    rng = np.random.default_rng(7)
    values = np.concatenate([rng.normal(0, 50, 5000), rng.normal(0, 1e-4, 5000), [1e-10, -0.5]])
    out = tmp_path / "digits.csv"
    write_series_csv(out, {"x": values}, decimals={"x": 9})
    parsed = pd.read_csv(out)["x"].to_numpy()
    # half a unit of the 9th decimal, plus the float64 rounding of x · 1e9 and of the parse
    assert np.all(np.abs(parsed - values) <= 0.5e-9 + 4 * np.spacing(np.abs(values)))
    assert "e" not in out.read_text()  # plain decimals, never an exponent


# ---- choosing columns and a range ----
def test_topics_select_column_groups(recording):
    path, _ = recording
    rec = open_recording(path)
    table = build_table(rec, options=ExportOptions(topics=("/tilt", "truth")))
    assert list(table.columns) == [
        "time_s", "angle_acc_deg", "angle_gyro_deg", "angle_board_kalman_deg", "gyro_rate_dps",
        "truth_angle_deg", "truth_rate_dps", "seq", "boot",
    ]  # fmt: skip
    with pytest.raises(ExportError, match=r"Unknown topic '/camera'.*/imu \(imu\).*/markers"):
        build_table(rec, options=ExportOptions(topics=("/camera",)))


def test_a_time_range_keeps_inclusive_rows_of_the_full_computation(recording):
    path, _ = recording
    rec = open_recording(path)
    full = build_table(rec)
    part = build_table(rec, options=ExportOptions(start_s=1.0, end_s=2.5))
    assert part["time_s"].iloc[0] == 1.0 and part["time_s"].iloc[-1] == 2.5
    assert len(part) == 151
    # values computed over the whole file: the gyro angle and reference carry into the range
    lo = int(np.flatnonzero(full["time_s"] == 1.0)[0])
    assert np.array_equal(
        part["angle_gyro_deg"].to_numpy(), full["angle_gyro_deg"].to_numpy()[lo : lo + 151]
    )
    assert part["reference_angle_deg"].iloc[0] == 30.0


@pytest.mark.parametrize(
    ("start", "end", "message"),
    [
        (2.0, 1.0, r"start time 2 s must be before the end time 1 s"),
        (1.0, 1.0, r"start time 1 s must be before"),
        (-1.0, None, r"start time -1 s is outside the recording: .* lasts 3\.990 s"),
        (None, 10.0, r"end time 10 s is outside the recording"),
        (float("nan"), None, r"start time must be a number of seconds"),
        (1.001, 1.005, r"no samples between 1\.001 s and 1\.005 s"),
    ],
)
def test_bad_ranges_get_one_sentence(recording, start, end, message):
    path, _ = recording
    with pytest.raises(ExportError, match=message):
        build_table(open_recording(path), options=ExportOptions(start_s=start, end_s=end))


# ---- bad input ----
def test_bad_inputs_and_outputs_get_one_sentence(recording, tmp_path):
    path, _ = recording
    not_mcap = tmp_path / "x.mcap"
    not_mcap.write_text("time,angle\n0,1\n")
    with pytest.raises(RecordingError, match="is not an MCAP file"):
        export_csv(not_mcap, tmp_path / "a.csv")
    from tiltlog.recording.mcap_writer import McapWriter

    foreign = tmp_path / "foreign.mcap"
    with foreign.open("wb") as f, McapWriter(f) as w:
        ch = w.add_channel("/camera", "json", w.add_schema("x", "jsonschema", b"{}"))
        w.add_message(ch, 1, b"{}", 1)
    with pytest.raises(
        RecordingError, match="has no /imu/frames topic; it is not a tiltlog recording"
    ):
        export_csv(foreign, tmp_path / "a.csv")
    with pytest.raises(OutputError, match=r"folder .*nowhere does not exist"):
        export_csv(path, tmp_path / "nowhere" / "a.csv")
    with pytest.raises(OutputError, match="is a folder; give the name of a file"):
        export_csv(path, tmp_path)
    existing = tmp_path / "done.csv"
    existing.write_text("keep me\n")
    with pytest.raises(OutputError, match=r"done\.csv already exists; .* add --force"):
        export_csv(path, existing)
    assert existing.read_text() == "keep me\n"
    assert export_csv(path, existing, options=ExportOptions(force=True)).rows == N
    assert existing.read_text().startswith("time_s,")
    with pytest.raises(OutputError, match="is also an input"):
        export_csv(path, path, options=ExportOptions(force=True))
    assert open_recording(path).load_samples() is not None  # the input is untouched
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []


def test_write_series_csv_refuses_unequal_columns_and_names_r_would_rename(tmp_path):
    with pytest.raises(OutputError, match="same length, not a=2, b=3"):
        write_series_csv(tmp_path / "a.csv", {"a": np.zeros(2), "b": np.zeros(3)})
    with pytest.raises(OutputError, match="'angle deg' would be renamed by R"):
        write_series_csv(tmp_path / "a.csv", {"angle deg": np.zeros(2)})
    assert not (tmp_path / "a.csv").exists()
