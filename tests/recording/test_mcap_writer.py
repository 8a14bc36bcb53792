"""tiltlog.recording.mcap_writer, judged by real readers: the mcap Python library and @mcap/core."""

import io
import json
import struct

import pytest
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader

from tests.helpers.realclients import check_mcap
from tiltlog.recording.mcap_writer import METADATA_CRC_KEY, McapWriter, metadata_crc

SCHEMA = json.dumps(
    {"type": "object", "properties": {"i": {"type": "integer"}}, "required": ["i"]}
).encode()


def write_file(stream, *, n_chunks=3, per_chunk=50):
    w = McapWriter(stream, profile="tiltlog", library="tiltlog test")
    sid = w.add_schema("test.Counter", "jsonschema", SCHEMA)
    a = w.add_channel("/a", "json", sid)
    b = w.add_channel("/b", "json", sid, {"unit": "count"})
    w.add_metadata("session", {"trial": "1"})
    t = 0
    for _ in range(n_chunks):
        times = list(range(t, t + per_chunk))
        w.add_messages(a, times, [json.dumps({"i": i}).encode() for i in times], times)
        w.add_message(b, t, json.dumps({"i": -t}).encode(), t + 5, sequence=7)
        w.flush_chunk()
        t += per_chunk
    return w


def test_indexed_python_reader_sees_every_message_in_order():
    buf = io.BytesIO()
    write_file(buf).finish()
    buf.seek(0)
    reader = make_reader(buf)
    summary = reader.get_summary()
    assert summary.statistics.message_count == 153
    assert summary.statistics.channel_message_counts == {1: 150, 2: 3}
    assert len(summary.chunk_indexes) == 3
    values = [json.loads(m.data)["i"] for _, _, m in reader.iter_messages(topics=["/a"])]
    assert values == list(range(150))
    b_msgs = [m for _, _, m in reader.iter_messages(topics=["/b"])]
    assert [(m.log_time, m.publish_time, m.sequence) for m in b_msgs] == [
        (0, 5, 7),
        (50, 55, 7),
        (100, 105, 7),
    ]
    crc = {METADATA_CRC_KEY: metadata_crc("session", {"trial": "1"})}
    assert [(m.name, m.metadata) for m in reader.iter_metadata()] == [
        ("session", {"trial": "1", **crc})
    ]


def test_crcs_validate_in_a_streaming_read():
    buf = io.BytesIO()
    write_file(buf).finish()
    buf.seek(0)
    records = list(StreamReader(buf, validate_crcs=True).records)
    assert sum(type(r).__name__ == "Message" for r in records) == 153


def test_foxglove_reader_opens_the_file(tmp_path):
    path = tmp_path / "w.mcap"
    with path.open("wb") as f, write_file(f):
        pass
    report = check_mcap(path)
    assert report["messageCount"] == 153
    counts = {c["topic"]: c["count"] for c in report["channels"]}
    assert counts == {"/a": 150, "/b": 3}
    assert report["profile"] == "tiltlog"


def test_a_file_cut_after_a_flush_keeps_every_flushed_message(tmp_path):
    """What the recorder relies on for kill -9: flushed chunks are complete on disk."""
    path = tmp_path / "cut.mcap"
    with path.open("wb") as f:
        w = write_file(f, n_chunks=2)
        w.add_message(1, 999, b'{"i": 999}', 999)  # in the open chunk: lost on a crash
        f.flush()
        cut = path.read_bytes()
    records = []
    # The cut tail is reported (mcap's stream reader raises struct.error on a short read).
    with pytest.raises((McapError, struct.error)):
        for record in StreamReader(io.BytesIO(cut + b"\x06\xff"), validate_crcs=True).records:
            records.append(record)
    messages = [r for r in records if type(r).__name__ == "Message"]
    assert len(messages) == 102


def test_chunk_closes_by_size():
    buf = io.BytesIO()
    w = McapWriter(buf, chunk_size=1000)
    sid = w.add_schema("s", "jsonschema", b"{}")
    ch = w.add_channel("/x", "json", sid)
    for i in range(100):
        w.add_message(ch, i, b"x" * 100, i)
    w.finish()
    buf.seek(0)
    assert len(make_reader(buf).get_summary().chunk_indexes) >= 9


def test_uncompressed_chunks_are_readable_too():
    buf = io.BytesIO()
    w = McapWriter(buf, compression="")
    ch = w.add_channel("/x", "json", w.add_schema("s", "jsonschema", b"{}"))
    w.add_messages(ch, [1, 2], [b"{}", b"[]"], [1, 2])
    w.finish()
    buf.seek(0)
    assert [m.data for _, _, m in make_reader(buf).iter_messages()] == [b"{}", b"[]"]
    # The footer's summary CRC is computed (not left 0).
    assert struct.unpack_from("<I", buf.getvalue(), len(buf.getvalue()) - 12)[0] != 0


def test_chunk_groups_keep_channels_in_chunks_of_their_own():
    buf = io.BytesIO()
    w = McapWriter(buf)
    sid = w.add_schema("s", "jsonschema", b"{}")
    bulky = w.add_channel("/bulky", "json", sid)
    lean = w.add_channel("/lean", "json", sid, chunk_group=1)
    for second in range(3):
        t = list(range(second * 100, second * 100 + 100))
        w.add_messages(bulky, t, [b'{"x": 1}'] * 100, t)
        w.add_message(lean, t[0], b"{}", t[0])
        w.flush_chunk()
    w.finish()
    buf.seek(0)
    reader = make_reader(buf)
    chunks = reader.get_summary().chunk_indexes
    assert len(chunks) == 6
    assert sorted(tuple(c.message_index_offsets) for c in chunks) == [(1,)] * 3 + [(2,)] * 3
    # and a reader that merges by time still sees every message in order
    times = [m.log_time for _, _, m in reader.iter_messages(log_time_order=True)]
    assert times == sorted(times) and len(times) == 303
