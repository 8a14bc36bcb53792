"""`tiltlog record --foxglove` as a user runs it, watched by a real Foxglove WebSocket client
(tests/js/ws_client.mjs: @foxglove/ws-protocol over ws): the file's channels and schemas, the
file's messages byte for byte, the high-rate topics thinned; and clients that stop reading or
die never cost the file a sample."""

from __future__ import annotations

import base64
import json
import re
import select
import signal
import socket
import subprocess
import sys
import threading
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from tests.helpers.cli import assert_one_sentence_error, run
from tests.helpers.realclients import JS_DIR, _node
from tests.helpers.recordings import (
    TeeDevice,
    assert_judged_complete,
    recorded_frames,
    start_record,
    wait_for,
)
from tiltlog.recording import layout
from tiltlog.recording.live_view import DEFAULT_ADDRESS, VIEW_RATE_HZ
from tiltlog.sim.device import SimulatedDevice
from tiltlog.sim.pty_bridge import PtyBridge
from tiltlog.sim.url import parse_sim_url

RATE = 1000
SECONDS = 2
# Realtime, so a client watches it happen; REPL text now and then for /log (seeded).
URL = f"sim://static?rate={RATE}&speed=realtime&faults=text:3&seed=4"


def announced_url(proc: subprocess.Popen, timeout: float = 30) -> str:
    """The ws:// URL from the recorder's first stderr line, printed once it listens."""
    ready, _, _ = select.select([proc.stderr], [], [], timeout)
    assert ready, f"the recorder announced no live view within {timeout:g} s"
    line = proc.stderr.readline()
    found = re.search(r"ws://\S+", line)
    assert found and line.startswith("Foxglove live view on "), line
    return found.group(0)


def start_client(url: str, out: Path, *args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [_node(), "ws_client.mjs", "--url", url, *args],
        cwd=JS_DIR,
        stdout=out.open("w"),
        stderr=subprocess.PIPE,
        text=True,
    )


def client_lines(out: Path) -> list[dict]:
    return [json.loads(line) for line in out.read_text().splitlines()]


def file_contents(path: Path):
    """({topic: (schema name, encoding, schema text)}, {topic: {log_time: [bodies]}})."""
    schemas, messages = {}, defaultdict(lambda: defaultdict(list))
    with path.open("rb") as f:
        reader = make_reader(f)
        for channel_id, channel in reader.get_summary().channels.items():
            schema = reader.get_summary().schemas[channel.schema_id]
            schemas[channel.topic] = (schema.name, schema.encoding, schema.data.decode())
            assert channel_id and channel.message_encoding == "json"
        for _, channel, message in reader.iter_messages():
            messages[channel.topic][message.log_time].append(message.data)
    return schemas, messages


@dataclass(frozen=True)
class Watched:
    path: Path  # the recording
    sent: np.ndarray  # every SAMPLE frame the board sent
    stderr: str  # the recorder's, after its announcement
    seen: list[dict]  # what the reading client printed
    stalled: str  # what the client that stopped reading printed


class Gate:
    """The simulated board, silent until opened: the recorder waits for its HELLO (up to
    5 s), so the recording starts only once the clients are subscribed, however slowly Node
    starts on a busy machine."""

    def __init__(self, device) -> None:
        self._device = device
        self.opened = threading.Event()

    def read(self, size: int = 1, timeout: float | None = None) -> bytes:
        return self._device.read(size, timeout=timeout) if self.opened.is_set() else b""

    def __getattr__(self, name):
        return getattr(self._device, name)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def watched(tmp_path_factory) -> Watched:
    """One realtime recording, watched by three real clients: one reads everything, one
    subscribes and never reads, one is killed (SIGKILL) part way."""
    tmp = tmp_path_factory.mktemp("foxglove")
    path = tmp / "live.mcap"
    outs = {name: tmp / f"{name}.jsonl" for name in ("reading", "stalled", "killed")}
    address = f"127.0.0.1:{free_port()}"
    url = f"ws://{address}"
    tee = TeeDevice(SimulatedDevice(parse_sim_url(URL)))
    gate = Gate(tee)
    # The clients first: they keep trying until the recorder listens.
    clients = {
        "reading": start_client(url, outs["reading"]),
        "stalled": start_client(url, outs["stalled"], "--stall"),
        "killed": start_client(url, outs["killed"]),
    }
    try:
        with PtyBridge(gate) as bridge:
            proc = start_record(bridge.path, path, "--duration", str(SECONDS),
                                "--foxglove-address", address)  # fmt: skip
            assert announced_url(proc) == url
            wait_for(
                lambda: all('"subscribed"' in out.read_text() for out in outs.values()),
                "every client to subscribe",
            )
            gate.opened.set()
            wait_for(lambda: outs["killed"].read_text().count('"message"') > 20, "messages")
            clients["killed"].send_signal(signal.SIGKILL)  # gone without a goodbye
            _, err = proc.communicate(timeout=60)
            assert proc.returncode == 0, err
            clients["reading"].wait(timeout=30)  # it ends when the server closes
            assert clients["stalled"].poll() is None  # still connected, still not reading
            sent, _ = tee.decoded()
    finally:
        for client in clients.values():
            client.kill()
            client.wait(timeout=10)
    assert clients["reading"].returncode == 0, clients["reading"].stderr.read()
    return Watched(path, sent, err, client_lines(outs["reading"]), outs["stalled"].read_text())


def test_the_file_is_complete_whatever_its_viewers_do(watched):
    got = recorded_frames(watched.path)
    assert len(got) in (SECONDS * RATE, SECONDS * RATE + 1)
    assert np.array_equal(got, watched.sent[: len(got)])  # every sample, byte for byte
    assert_judged_complete(watched.path, len(got))
    assert '"stalled"' in watched.stalled
    # nothing on stderr after the announcement: no SDK noise about the client that vanished
    assert watched.stderr == ""


def test_a_client_sees_every_channel_of_the_file_with_its_schema(watched):
    schemas, _ = file_contents(watched.path)
    channels = {c["topic"]: c for c in watched.seen if c["kind"] == "channel"}
    assert set(channels) == set(schemas) == {t.topic for t in layout.RECORDED_TOPICS}
    for topic, (name, encoding, text) in schemas.items():
        got = channels[topic]
        assert (got["schemaName"], got["schemaEncoding"], got["schema"]) == (name, encoding, text)
        assert got["encoding"] == "json"
    assert watched.seen[-1]["kind"] == "closed"  # the server closed it at the end


def received_by_topic(watched) -> dict[str, list[int]]:
    _, stored = file_contents(watched.path)
    received = defaultdict(list)
    for m in (m for m in watched.seen if m["kind"] == "message"):
        body = base64.b64decode(m["body"])
        assert body in stored[m["topic"]][int(m["logTime"])], m["topic"]
        assert json.loads(body) == m["data"]
        received[m["topic"]].append(int(m["logTime"]))
    return received


def test_every_message_a_client_gets_is_the_files_at_its_log_time(watched):
    received = received_by_topic(watched)  # (checks each one, byte for byte)
    for topic in (layout.TILT.topic, layout.TRANSFORM.topic, layout.LOG.topic):
        assert received[topic], topic


def test_tilt_arrives_thinned_for_viewing(watched):
    """One every 1/VIEW_RATE_HZ of log_time, none missing; the file has them all."""
    _, stored = file_contents(watched.path)
    tilt = received_by_topic(watched)[layout.TILT.topic]
    step, sample = 1_000_000_000 // VIEW_RATE_HZ, 1_000_000_000 // RATE
    assert tilt[-1] - tilt[0] > 1e9, "the client saw less than a second"
    assert all(step <= b - a < step + sample for a, b in zip(tilt, tilt[1:]))
    in_file = [t for t in stored[layout.TILT.topic] if tilt[0] <= t <= tilt[-1]]
    assert len(in_file) == (RATE // VIEW_RATE_HZ) * (len(tilt) - 1) + 1


@pytest.mark.parametrize("end", ["SIGTERM", "unplug"])
def test_the_server_closes_its_clients_however_the_recording_ends(tmp_path, end):
    address = f"127.0.0.1:{free_port()}"
    out = tmp_path / "client.jsonl"
    client = start_client(f"ws://{address}", out)  # first: it tries until the server listens
    faults = "&faults=unplug:2.5" if end == "unplug" else ""
    proc = start_record(f"sim://static?speed=realtime{faults}", tmp_path / "r.mcap",
                        "--foxglove-address", address)  # fmt: skip
    try:
        announced_url(proc)
        wait_for(lambda: out.read_text().count('"message"') > 10, "messages")
        if end == "SIGTERM":
            proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
        client.wait(timeout=30)
    finally:
        client.kill()
        proc.kill()
    assert client_lines(out)[-1]["kind"] == "closed"
    if end == "SIGTERM":
        assert proc.returncode == 0 and err == "", err
    else:  # the board's sentence alone: nothing from the server
        done = subprocess.CompletedProcess(proc.args, proc.returncode, "", err)
        assert_one_sentence_error(done, "The board disconnected after")


def test_an_address_in_use_is_one_sentence_before_recording(tmp_path):
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        address = f"127.0.0.1:{taken.getsockname()[1]}"
        proc = start_record("sim://static?speed=max", tmp_path / "r.mcap",
                            "--foxglove-address", address)  # fmt: skip
        out, err = proc.communicate(timeout=60)
    done = subprocess.CompletedProcess(proc.args, proc.returncode, out, err)
    assert_one_sentence_error(done, f"cannot listen on {address}", "--foxglove-address")
    assert not (tmp_path / "r.mcap").exists()  # refused before the board was asked anything


def test_a_recording_without_foxglove_never_imports_it(tmp_path):
    code = (
        "import sys\n"
        "from tiltlog.cli.simulate import simulate_to_file\n"
        f"simulate_to_file('static', {str(tmp_path / 'r.mcap')!r}, options={{'duration': '2'}})\n"
        "print(sorted(m for m in sys.modules if m.split('.')[0] == 'foxglove'))\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[]"


def test_the_help_names_the_default_address():
    done = run("record", "--help")
    assert done.returncode == 0, done.stderr
    assert f"default {DEFAULT_ADDRESS}" in " ".join(done.stdout.split())
