"""The incremental decoder against a byte-by-byte reference built on bp.check_frame, and against
streams whose every frame, corruption and text line is known."""

from __future__ import annotations

import struct

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tiltlog.firmware import binary_protocol as bp
from tiltlog.wire.decoder import (
    DEFAULT_MAX_LINE,
    Ack,
    Error,
    Frame,
    Hello,
    Log,
    Reset,
    Status,
    StreamDecoder,
    TextLine,
    Truth,
    decode_all,
    merge_batches,
)

SETTINGS = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
MAX_LINE = 1024
_BAD_TEXT_BYTES = set(range(0x20)) - {0x04, 0x08, 0x09, 0x0D, 0x1B} | {0x7F}


def hello_info(**over):
    info = {
        "protocol_version": 1, "fw_major": 0, "fw_minor": 1, "fw_patch": 0,
        "uid": b"\x01\x02\x03\x04\x05\x06\x07\x08", "sample_rate_hz": 100,
        "accel_range_g": 2, "gyro_range_dps": 250, "dlpf_cfg": 3, "accel_lsb_per_g": 16384,
        "gyro_lsb_per_dps": 131.0, "acc_num_axis": 1, "acc_den_axis": 2, "gyro_axis": 0,
        "gyro_sign": 1, "gyro_bias_x": 1.5, "gyro_bias_y": -2.0, "gyro_bias_z": 0.25,
        "q_angle": 0.001, "q_bias": 0.003, "r_measure": 0.03,
        "ticks_period": bp.TICKS_PERIOD_RP2040,
    }  # fmt: skip
    info.update(over)
    return info


def status_values(t_us, samples=0):
    return {"t_us": t_us, "uptime_ms": 5, "samples": samples, "overruns": 1, "i2c_errors": 2,
            "dropped": 3, "loop_max_us": 900}  # fmt: skip


# ------------------------------------------------------------ reference model


def _is_text(body: bytes) -> bool:
    if body.endswith(b"\r"):
        body = body[:-1]
    if any(b in _BAD_TEXT_BYTES for b in body):
        return False
    try:
        body.decode("utf-8")
    except UnicodeDecodeError:
        return False
    return True


def reference(data: bytes, max_line: int = MAX_LINE):
    """Items of a whole capture, the slow obvious way: ("frame", bytes) and ("text", str)."""
    items, region, i = [], bytearray(), 0

    def emit(piece: bytes) -> None:
        if _is_text(piece):
            items.append(("text", (piece[:-1] if piece.endswith(b"\r") else piece).decode()))

    def lines() -> None:
        pieces = bytes(region).split(b"\n")
        for k, piece in enumerate(pieces):
            while len(piece) > max_line:
                emit(piece[:max_line])
                piece = piece[max_line:]
            if piece or k < len(pieces) - 1:  # the unterminated last piece only if non-empty
                emit(piece)
        region.clear()

    while i < len(data):
        length = bp.check_frame(data, i, len(data))
        if length > 0:
            lines()
            items.append(("frame", data[i : i + length]))
            i += length
        else:  # no frame here (0, "needs more bytes", means cut off at the end)
            region.append(data[i])
            i += 1
    lines()
    return items


def decoded_items(batch):
    """The same items from the decoder's batch, frames re-identified by their bytes."""
    items, sample_frames = [], batch.frames
    done = 0

    def samples_until(index):
        nonlocal done
        for k in range(done, index):
            start = k * bp.SAMPLE_FRAME_SIZE
            items.append(("frame", sample_frames[start : start + bp.SAMPLE_FRAME_SIZE]))
        done = max(done, index)

    for index, rec in batch.in_order():
        samples_until(index)
        if isinstance(rec, TextLine):
            items.append(("text", rec.text))
        elif not isinstance(rec, Reset):
            items.append(("record", rec))
    samples_until(len(batch.samples))
    return items


def frame_record_matches(frame: bytes, rec) -> bool:
    """Does a decoded record carry exactly what this frame's bytes say?"""
    ftype, seq, plen = bp.frame_header(frame, 0)
    payload = frame[bp.HEADER_SIZE : bp.HEADER_SIZE + plen]
    if rec.seq != seq:
        return False
    if isinstance(rec, Hello):
        return ftype == bp.HELLO and dict(rec.info) == bp.unpack_hello(payload)
    if isinstance(rec, Status):
        values = struct.unpack_from(bp.STATUS_FMT, payload)
        return (
            ftype == bp.STATUS
            and (
                rec.t_us,
                rec.uptime_ms,
                rec.samples,
                rec.overruns,
                rec.i2c_errors,
                rec.dropped,
                rec.loop_max_us,
            )
            == values
        )
    if isinstance(rec, Ack):
        return ftype == bp.ACK and (rec.cmd_type, rec.cmd_seq) == struct.unpack_from(
            bp.ACK_FMT, payload)  # fmt: skip
    if isinstance(rec, Error):
        head = struct.unpack_from(bp.ERROR_FMT, payload)
        return ftype == bp.ERROR and (rec.cmd_type, rec.cmd_seq, rec.code) == head and (
            rec.message == bp.unpack_text(payload, bp.ERROR_SIZE))  # fmt: skip
    if isinstance(rec, Log):
        return ftype == bp.LOG and (rec.level, rec.text) == (payload[0], bp.unpack_text(payload, 1))
    if isinstance(rec, Truth):
        t_us, angle, rate = struct.unpack_from(bp.TRUTH_FMT, payload)
        return ftype == bp.TRUTH and (rec.t_us, rec.angle_deg, rec.rate_dps) == (t_us, angle, rate)
    if isinstance(rec, Frame):
        return (rec.type, rec.payload) == (ftype, payload)
    return False


def same_items(got, want) -> bool:
    if len(got) != len(want):
        return False
    for (gk, gv), (wk, wv) in zip(got, want):
        if wk == "text":
            if (gk, gv) != (wk, wv):
                return False
        elif gk == "frame":
            if gv != wv:
                return False
        elif gk != "record" or not frame_record_matches(wv, gv):
            return False
    return True


def feed_chunked(data: bytes, cuts: list[int], **kwargs):
    dec = StreamDecoder(**kwargs)
    batches, start = [], 0
    for cut in sorted(set(c % (len(data) + 1) for c in cuts)):
        batches.append(dec.feed(data[start:cut]))
        start = cut
    batches.append(dec.feed(data[start:]))
    batches.append(dec.finish())
    return dec, merge_batches(batches)


# ------------------------------------------------------------ stream generator


@st.composite
def streams(draw):
    """A board's output: every frame type, text lines and garbage, some frames corrupted.

    Returns (bytes, expected items of untouched frames and text lines, counts)."""
    enc = bp.Encoder()
    parts, expected = [], []  # expected: ("frame", bytes) | ("text", str) in stream order
    sent, intact, lost_between = 0, 0, 0
    lost_since_intact, seen_intact = 0, False
    t_us = draw(st.integers(0, bp.TICKS_PERIOD_RP2040 - 1))
    last_sample_seq = None
    prev_clean = True  # the item before is a whole frame, a whole line or the start
    kinds = ["sample"] * 6 + ["status", "ack", "error", "log", "truth", "hello", "text", "garbage"]
    for k in range(draw(st.integers(1, 40))):
        kind = "hello0" if k == 0 and draw(st.booleans()) else draw(st.sampled_from(kinds))
        if kind == "text":
            text = draw(st.text(st.characters(blacklist_categories=("Cc", "Cs")), max_size=60))
            end = draw(st.sampled_from(["\n", "\r\n"]))
            parts.append((text + end).encode())
            if prev_clean:
                expected.append(("text", text))
            prev_clean = True
            continue
        if kind == "garbage":
            parts.append(draw(st.binary(min_size=1, max_size=80)))
            prev_clean = False
            continue
        if kind == "truth":
            if last_sample_seq is None:
                continue
            frame = bytes(enc.truth(last_sample_seq, t_us, 1.25, -0.5))
        elif kind in ("sample",):
            t_us = (t_us + draw(st.integers(1, 50_000))) % bp.TICKS_PERIOD_RP2040
            last_sample_seq = enc.seq
            frame = bytes(enc.sample(t_us, draw(st.binary(min_size=14, max_size=14)), 0.75))
        elif kind == "status":
            frame = bytes(enc.status(status_values(t_us, k)))
        elif kind == "ack":
            frame = bytes(enc.ack(bp.CMD_START, draw(st.integers(0, 65535))))
        elif kind == "error":
            message = draw(st.text(max_size=30))
            frame = bytes(enc.error(bp.CMD_SET_RATE, 7, bp.ERR_BAD_VALUE, message))
        elif kind == "log":
            frame = bytes(enc.log(bp.LOG_WARNING, draw(st.text(max_size=30))))
        else:  # a HELLO: seq 0 at the very start (boot), otherwise an answer to GET_INFO
            frame = bytes(enc.hello(hello_info()))
        counted = kind != "truth"
        corruption = draw(st.sampled_from(["none"] * 5 + ["flip", "drop", "insert", "cut"]))
        if corruption == "none":
            parts.append(frame)
            expected.append(("frame", frame))
            prev_clean = True
            if counted:
                sent += 1
                intact += 1
                if seen_intact:  # frames lost before the first one received are unseen
                    lost_between += lost_since_intact
                lost_since_intact, seen_intact = 0, True
            continue
        data = bytearray(frame)
        at = draw(st.integers(0, len(frame) - 1))
        if corruption == "flip":
            data[at] ^= 1 << draw(st.integers(0, 7))
        elif corruption == "drop":  # not the first A5: after a cut "A5" that would rebuild it
            # nor the last byte: the next item's first byte may equal it (an A5) and rebuild it
            del data[min(max(1, at), len(data) - 2)]
        elif corruption == "insert":  # inside the frame: before its sync it would be garbage
            # (and an A5 put right after the first A5 is just that: garbage before an intact frame)
            at = max(1, at)
            value = draw(st.integers(0, 255))
            data.insert(at, value ^ 1 if at == 1 and value == bp.SYNC0 else value)
        else:  # a cut, and the last byte kept is damaged: the bytes that follow (a next frame's
            del data[max(1, at) :]  # A5 5A …) could otherwise be the very bytes that were cut
            data[-1] ^= 1
        parts.append(bytes(data))
        prev_clean = False
        if counted:
            sent += 1
            lost_since_intact += 1
    counts = {
        "sent": sent,
        "intact": intact,
        "lost_between": lost_between,
        "unseen": sent - intact - lost_between,
    }  # before the first / after the last
    return b"".join(parts), expected, counts


def is_subsequence(want, got) -> bool:
    it = iter(got)
    return all(any(same_items([g], [w]) for g in it) for w in want)


# ------------------------------------------------------------ properties


@SETTINGS
@given(streams(), st.lists(st.integers(0, 1 << 16), max_size=12))
def test_uncorrupted_frames_and_text_come_out_exactly(stream, cuts):
    data, expected, counts = stream
    dec, batch = feed_chunked(data, cuts)
    items = decoded_items(batch)
    frames = [it for it in items if it[0] != "text"]
    # exactly the untouched frames, in order: none lost, no corrupted one accepted
    assert same_items(frames, [it for it in expected if it[0] == "frame"])
    # every untouched text line with an untouched neighbour before it, in place
    assert is_subsequence(expected, items)
    s = dec.stats
    assert s.bytes_frames + s.bytes_text + s.bytes_discarded == s.bytes_received == len(data)
    assert s.bytes_pending == 0
    assert s.frames_ok == len(frames)
    # frames lost to corruption between two received frames are exactly the sequence gaps
    assert s.frames_lost == counts["lost_between"]
    truths = s.frames_by_type.get(bp.TRUTH, 0)
    assert s.frames_ok - truths + s.frames_lost + counts["unseen"] == counts["sent"]
    assert s.resets == 0
    assert np.all(np.diff(batch.samples.device_time_ns) > 0)


@SETTINGS
@given(
    st.lists(
        st.one_of(
            st.binary(max_size=40),
            st.sampled_from([b"\xa5", b"\xa5\x5a", b"\xa5\x5a\xff", b"\n", b"\r\n", b">>> "]),
            st.builds(
                lambda e, t, r: bytes(e.sample(t, r, 1.0)),
                st.just(bp.Encoder()),
                st.integers(0, 2**30 - 1),
                st.binary(min_size=14, max_size=14),
            ),
            st.builds(lambda e, m: bytes(e.log(2, m)), st.just(bp.Encoder()), st.text(max_size=9)),
        ),
        max_size=30,
    ),
    st.lists(st.integers(0, 1 << 12), max_size=20),
    st.integers(1, 64),
)
def test_any_bytes_any_chunking_matches_reference(pieces, cuts, max_line):
    data = b"".join(pieces)
    dec, batch = feed_chunked(data, cuts, max_line=max_line)
    assert same_items(decoded_items(batch), reference(data, max_line))
    s = dec.stats
    assert s.bytes_frames + s.bytes_text + s.bytes_discarded == len(data)


@SETTINGS
@given(st.binary(max_size=600), st.lists(st.integers(0, 1 << 10), max_size=10))
def test_arbitrary_bytes_never_raise(data, cuts):
    dec, batch = feed_chunked(data, cuts)
    assert same_items(decoded_items(batch), reference(data))
    assert dec.buffered_bytes == 0


# ------------------------------------------------------------ examples


def test_valid_frame_inside_a_corrupt_one_is_found():
    enc = bp.Encoder()
    inner = bytes(enc.sample(123, bytes(range(14)), 2.0))
    # a header that claims 200 bytes of payload, swallowing the valid frame after it
    bogus = b"\xa5\x5a\xc8\x02\x00\x00" + b"\x00" * 10
    batch = decode_all(bogus + inner + b"x" * 250)
    assert batch.frames == inner
    assert batch.stats.crc_errors == 1


def test_text_lines_and_partial_line_flushing():
    enc = bp.Encoder()
    frame = bytes(enc.sample(1, bytes(14), 0.0))
    dec = StreamDecoder(line_timeout_ns=1_000)
    b1 = dec.feed(b'MicroPython v1.23\r\nType "help()"', now_ns=0)
    assert [r.text for _, r in b1.events] == ["MicroPython v1.23"]
    b2 = dec.feed(b" for more", now_ns=500)  # not yet a long gap
    assert b2.events == ()
    b3 = dec.poll(now_ns=2_000)
    assert [r.text for _, r in b3.events] == ['Type "help()" for more']
    b4 = dec.feed(b">>> " + frame + b"\xff\xfe\x00\n", now_ns=3_000)  # a frame ends the line
    assert b4.events == ((0, TextLine(">>> ")),)
    assert len(b4.samples) == 1 and dec.stats.lines_discarded == 1
    assert dec.stats.bytes_discarded == 4


def test_lines_and_held_bytes_are_bounded():
    dec = StreamDecoder(max_line=100)
    batch = dec.feed(b"y" * 250)
    assert [len(r.text) for _, r in batch.events] == [100, 100]
    assert dec.buffered_bytes == 50


def test_endless_bogus_headers_keep_memory_bounded():
    dec = StreamDecoder()
    chunk = b"\xa5\x5a\xff" * 1000
    for _ in range(100):
        dec.feed(chunk)
        assert dec.buffered_bytes <= bp.MAX_FRAME - 1 + DEFAULT_MAX_LINE
    frame = bytes(bp.Encoder().sample(5, bytes(14), 1.0))
    batch = dec.feed(frame + b"\n" * 300)  # a valid frame still comes through
    assert batch.frames == frame


def test_malformed_frames_are_reported_not_raised():
    enc = bp.Encoder()
    data = b"".join(
        bytes(enc.frame(ftype, b"\x01\x02"))
        for ftype in (bp.HELLO, bp.SAMPLE, bp.STATUS, bp.ACK, bp.ERROR, bp.TRUTH, 0x42)
    )
    data += bytes(enc.frame(bp.LOG, b""))
    batch = decode_all(data)
    kinds = [type(r) for _, r in batch.events]
    assert kinds == [Frame] * 8
    assert batch.stats.frames_malformed == 7  # the unknown type 0x42 is not "malformed"
    assert batch.stats.frames_ok == 8 and len(batch.samples) == 0


def test_hello_sets_ticks_period_and_bad_period_is_ignored():
    enc = bp.Encoder()
    data = bytes(enc.hello(hello_info(ticks_period=1 << 20))) + bytes(
        enc.hello(hello_info(ticks_period=0)))  # fmt: skip
    dec = StreamDecoder()
    dec.feed(data)
    assert dec.stats.ticks_period == 1 << 20 and dec.stats.resets == 0


# ------------------------------------------------------------ clock and boots


def samples(enc, times, raw=bytes(14)):
    return b"".join(bytes(enc.sample(t, raw, 0.0)) for t in times)


def test_clock_unwraps_across_many_wraps():
    period = bp.TICKS_PERIOD_RP2040
    step = 300_000_000  # < period / 2: each step is unambiguous
    start = period - 1000
    true_us = [start + k * step for k in range(40)]  # about 11 wraps
    enc = bp.Encoder()
    data = samples(enc, [u % period for u in true_us])
    dec, batch = feed_chunked(data, [37, 100, 555])
    assert batch.samples.device_time_ns.tolist() == [u * 1000 for u in true_us]
    assert dec.stats.resets == 0 and set(batch.samples.boot.tolist()) == {0}


def test_clock_uses_hello_period_and_status_times():
    period = 1 << 20
    enc = bp.Encoder()
    data = bytes(enc.hello(hello_info(ticks_period=period)))
    true_us = [k * 400_000 for k in range(1, 12)]
    data += samples(enc, [u % period for u in true_us[:-1]])
    data += bytes(enc.status(status_values(true_us[-1] % period)))
    batch = decode_all(data)
    assert batch.samples.device_time_ns.tolist() == [u * 1000 for u in true_us[:-1]]
    status = batch.events[-1][1]
    assert isinstance(status, Status) and status.device_time_ns == true_us[-1] * 1000


def test_truth_repeats_its_sample_and_is_outside_the_sequence():
    enc = bp.Encoder()
    data = bytes(enc.hello(hello_info()))
    for k in range(5):
        seq = enc.seq
        data += bytes(enc.sample(1000 * k, bytes(14), 0.0)) + bytes(enc.truth(seq, 1000 * k, 1, 2))
    batch = decode_all(data)
    assert not any(isinstance(r, Truth) for _, r in batch.events)  # they come as columns
    truths = batch.truths.records()
    assert [t.seq for t in truths] == batch.samples.seq.tolist()
    assert [t.device_time_ns for t in truths] == batch.samples.device_time_ns.tolist()
    assert batch.stats.sequence_gaps == 0 and batch.stats.frames_lost == 0


def test_sequence_wrap_is_not_a_gap_and_gaps_are_counted():
    enc = bp.Encoder()
    enc.seq = 65530
    frames = [bytes(enc.sample(10 * k, bytes(14), 0.0)) for k in range(12)]
    data = b"".join(frames[:3] + frames[4:])  # one lost
    dec, batch = feed_chunked(data, [50])
    assert dec.stats.sequence_gaps == 1 and dec.stats.frames_lost == 1 and dec.stats.resets == 0


def test_reset_announced_by_hello():
    enc = bp.Encoder()
    data = bytes(enc.hello(hello_info())) + samples(enc, range(10_000, 500_000_000, 50_000_000))
    enc2 = bp.Encoder()  # the board restarted: seq 0, ticks_us from near 0
    data += b"MPY: soft reboot\r\n" + bytes(enc2.hello(hello_info())) + samples(enc2, [3_000_000])
    dec, batch = feed_chunked(data, [40, 333])
    resets = [(i, r) for i, r in batch.events if isinstance(r, Reset)]
    assert resets == [(10, Reset(1, "hello", 0))]
    assert batch.samples.boot.tolist() == [0] * 10 + [1]
    assert np.all(np.diff(batch.samples.device_time_ns) > 0)
    assert batch.samples.device_time_ns[-1] - batch.samples.device_time_ns[-2] == 3_000_000 * 1000
    assert dec.stats.resets == 1 and dec.stats.sequence_gaps == 0 and dec.stats.boot == 1


def test_reset_seen_by_clock_when_hello_is_lost():
    enc = bp.Encoder()
    data = bytes(enc.hello(hello_info())) + samples(enc, range(10_000, 400_000_000, 1_000_000))
    enc2 = bp.Encoder()
    bytes(enc2.hello(hello_info()))  # sent, never received
    data += samples(enc2, [2_000_000, 2_010_000])
    dec, batch = feed_chunked(data, [7])
    resets = [r for _, r in batch.events if isinstance(r, Reset)]
    assert resets == [Reset(1, "clock", 1)]
    assert dec.stats.frames_lost == 1 and dec.stats.sequence_gaps == 1
    assert batch.samples.boot.tolist()[-3:] == [0, 1, 1]
    assert np.all(np.diff(batch.samples.device_time_ns) > 0)


def test_get_info_hello_is_not_a_reset():
    enc = bp.Encoder()
    data = bytes(enc.hello(hello_info())) + samples(enc, [1, 2, 3])
    data += bytes(enc.hello(hello_info(sample_rate_hz=200))) + samples(enc, [4])
    dec, batch = feed_chunked(data, [])
    assert dec.stats.resets == 0 and dec.hello["sample_rate_hz"] == 200
    assert batch.samples.device_time_ns.tolist() == [1000, 2000, 3000, 4000]


# ------------------------------------------------------------ through a real serial device node


def test_recorder_loop_over_a_pty():
    """The module docstring's loop, reading a pty through pyserial while a writer feeds it."""
    import os
    import threading
    import time

    import serial

    enc = bp.Encoder()
    data = b"MicroPython v1.23.0 on 2024-06-02; Raspberry Pi Pico\r\n>>> "
    data += bytes(enc.hello(hello_info()))
    for k in range(3000):
        data += bytes(enc.sample(k * 1000, bytes(range(k % 200, k % 200 + 14)), k / 10))
        if k % 1000 == 999:
            data += bytes(enc.status(status_values(k * 1000, k + 1))) + b"tick\r\n"
    master, slave = os.openpty()
    port = serial.Serial(os.ttyname(slave), timeout=0.05)
    try:
        writer = threading.Thread(target=lambda: [os.write(master, data[o : o + 700])
                                                  for o in range(0, len(data), 700)])  # fmt: skip
        writer.start()
        dec, batches, deadline = StreamDecoder(), [], time.monotonic() + 20
        while dec.stats.bytes_received < len(data) and time.monotonic() < deadline:
            batches.append(dec.feed(port.read(port.in_waiting or 1), now_ns=time.monotonic_ns()))
        batches.append(dec.finish())
        writer.join()
    finally:
        port.close()
        os.close(master)
        os.close(slave)
    batch = merge_batches(batches)
    assert len(batch.samples) == 3000 and dec.stats.crc_errors == 0
    assert batch.frames == decode_all(data).frames
    texts = [r.text for _, r in batch.events if isinstance(r, TextLine)]
    assert texts == ["MicroPython v1.23.0 on 2024-06-02; Raspberry Pi Pico", ">>> "] + ["tick"] * 3
    assert [i for i, r in batch.events if isinstance(r, Status)] == [1000, 2000, 3000]


def _simulated_stream(seed: int) -> bytes:
    """What a simulated board sends: SAMPLE + TRUTH pairs, with STATUS frames, a reset whose
    HELLO is lost (the clock steps back, seq restarts), a ticks wrap and some damaged bytes."""
    rng = np.random.default_rng(seed)
    enc = bp.Encoder()
    out = bytearray(enc.hello(hello_info()))
    t_us = bp.TICKS_PERIOD_RP2040 - 300_000  # wraps during the first boot
    for k in range(1500):
        if k == 900:  # a reset: a new encoder (seq 0), ticks from near 0, its HELLO lost
            enc, t_us = bp.Encoder(), 5_000
        seq = enc.seq
        t_us = (t_us + 1000) % bp.TICKS_PERIOD_RP2040
        frame = bytearray(enc.sample(t_us, rng.bytes(14), float(k)))
        truth = bytearray(enc.truth(seq, t_us, float(rng.normal()), float(rng.normal())))
        if k % 311 == 7:
            frame[10] ^= 0x10  # a flipped bit: the pair is left to the slow paths
        if k % 257 == 100:
            del truth[5]  # a lost byte in the truth
        out += frame + truth
        if k % 200 == 199:
            out += enc.status(status_values(t_us, k))
    return bytes(out)


def _decoded(data: bytes, piece: int):
    dec = StreamDecoder()
    batches = [dec.feed(data[i : i + piece]) for i in range(0, len(data), piece)]
    return merge_batches([*batches, dec.finish()])


def test_sample_truth_pairs_decode_as_the_frame_by_frame_path_does():
    """Fed whole, the pairs take the fast path; fed in pieces shorter than a pair, every TRUTH
    goes the general path one frame at a time: the same records, in the same places."""
    data = _simulated_stream(3)
    whole = _decoded(data, len(data))
    for piece in (7, 53, 4096):
        part = _decoded(data, piece)
        assert part.in_order() == whole.in_order()
        assert part.events == whole.events
        for name in ("index", "event_pos", "seq", "t_us", "device_time_ns", "boot", "angle_deg"):
            assert np.array_equal(getattr(part.truths, name), getattr(whole.truths, name)), name
        assert part.frames == whole.frames
        assert part.stats == whole.stats
    assert whole.stats.resets == 1 and whole.stats.crc_errors > 0
    assert len(whole.truths) > 1400
    truths = whole.truths
    # each truth describes the sample just before it, unless that sample was damaged
    before = truths.index - 1
    own = truths.seq == whole.samples.seq[before]
    assert own.sum() >= len(truths) - 5
    assert np.array_equal(truths.device_time_ns[own], whole.samples.device_time_ns[before][own])
    assert np.array_equal(truths.boot[own], whole.samples.boot[before][own])
