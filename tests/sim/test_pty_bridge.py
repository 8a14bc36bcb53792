"""The simulated device on a real pty, opened by pyserial by its path like /dev/ttyACM0."""

from __future__ import annotations

import os
import stat
import time

import pytest
import serial

from tiltlog.firmware import binary_protocol as bp
from tiltlog.sim.pty_bridge import PtyBridge

from .streaming import open_sim

URL = "sim://wheel?rpm=40&rate=500&seed=8&faults=text:2,garbage:2&speed=max"
COMMANDS = bytes(bp.Encoder().command(bp.CMD_GET_INFO)) + bytes(bp.Encoder().command(bp.CMD_START))
N = 60_000


def read_exactly(port, n: int, *, limit_s: float = 60.0) -> bytes:
    data = bytearray()
    end = time.monotonic() + limit_s
    while len(data) < n and time.monotonic() < end:
        data += port.read(n - len(data))
    return bytes(data)


def test_pyserial_opens_the_pty_by_path_and_reads_the_sim_url_bytes():
    hello_size = bp.OVERHEAD + bp.HELLO_SIZE
    via_url = open_sim(URL, timeout=None)
    hello = via_url.read(hello_size)
    via_url.write(COMMANDS)
    expected = via_url.read(N)

    with PtyBridge.from_url(URL) as bridge:
        assert stat.S_ISCHR(os.stat(bridge.path).st_mode)
        with serial.Serial(bridge.path, timeout=0.5) as port:
            # The power-on HELLO is written as the bridge starts; pyserial flushes the input
            # when it opens the port, so it arrives whole or not at all (a real board's boot
            # HELLO is lost the same way when the host opens the port late).
            boot = read_exactly(port, hello_size, limit_s=2.0)
            assert boot in (hello, b"")
            port.write(COMMANDS)  # one write, while the board idles: it reads them together
            got = read_exactly(port, N)
    assert len(got) == len(expected)
    assert got == expected


def test_a_pulled_cable_hangs_up_the_pty():
    with PtyBridge.from_url("sim://static?rate=200&faults=unplug:1") as bridge:
        with serial.Serial(bridge.path, timeout=0.2) as port:
            read_exactly(port, bp.OVERHEAD + bp.HELLO_SIZE)
            port.write(bytes(bp.Encoder().command(bp.CMD_START)))
            with pytest.raises(serial.SerialException):
                for _ in range(200):
                    port.read(4096)
        assert bridge.device.fault_counts.unplugged
