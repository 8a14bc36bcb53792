"""The board in a process of its own (tiltlog.sim.ahead): read the way the recorder reads, it
gives the very batches the in-process device gives, faults and all."""

from __future__ import annotations

import pytest
import serial

from tiltlog.errors import PortError
from tiltlog.firmware import binary_protocol as bp
from tiltlog.recording.ports import open_port
from tiltlog.sim.ahead import AheadDevice
from tiltlog.sim.device import SimulatedDevice
from tiltlog.sim.url import parse_sim_url
from tiltlog.wire.decoder import StreamDecoder
from tiltlog.wire.records import Reset

START = bytes(bp.Encoder().command(bp.CMD_START))


def batches(device, samples: int) -> list:
    """What tiltlog.record's pump reads (in_waiting, then that much) until `samples` samples
    have come, starting the board and starting it again after every reset; a port failure
    ends the list as ("failed", its type, its text)."""
    decoder = StreamDecoder()
    out = []
    device.write(START)
    seen = 0
    while seen < samples:
        try:
            waiting = device.in_waiting
            data = device.read(min(max(waiting, 1), 65536), 0)
        except (OSError, serial.SerialException) as err:
            out.append(("failed", type(err).__name__, str(err)))
            break
        out.append(data)
        batch = decoder.feed(data)
        seen += len(batch.samples)
        if any(isinstance(record, Reset) for _, record in batch.events):
            device.write(START)
    return out


@pytest.mark.parametrize(
    "url",
    [
        "sim://steps?rate=1000&seed=3",
        "sim://static?rate=200&seed=5&faults=reset:1.5,stall:2.5/0.5,bitflip:20,drop:5,garbage:5",
        "sim://wheel?rate=500&seed=2&faults=eio:2,eio_burst:0.01,text:3",
        "sim://static?rate=500&faults=unplug:1.5",
    ],
)
def test_the_same_bytes_as_the_device_in_this_process(url):
    """The same bytes, and the same failure where the port fails. The batches themselves may
    be cut differently: the host takes every batch the child has already sent at once (at
    100 Hz a slice of the child's is 1.3 KB, less than a recorder's batch: taken one at a time
    they held the recorder to its 50 ms batch wait, five times real time)."""
    here = SimulatedDevice(parse_sim_url(url))
    ahead = AheadDevice(url, timeout=0)
    try:
        boot_here, boot_ahead = here.read(4096, 0), ahead.read(4096, 0)
        assert boot_here == boot_ahead
        want = batches(here, 3000)
        got = batches(ahead, 3000)
    finally:
        ahead.close()
    failed = [b for b in want if isinstance(b, tuple)]
    assert [b for b in got if isinstance(b, tuple)] == failed
    stream = b"".join(b for b in want if isinstance(b, bytes))
    other = b"".join(b for b in got if isinstance(b, bytes))
    # each stops at the batch that brings its 3000th sample: the shorter is the other's start
    common = min(len(stream), len(other))
    assert other[:common] == stream[:common]
    assert len(want) > 3 and common > 10_000


def test_sim_ports_run_ahead_only_when_asked():
    port = open_port("sim://static?rate=100", ahead=True)
    try:
        assert isinstance(port.device, AheadDevice)
        assert port.scenario_duration_s == port.scenario.duration_s
        port.write(START)
        assert len(port.read(max(port.in_waiting, 1))) > 0
    finally:
        port.close()
    port = open_port("sim://static?rate=100")
    try:
        assert isinstance(port.device, SimulatedDevice)
    finally:
        port.close()


def test_closing_ends_the_board_process_even_while_it_streams():
    device = AheadDevice("sim://static?rate=1000", timeout=0)
    device.write(START)
    device.read(device.in_waiting)  # it is streaming, and blocked on a full pipe soon
    device.close()
    assert not device._process.is_alive()


@pytest.mark.parametrize("url", ["sim://file?path={tmp}/none.csv", "sim://static?rate=5000"])
def test_a_board_that_cannot_be_made_is_said_as_the_device_here_says_it(tmp_path, url):
    url = url.format(tmp=tmp_path)
    with pytest.raises(PortError) as here:
        open_port(url)
    with pytest.raises(PortError) as ahead:
        open_port(url, ahead=True)
    assert str(ahead.value) == str(here.value)


def test_a_board_process_that_dies_is_a_failed_port():
    device = AheadDevice("sim://static?rate=1000", timeout=0)
    device._process.kill()
    device._process.join()
    with pytest.raises(serial.SerialException, match="process ended"):
        while True:
            device.read(max(device.in_waiting, 1))
    device.close()
