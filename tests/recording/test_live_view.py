"""The writer's tap and the live view in-process: every message the file gets reaches the
listener as written; the view thins the high-rate topics by log_time; a client that stops
reading costs the recorder neither time nor unbounded memory (the SDK's bounded queue)."""

from __future__ import annotations

import json
import subprocess
import threading
import time
from collections import defaultdict
from pathlib import Path

import pytest
from mcap.reader import make_reader

from tests.helpers.realclients import JS_DIR, _node
from tests.helpers.recordings import HOST_T0, wait_for
from tests.helpers.streams import board_stream
from tiltlog.errors import ConfigError
from tiltlog.recording import layout
from tiltlog.recording.live_view import DECIMATED, LiveView, parse_address
from tiltlog.recording.session import Session
from tiltlog.recording.writer import RecordingWriter
from tiltlog.wire.decoder import StreamDecoder


def file_messages(path: Path) -> dict[str, list[tuple[int, bytes]]]:
    by_topic = defaultdict(list)
    with path.open("rb") as f:
        for _, channel, message in make_reader(f).iter_messages():
            by_topic[channel.topic].append((message.log_time, message.data))
    return by_topic


def test_every_message_of_the_file_reaches_the_listener_as_written(tmp_path):
    data, _ = board_stream(2345, truth=True)  # samples, TRUTH, STATUS, LOG and REPL text
    heard = defaultdict(list)
    path = tmp_path / "r.mcap"
    decoder = StreamDecoder()
    with RecordingWriter(path, Session(experiment="static")) as writer:
        writer.listener = lambda topic, times, bodies: heard[topic].extend(zip(times, bodies))
        host = HOST_T0
        for i in range(0, len(data), 997):
            writer.handle(decoder.feed(data[i : i + 997]), host)
            host += 10_000_000
            if i % (997 * 20) == 0:
                writer.flush()
        writer.marker("here", 30.0, host)
        writer.silent_link(decoder.stats, host)
        writer.handle(decoder.finish(), host)
        writer.close(decoder.stats)
    stored = file_messages(path)
    assert set(heard) == set(stored)
    assert {layout.IMU.topic, layout.LOG.topic, layout.MARKERS.topic} <= set(stored)
    for topic, messages in stored.items():
        assert sorted(heard[topic]) == sorted(messages), topic  # bytes and log_time alike


def test_a_failing_listener_is_dropped_and_the_file_keeps_everything(tmp_path):
    data, _ = board_stream(300)

    def broken(topic, times, bodies):
        raise RuntimeError("the view went away")

    path = tmp_path / "r.mcap"
    decoder = StreamDecoder()
    with RecordingWriter(path, Session(experiment="static")) as writer:
        writer.listener = broken
        writer.handle(decoder.feed(data), HOST_T0)
        writer.close(decoder.stats)
    stored = file_messages(path)
    assert len(stored[layout.IMU.topic]) == 300
    notes = [json.loads(body)["message"] for _, body in stored[layout.LOG.topic]]
    assert "live view stopped: the view went away" in notes


class Channel:
    def __init__(self) -> None:
        self.logged: list[tuple[int, bytes]] = []

    def log(self, body: bytes, *, log_time: int) -> None:
        self.logged.append((log_time, body))


def test_high_rate_topics_are_thinned_to_one_every_20_ms_of_log_time_across_calls():
    channels = {t.topic: Channel() for t in layout.RECORDED_TOPICS}
    view = LiveView(None, None, channels, "127.0.0.1")
    times = [HOST_T0 + k * 1_000_000 for k in range(3000)]  # 3 s at 1 kHz
    bodies = [b"{}"] * len(times)
    for lo, hi in [(0, 7), (7, 500), (500, 501), (501, 3000)]:  # reads of any size
        for topic in (layout.TILT.topic, layout.LINK.topic):
            view.send(topic, times[lo:hi], bodies[lo:hi])
    shown = [lt for lt, _ in channels[layout.TILT.topic].logged]
    assert shown == times[::20]  # 50 Hz, the same samples whatever the reads
    assert len(channels[layout.LINK.topic].logged) == 3000  # a low-rate topic: every one
    assert DECIMATED == {layout.IMU.topic, layout.TILT.topic, layout.TRUTH.topic}


@pytest.mark.parametrize("text", ["8765", "localhost", "127.0.0.1:http", ":8765", "h:70000"])
def test_an_address_that_is_not_host_port_is_one_sentence(text):
    with pytest.raises(ConfigError, match="must be HOST:PORT, e.g. 127.0.0.1:8765"):
        parse_address(text)


def test_addresses():
    assert parse_address("0.0.0.0:9000") == ("0.0.0.0", 9000)
    assert parse_address("[::1]:0") == ("::1", 0)


def rss_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    raise AssertionError("no VmRSS")


def test_a_client_that_stops_reading_never_blocks_logging_nor_grows_memory(tmp_path):
    """A real client subscribes, reads 5 messages and stops reading; 4000 messages of 64 KB
    (256 MB) are then logged: it must take a moment (no waiting for the client) and hold at
    most the bounded queue, dropping the rest."""
    view = LiveView.start("127.0.0.1:0")
    out = tmp_path / "client.jsonl"
    client = subprocess.Popen(
        [_node(), "ws_client.mjs", "--url", view.url, "--stall-after", "5"],
        cwd=JS_DIR,
        stdout=out.open("w"),
        stderr=subprocess.PIPE,
    )
    try:
        topic = layout.FRAMES.topic
        wait_for(lambda: out.exists() and b'"subscribed"' in out.read_bytes(), "the client")
        k = 0
        while b'"stalled"' not in out.read_bytes():  # the subscription is live
            view.send(topic, [HOST_T0 + k], [b'{"k":%d}' % k])
            k += 1
            time.sleep(0.01)  # (a few messages, until the client says it read 5)
            assert client.poll() is None and k < 2000, client.stderr.read()
        big = b'{"x":"' + b"a" * 65_500 + b'"}'
        before = rss_mb()
        done = threading.Event()

        def flood():
            for i in range(4000):
                view.send(topic, [HOST_T0 + 10_000 + i], [big])
            done.set()

        started = time.monotonic()
        threading.Thread(target=flood, daemon=True).start()
        assert done.wait(30), "logging blocked on a client that does not read"
        took = time.monotonic() - started
        grown = rss_mb() - before
        assert took < 10, took
        assert grown < 128, f"{grown:.0f} MB held for a client that does not read"
    finally:
        client.kill()
        client.wait(timeout=10)
        stopper = threading.Thread(target=view.stop, daemon=True)
        stopper.start()
        stopper.join(10)
    assert not stopper.is_alive(), "the server did not stop"
