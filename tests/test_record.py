"""`tiltlog record` through a real device node: the simulated board (the firmware's own loop on
the emulated MPU6050) served on a pty, opened by pyserial by its path, recorded with
record_session, and every file judged by Foxglove's reader (check_mcap).

The tests know what the board sent independently of the recorder: a tee between the device and
the pty keeps every byte that went into the pty, and the firmware objects (one per boot) count
the SAMPLE frames they wrote.
"""

from __future__ import annotations

import json
import os
import threading
import time
import tty

import numpy as np
import pytest
from mcap.reader import make_reader

from tests.helpers.recordings import assert_judged_complete, recorded_frames, served
from tests.helpers.streams import HELLO, raw_for
from tiltlog.errors import BoardError, NotATiltlogBoard
from tiltlog.firmware import binary_protocol as bp
from tiltlog.record import RecordOptions, record_session
from tiltlog.recording import layout
from tiltlog.recording.live import render_status
from tiltlog.recording.reader import open_recording


def test_ten_minutes_at_1khz_through_a_pty_lose_no_frame(tmp_path):
    """600 000 samples (10 min of device time at 1 kHz) recorded from a real device node:
    exactly the frames the board sent in those 10 minutes, byte for byte, nothing lost."""
    path = tmp_path / "ten_minutes.mcap"
    started = time.monotonic()
    with served("sim://static?rate=1000&duration=600&speed=max") as (bridge, tee):
        result = record_session(RecordOptions(port=bridge.path, output=path, duration_s=600))
        bridge.close()  # the board stops here: what it made beyond the pty is still counted
        tee.drain()
        sent_total = tee.samples_sent
        fw = tee.firmware
        assert fw.dropped == fw.i2c_errors == 0 and tee.fault_counts.resets == 0
    wall = time.monotonic() - started
    assert result.samples == 600_000 and result.stop_reason == "the duration"
    assert (result.frames_lost, result.crc_errors, result.resets) == (0, 0, 0)

    sent, decoder = tee.decoded()
    assert len(sent) == sent_total > 600_000  # the board ran on while the recorder stopped
    assert decoder.stats.crc_errors == decoder.stats.sequence_gaps == 0
    got = recorded_frames(path)
    assert np.array_equal(got, sent[:600_000])  # every frame of the ten minutes, as sent
    summary = open_recording(path).link_summary
    assert summary["samples"] == "600000"
    for key in (
        "frames_lost",
        "sequence_gaps",
        "crc_errors",
        "frames_truncated",
        "frames_malformed",
        "bytes_discarded",
        "resets",
    ):
        assert summary[key] == "0", (key, summary)
    assert float(summary["duration_s"]) <= 600.0
    counts = assert_judged_complete(path, 600_000)
    assert counts[layout.TRUTH.topic] == 600_000
    print(f"10-minute 1 kHz session through the pty: {wall:.1f} s wall")


def test_duration_is_device_time_and_gives_the_exact_sample_count(tmp_path):
    path = tmp_path / "d.mcap"
    with served("sim://static?rate=500&speed=max&seed=4") as (bridge, tee):
        result = record_session(
            RecordOptions(port=bridge.path, output=path, duration_s=3.0, experiment="static")
        )
        bridge.close()
        tee.drain()
    assert result.samples == 1500 and result.stop_reason == "the duration"
    sent, _ = tee.decoded()
    got = recorded_frames(path)
    assert np.array_equal(got, sent[:1500])
    times = open_recording(path).load_samples().device_time_ns
    assert times[-1] <= 3_000_000_000 < times[-1] + 2_000_000  # the next sample is past 3 s
    counts = assert_judged_complete(path, 1500)
    # The true angle of each kept sample, and none beyond the duration.
    assert counts[layout.TRUTH.topic] == 1500
    assert result.summary().startswith("Recorded 1500 samples (3.0 s at 500.")


def test_a_pulled_cable_keeps_every_sample_received(tmp_path):
    """unplug:T in-process: Disconnected, one sentence, the file complete and indexed."""
    path = tmp_path / "pulled.mcap"
    with served("sim://static?rate=1000&speed=max&faults=unplug:2.5") as (bridge, tee):
        try:
            record_session(RecordOptions(port=bridge.path, output=path))
        except Exception as err:  # noqa: BLE001 - the type and the sentence are checked below
            error = err
        else:
            raise AssertionError("a pulled cable must end the recording with an error")
        assert tee.fault_counts.unplugged
    assert type(error).__name__ == "Disconnected"
    message = str(error)
    assert message.startswith("The board disconnected after ")
    assert message.count(". ") == 1 and message.endswith("record again.")  # one sentence + hint
    got = recorded_frames(path)
    assert f"holds all {len(got)} samples received" in message
    sent, _ = tee.decoded()
    # What arrived before the pull is a prefix of what was sent, byte for byte. (Bytes still in
    # the pty when the cable went are lost with it, as on a real USB unplug.)
    assert len(got) > 1500 and np.array_equal(got, sent[: len(got)])
    assert_judged_complete(path, len(got))


# ---- a device whose text would drive the user's terminal ----

# Erase the screen, retitle the window (OSC, ended by ST: a BEL would make the decoder drop the
# line as binary), a C1 CSI, a backspace and a tab: all of it valid UTF-8 text on the wire.
ESCAPES = "\x1b[2J\x1b]0;pwned\x1b\\ \x9b31mred\x08\tend"
ESCAPES_SHOWN = "\\x1b[2J\\x1b]0;pwned\\x1b\\ \\x9b31mred\\x08\\tend"


def _raw_controls(text: str) -> list[str]:
    """The control characters (C0 but line breaks, DEL, C1) in text shown to the user."""
    return [ch for ch in text if (ord(ch) < 0x20 and ch != "\n") or 0x7F <= ord(ch) <= 0x9F]


class PtyDevice(threading.Thread):
    """A device node (pty) served by a thread: `greeting` at once, then each command frame the
    recorder sends answered by `answer(device, type, seq, payload)` (bytes to send, or None);
    while `streaming`, 10 SAMPLE frames (100 Hz of device time) every 0.1 s of wall time,
    with `during(encoder)` sent after the first ones."""

    def __init__(self, greeting: bytes, answer, during=None) -> None:
        super().__init__(daemon=True)
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        self.path = os.ttyname(self.slave)
        self.encoder = bp.Encoder()
        self.streaming = False
        self._answer = answer
        self._during = during
        self._sent_samples = 0
        self._done = threading.Event()
        os.write(self.master, greeting)

    def run(self) -> None:
        import select

        reader = bp.FrameReader()
        next_batch = 0.0
        while not self._done.is_set():
            if select.select([self.master], [], [], 0.01)[0]:
                try:
                    data = os.read(self.master, 4096)
                except OSError:
                    return
                for ftype, seq, payload in reader.feed(data):
                    reply = self._answer(self, ftype, seq, payload)
                    if reply:
                        os.write(self.master, reply)
            if self.streaming and time.monotonic() >= next_batch:
                os.write(self.master, self._samples(10))
                next_batch = time.monotonic() + 0.1

    def _samples(self, n: int) -> bytes:
        out = bytearray()
        for _ in range(n):
            k = self._sent_samples
            out += self.encoder.sample(1000 + k * 10_000, raw_for(30.0, k=k), 30.0)
            self._sent_samples += 1
            if k == 2 and self._during is not None:
                out += self._during(self.encoder)
        return bytes(out)

    def __enter__(self) -> PtyDevice:
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self._done.set()
        self.join(2)
        os.close(self.master)
        os.close(self.slave)


def _a_board(start_reply=None):
    """A tiltlog board's answers: HELLO for GET_INFO, an ACK for every command; START starts the
    stream, or gets start_reply(device, seq) instead."""

    def answer(device: PtyDevice, ftype: int, seq: int, _payload: bytes) -> bytes | None:
        enc = device.encoder
        if ftype == bp.CMD_GET_INFO:
            return bytes(enc.hello(HELLO)) + bytes(enc.ack(ftype, seq))
        if ftype == bp.CMD_START and start_reply is not None:
            return start_reply(device, seq)
        device.streaming = device.streaming or ftype == bp.CMD_START
        device.streaming = device.streaming and ftype != bp.CMD_STOP
        return bytes(enc.ack(ftype, seq))

    return answer


def test_a_device_printing_escape_sequences_is_quoted_with_them_escaped(tmp_path):
    """Not the tiltlog protocol, only text meant for a terminal: the "not a tiltlog board"
    sentence quotes it with every control character escaped, none raw."""
    line = (ESCAPES + "\r\n").encode()
    path = tmp_path / "r.mcap"
    with PtyDevice(line, lambda _device, *_frame: line) as device:
        with pytest.raises(NotATiltlogBoard) as caught:
            record_session(RecordOptions(port=device.path, output=path))
    message = str(caught.value)
    assert _raw_controls(message) == []
    assert f"only text ({ESCAPES_SHOWN} | {ESCAPES_SHOWN} | " in message
    assert message.endswith(f"tiltlog firmware install --port {device.path}.")
    assert not path.exists()


def test_a_refusal_quotes_the_boards_message_with_its_escapes_shown(tmp_path):
    def refuse(device: PtyDevice, seq: int) -> bytes:
        return bytes(device.encoder.error(bp.CMD_START, seq, 1, ESCAPES))

    path = tmp_path / "r.mcap"
    with PtyDevice(b"", _a_board(start_reply=refuse)) as device:
        with pytest.raises(BoardError) as caught:
            record_session(RecordOptions(port=device.path, output=path, duration_s=1.0))
    message = str(caught.value)
    assert _raw_controls(message) == []
    assert message == f"The board refused to start streaming: {ESCAPES_SHOWN}."


class Screen:
    """The live display's place in record_session: keeps every panel it was given, as text."""

    def __init__(self) -> None:
        self.panels: list[str] = []

    def __enter__(self) -> Screen:
        return self

    def __exit__(self, *exc) -> None:
        pass

    def update(self, state) -> None:
        self.panels.append(render_status(state))


def test_device_escapes_are_shown_escaped_live_and_kept_verbatim_in_the_log(tmp_path):
    """A board whose REPL text and LOG frame hold escape sequences: the live panel's board line
    shows them escaped, and /log keeps exactly what the board sent."""
    repl = "ok " + ESCAPES
    board_log = "\x1b]0;pwned\x07\x1b[2J board says \x9b1m hi"  # a LOG frame may hold a BEL

    def during(encoder: bp.Encoder) -> bytes:
        return (repl + "\r\n").encode() + bytes(encoder.log(bp.LOG_WARNING, board_log))

    path = tmp_path / "escapes.mcap"
    screen = Screen()
    with PtyDevice(b"", _a_board(), during=during) as device:
        result = record_session(
            RecordOptions(port=device.path, output=path, duration_s=1.0), display=screen
        )
    assert result.samples > 0 and result.stop_reason == "the duration"
    assert (result.frames_lost, result.crc_errors, result.resets) == (0, 0, 0)
    assert screen.panels and all(_raw_controls(panel) == [] for panel in screen.panels)
    boards = {ln for panel in screen.panels for ln in panel.splitlines() if ln.startswith("board")}
    assert boards == {"board     ok " + ESCAPES_SHOWN}

    with path.open("rb") as f:
        logs = [
            json.loads(m.data)
            for _, _, m in make_reader(f).iter_messages(topics=[layout.LOG.topic])
        ]
    said = {(m["name"], m["message"]) for m in logs}
    assert ("repl", repl) in said  # verbatim: ESC, the C1 CSI, backspace and tab included
    assert ("board", board_log) in said


# ---- batches written together ----


class ChunkPort:
    """A port that hands over the given chunks, one a read (in_waiting: the next one's size)."""

    name = "chunks"

    def __init__(self, chunks: list[bytes]) -> None:
        self.chunks = list(chunks)

    @property
    def in_waiting(self) -> int:
        return len(self.chunks[0]) if self.chunks else 0

    def read(self, size: int) -> bytes:
        return self.chunks.pop(0) if self.chunks else b""

    def write(self, data) -> int:
        return len(data)


def _chunked_stream(seconds: int) -> tuple[list[bytes], int]:
    """A 1 kHz board with truth in reads of 50 ms (50 SAMPLE + TRUTH pairs), a STATUS each
    second, and every seventh read cut after a SAMPLE: its TRUTH is a read of its own."""
    enc = bp.Encoder()
    chunks = [bytes(enc.hello(dict(HELLO, sample_rate_hz=1000)))]
    read = bytearray()
    for k in range(seconds * 1000):
        t = 1000 + k * 1000
        seq = enc.seq
        read += enc.sample(t, raw_for(30.0, k=k), 30.0)
        truth = enc.truth(seq, t, 30.0 + 1e-3 * k, 0.5)
        if k % 350 == 349:
            chunks += [bytes(read), bytes(truth)]
            read = bytearray()
            continue
        read += truth
        if k % 1000 == 999:
            read += enc.status(dict(t_us=t, uptime_ms=k, samples=k + 1, overruns=0,
                                    i2c_errors=0, dropped=0, loop_max_us=150))  # fmt: skip
        if k % 50 == 49:
            chunks.append(bytes(read))
            read = bytearray()
    return chunks + [bytes(read)], seconds * 1000


def _record_chunks(path, chunks: list[bytes], write_s: float, monkeypatch) -> int:
    """Records the chunks, one a read, through the recorder's link; returns how many batches
    the writer got."""
    from tiltlog import record as record_module
    from tiltlog.recording.session import Session
    from tiltlog.recording.writer import RecordingWriter

    monkeypatch.setattr(record_module, "WRITE_EVERY_S", write_s)
    writer = RecordingWriter(path, Session(experiment="long"))
    handled = []
    handle = writer.handle
    writer.handle = lambda batch, host_ns: (handled.append(batch), handle(batch, host_ns))
    port = ChunkPort(chunks)
    link = record_module._Link(port, writer)
    while port.chunks:
        link.pump(batch_s=1e-6)
    link.finish(stream_ended=True)
    writer.close(link.decoder.stats)
    return len(handled)


def _messages(path):
    with path.open("rb") as f:
        reader = make_reader(f)
        msgs = [(c.topic, m.log_time, m.sequence, m.data) for _, c, m in reader.iter_messages()]
    first = min(lt for topic, lt, _, _ in msgs if topic == layout.IMU.topic)
    # (where FrameBatches, chunks, /link and /board/scene fall follows the writer's batches;
    # the frames themselves are compared apart; /log holds host times)
    skip = {layout.LINK.topic, layout.LOG.topic, layout.BOARD_SCENE.topic, layout.FRAMES.topic}
    return [
        (t, lt - first, s, d[d.index(b',"parent') :] if t == layout.TRANSFORM.topic else d)
        for t, lt, s, d in msgs
        if t not in skip
    ]  # (a /tf's timestamp is its log time on the host clock: the rest of it is compared)


def test_reads_written_together_make_the_messages_each_read_made(tmp_path, monkeypatch):
    """A 1 kHz stream read 50 samples at a time, some reads a lone TRUTH frame: held and
    written up to WRITE_EVERY_S of it at once, the file has the very messages (bytes, log
    times, order per topic) that writing each read's batch at once gives, every SAMPLE and
    TRUTH among them, in a fifth as many writer batches or fewer."""
    chunks, n = _chunked_stream(5)
    at_once, held = tmp_path / "at_once.mcap", tmp_path / "held.mcap"
    each = _record_chunks(at_once, chunks, 0.0, monkeypatch)
    together = _record_chunks(held, chunks, 0.25, monkeypatch)
    assert each > 4 * together
    messages = _messages(held)
    assert messages == _messages(at_once)
    topics = [topic for topic, *_ in messages]
    assert topics.count(layout.IMU.topic) == topics.count(layout.TRUTH.topic) == n
    assert np.array_equal(recorded_frames(held), recorded_frames(at_once))
    assert len(recorded_frames(held)) == n
    truth = open_recording(held).load_truth()
    assert len(truth.angle_deg) == n  # in the lossless store too
