"""binary_protocol: encoder round trips, what the CRC covers, FrameReader resynchronisation."""

from __future__ import annotations

import struct
from binascii import crc32

import pytest
from hypothesis import given
from hypothesis import strategies as st

from tiltlog.firmware import binary_protocol as bp


def one_frame(buf) -> tuple[int, int, bytes]:
    buf = bytes(buf)
    assert bp.check_frame(buf, 0, len(buf)) == len(buf)
    ftype, seq, plen = bp.frame_header(buf, 0)
    assert len(buf) == bp.OVERHEAD + plen
    return ftype, seq, buf[bp.HEADER_SIZE : bp.HEADER_SIZE + plen]


def f32(x):
    return struct.unpack("<f", struct.pack("<f", x))[0]


HELLO = {
    "protocol_version": 1,
    "fw_major": 0,
    "fw_minor": 1,
    "fw_patch": 2,
    "uid": b"\x01\x02\x03\x04\x05\x06\x07\x08",
    "sample_rate_hz": 1000,
    "accel_range_g": 16,
    "gyro_range_dps": 2000,
    "dlpf_cfg": 6,
    "accel_lsb_per_g": 2048,
    "gyro_lsb_per_dps": f32(16.4),
    "acc_num_axis": 1,
    "acc_den_axis": 2,
    "gyro_axis": 0,
    "gyro_sign": -1,
    "gyro_bias_x": f32(-12.25),
    "gyro_bias_y": 3.5,
    "gyro_bias_z": f32(0.1),
    "q_angle": f32(0.001),
    "q_bias": f32(0.003),
    "r_measure": f32(0.03),
    "ticks_period": 1 << 30,
}


def test_hello_round_trip_with_seq_0_first():
    enc = bp.Encoder()
    ftype, seq, payload = one_frame(enc.hello(HELLO))
    assert (ftype, seq, len(payload)) == (bp.HELLO, 0, bp.HELLO_SIZE)
    assert bp.unpack_hello(payload) == HELLO
    assert bp.unpack_hello(payload + b"future fields") == HELLO  # v1 reads its 56 bytes


@given(
    st.integers(0, 2**32 - 1),
    st.lists(st.integers(-32768, 32767), min_size=7, max_size=7),
    st.floats(-1e6, 1e6, width=32),
)
def test_sample_round_trip_keeps_the_raw_bytes_exactly(t_us, raw, angle):
    raw14 = struct.pack(">7h", *raw)
    enc = bp.Encoder()
    enc.seq = 65535
    frame = bytes(enc.sample(t_us, bytearray(raw14), angle))
    assert len(frame) == bp.SAMPLE_FRAME_SIZE
    ftype, seq, payload = one_frame(frame)
    assert (ftype, seq) == (bp.SAMPLE, 65535) and enc.seq == 0  # wraps at 2^16
    assert payload[4:18] == raw14  # copied as read: big-endian, untouched
    assert bp.unpack_sample(payload) == (t_us, tuple(raw), angle)


def test_status_ack_error_log_truth_round_trips():
    enc = bp.Encoder()
    values = dict(zip(bp.STATUS_FIELDS, (7, 1000, 999, 2, 3, 4, 321)))
    _, _, p = one_frame(enc.status(values))
    assert bp.unpack_fields(bp.STATUS_FIELDS, bp.STATUS_FMT, p) == values
    ftype, _, p = one_frame(enc.ack(bp.CMD_START, 513))
    assert ftype == bp.ACK and struct.unpack(bp.ACK_FMT, p) == (bp.CMD_START, 513)
    ftype, _, p = one_frame(enc.error(bp.CMD_SET_RATE, 9, bp.ERR_BAD_VALUE, "rate 0 Hz — no"))
    assert struct.unpack_from(bp.ERROR_FMT, p) == (bp.CMD_SET_RATE, 9, bp.ERR_BAD_VALUE)
    assert bp.unpack_text(p, bp.ERROR_SIZE) == "rate 0 Hz — no"
    ftype, _, p = one_frame(enc.log(bp.LOG_WARNING, "x" * 400))
    assert len(p) == bp.MAX_PAYLOAD and p[0] == bp.LOG_WARNING  # text cut to fit one byte len
    seq_before = enc.seq
    ftype, seq, p = one_frame(enc.truth(42, 1234, 1.5, -2.25))
    assert (ftype, seq, enc.seq) == (bp.TRUTH, 42, seq_before)  # repeats a SAMPLE's seq
    assert struct.unpack(bp.TRUTH_FMT, p) == (1234, 1.5, -2.25)


def test_sequence_counts_every_frame():
    enc = bp.Encoder()
    builders = [
        lambda: enc.hello(HELLO),
        lambda: enc.sample(0, bytes(14), 0.0),
        lambda: enc.ack(1, 2),
        lambda: enc.log(2, "hi"),
        lambda: enc.command(bp.CMD_STOP),
        lambda: enc.command(bp.CMD_SET_RATE, bp.SET_RATE_FMT, 50),
    ]
    # Each frame is a view of the encoder's buffer: read it before building the next.
    seqs = [bp.frame_header(bytes(build()), 0)[1] for build in builders]
    assert seqs == [0, 1, 2, 3, 4, 5]


def test_frame_refuses_an_oversized_payload():
    with pytest.raises(ValueError):
        bp.Encoder().frame(0x42, bytes(256))
    one_frame(bp.Encoder().frame(0x42, bytes(255)))


def test_crc_is_crc32_of_len_type_seq_payload():
    frame = bytes(bp.Encoder().command(bp.CMD_SET_RATE, bp.SET_RATE_FMT, 250))
    assert struct.unpack("<I", frame[-4:])[0] == crc32(frame[2:-4])
    assert frame[:2] == b"\xa5\x5a"


def test_every_covered_byte_is_checked_and_the_sync_is_required():
    frame = bytes(bp.Encoder().sample(99, bytes(range(14)), 3.0))
    for i in range(len(frame)):
        bad = bytearray(frame)
        bad[i] ^= 0x01
        result = bp.check_frame(bad, 0, len(bad))
        if i == 2:  # a corrupted LEN asks for more (or fewer) bytes: never a valid frame
            assert result <= 0
        else:
            assert result == -1, i


def test_check_frame_waits_for_the_rest():
    frame = bytes(bp.Encoder().ack(1, 1))
    for cut in range(len(frame)):
        assert bp.check_frame(frame, 0, cut) == 0
    assert bp.check_frame(b"\x00", 0, 1) == -1


def test_reader_finds_frames_among_garbage_and_across_chunks():
    enc = bp.Encoder()
    a = bytes(enc.command(bp.CMD_START))
    b = bytes(enc.command(bp.CMD_SET_RATE, bp.SET_RATE_FMT, 7))
    # A5 5A FF: a header claiming 255 bytes; the reader waits for them (at most 255), then
    # rejects it and finds b inside.
    stream = b"junk\xa5" + a + b"\xa5\x5a\xff" + b + b"tail" + bytes(bp.MAX_FRAME)
    reader = bp.FrameReader()
    got = []
    for i in range(len(stream)):
        got += reader.feed(stream[i : i + 1])
    assert got == [(bp.CMD_START, 0, b""), (bp.CMD_SET_RATE, 1, struct.pack("<H", 7))]


def test_reader_resyncs_inside_a_corrupt_frame():
    # A frame whose length was corrupted to claim 200 bytes swallows a valid frame that starts
    # inside it; the reader restarts after the rejected A5, so the valid frame is not lost.
    enc = bp.Encoder()
    good = bytes(enc.command(bp.CMD_STOP))
    broken = bytearray(enc.command(bp.CMD_START))
    broken[2] = 200
    stream = bytes(broken) + good + bytes(250)
    assert bp.FrameReader().feed(stream) == [(bp.CMD_STOP, 0, b"")]


def test_reader_survives_a_flood_of_garbage():
    reader = bp.FrameReader()
    assert reader.feed(b"\xa5" * 2000) == []
    frame = bytes(bp.Encoder().command(bp.CMD_EXIT))
    assert reader.feed(frame) == [(bp.CMD_EXIT, 0, b"")]


def test_unpack_text_replaces_bad_utf8():
    assert bp.unpack_text(b"\x02ok\xff", 1) == "ok?"


def independent_frame(ftype, seq, payload):
    """A frame built from docs/protocol.md alone: sync, LEN TYPE SEQ, payload, CRC-32 of those."""
    body = struct.pack("<BBH", len(payload), ftype, seq) + payload
    return b"\xa5\x5a" + body + struct.pack("<I", crc32(body))


@given(
    st.lists(st.integers(0, 2**32 - 1), min_size=7, max_size=7),
    st.integers(0, 65535),
)
def test_status_is_packed_field_by_field_into_the_documented_bytes(values, seq):
    # status() packs each u32 itself (no list, no *args on the board): the same bytes as
    # struct.pack(STATUS_FMT, ...) in a frame, for any u32 (CRCs and fields past 2**30 too).
    enc = bp.Encoder()
    enc.seq = seq
    frame = bytes(enc.status(dict(zip(bp.STATUS_FIELDS, values))))
    assert frame == independent_frame(bp.STATUS, seq, struct.pack(bp.STATUS_FMT, *values))
    assert bp.STATUS_FMT == "<" + "I" * len(bp.STATUS_FIELDS)  # what status() relies on


@given(
    st.integers(0, 2**30 - 1),
    st.binary(min_size=14, max_size=14),
    st.floats(-1e6, 1e6, width=32),
    st.integers(0, 65535),
)
def test_sample_is_the_documented_bytes(t_us, raw14, angle, seq):
    enc = bp.Encoder()
    enc.seq = seq
    frame = bytes(enc.sample(t_us, bytearray(raw14), angle))
    payload = struct.pack(bp.SAMPLE_FMT, t_us, raw14, angle)
    assert frame == independent_frame(bp.SAMPLE, seq, payload)
    # A frame built in between (in the encoder's other buffer) leaves the next SAMPLE whole.
    assert bytes(enc.ack(1, 2)) == independent_frame(bp.ACK, (seq + 1) & 0xFFFF, b"\x01\x02\x00")
    again = bytes(enc.sample(t_us, bytearray(raw14), angle))
    assert again == independent_frame(bp.SAMPLE, (seq + 2) & 0xFFFF, payload)
