"""RecordingWriter + reader: decoder batches in, a recording Foxglove and replay can read out."""

import json
import struct

import numpy as np
import pytest

from tests.helpers.realclients import check_mcap
from tests.helpers.recordings import HOST_T0, record_bytes
from tests.helpers.streams import HELLO, board_stream
from tiltlog.errors import RecordingError
from tiltlog.firmware import binary_protocol as bp
from tiltlog.recording import layout
from tiltlog.recording.reader import open_recording
from tiltlog.recording.session import Session
from tiltlog.recording.writer import RecordingWriter
from tiltlog.wire.decoder import StreamDecoder


def test_every_sample_is_kept_exactly_and_replay_columns_match(tmp_path):
    data, sent = board_stream(1234, truth=True)
    path = tmp_path / "r.mcap"
    record_bytes(path, data)
    rec = open_recording(path)
    assert not rec.recovered
    samples = rec.load_samples()
    assert len(samples) == 1234
    assert samples.seq.tolist() == [s[0] for s in sent]
    assert samples.t_us.tolist() == [s[1] for s in sent]
    expected_raw = np.array([struct.unpack(bp.RAW_FMT, s[2]) for s in sent])
    assert np.array_equal(samples.raw, expected_raw)
    # device time: 10 ms steps from the first sample, exactly
    assert samples.device_time_ns.tolist() == [k * 10_000_000 for k in range(1234)]
    assert rec.device.gyro_bias_x == pytest.approx(12.5)
    assert rec.device.uid == HELLO["uid"]
    truth = rec.load_truth()
    assert len(truth.angle_deg) == 1234
    assert np.allclose(truth.angle_deg, 30.0)
    assert truth.device_time_ns.tolist() == samples.device_time_ns.tolist()


def test_topics_counts_and_schemas_pass_the_foxglove_reader(tmp_path):
    data, _ = board_stream(500, truth=True)
    path = tmp_path / "r.mcap"
    record_bytes(path, data)
    report = check_mcap(path)
    counts = {c["topic"]: c["count"] for c in report["channels"]}
    assert counts[layout.IMU.topic] == 500
    assert counts[layout.TILT.topic] == 500
    assert counts[layout.TRUTH.topic] == 500
    assert counts[layout.BOARD_STATUS.topic] == 5
    assert counts[layout.LOG.topic] >= 2  # the banner line and the board's LOG frame
    assert counts[layout.TRANSFORM.topic] == pytest.approx(250, abs=2)  # 50 Hz over 5 s
    names = {m["name"] for m in report["metadata"]}
    assert {layout.META_DEVICE, layout.META_SESSION, layout.META_LINK_SUMMARY} <= names


def test_log_time_is_device_time_on_the_host_clock(tmp_path):
    data, _ = board_stream(300)
    path = tmp_path / "r.mcap"
    record_bytes(path, data)
    from mcap.reader import make_reader

    with path.open("rb") as f:
        msgs = [
            (m.log_time, m.publish_time, json.loads(m.data))
            for _, _, m in make_reader(f).iter_messages(topics=[layout.TILT.topic])
        ]
    log_times = np.array([m[0] for m in msgs])
    # Perfectly even spacing: the device clock, not the (batched) host receive times.
    assert set(np.diff(log_times).tolist()) == {10_000_000}
    assert log_times[0] == HOST_T0
    assert all(m[1] >= HOST_T0 for m in msgs)  # publish_time: when the bytes arrived
    gyro = [m[2]["angle_gyro_deg"] for m in msgs]
    acc = msgs[0][2]["angle_acc_deg"]
    # starts at the first accelerometer angle; bias-corrected x rate is 0 counts → no drift
    assert gyro[0] == pytest.approx(acc)
    assert gyro[-1] == pytest.approx(acc - 0.5 * 299 * 0.01 / 131.0 + 0.0, abs=0.05)


def test_a_file_killed_before_close_keeps_every_flushed_sample(tmp_path):
    data, _ = board_stream(3000)
    path = tmp_path / "killed.mcap"
    decoder = StreamDecoder()
    w = RecordingWriter(path, Session())
    half = len(data) // 2
    w.handle(decoder.feed(data[:half]), HOST_T0)
    w.flush()
    flushed = w.samples_written
    # half a second more, never flushed (chunks close each device second): lost in a crash
    w.handle(decoder.feed(data[half : half + 50 * bp.SAMPLE_FRAME_SIZE]), HOST_T0 + 1)
    w._file.flush()  # what the OS may have written anyway, cut mid-chunk below
    size = path.stat().st_size
    with path.open("r+b") as f:
        f.truncate(size - 7)
    rec = open_recording(path)
    assert rec.recovered
    assert len(rec.load_samples()) == flushed


def test_link_summary_records_the_counters(tmp_path):
    data, _ = board_stream(200)
    corrupt = bytearray(data)
    corrupt[len(corrupt) // 2] ^= 0x40
    path = tmp_path / "r.mcap"
    stats = record_bytes(path, bytes(corrupt))
    summary = open_recording(path).link_summary
    assert int(summary["crc_errors"]) == stats.crc_errors == 1
    assert int(summary["frames_lost"]) == 1
    assert int(summary["samples"]) == 199


def test_foreign_and_broken_files_get_one_sentence(tmp_path):
    not_mcap = tmp_path / "x.mcap"
    not_mcap.write_text("time,angle\n0,1\n")
    with pytest.raises(RecordingError, match="not an MCAP file"):
        open_recording(not_mcap)
    with pytest.raises(RecordingError, match="does not exist"):
        open_recording(tmp_path / "missing.mcap")
    from tiltlog.recording.mcap_writer import McapWriter

    foreign = tmp_path / "foreign.mcap"
    with foreign.open("wb") as f, McapWriter(f) as w:
        ch = w.add_channel("/camera", "json", w.add_schema("x", "jsonschema", b"{}"))
        w.add_message(ch, 1, b"{}", 1)
    rec = open_recording(foreign)
    with pytest.raises(RecordingError, match="not a tiltlog recording"):
        rec.load_samples()
    with pytest.raises(RecordingError, match="no tiltlog.device"):
        rec.require_device()
