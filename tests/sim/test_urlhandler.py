"""sim:// through pyserial and tiltlog.recording.ports: it must behave like a real port, and
a bad URL must end as one clear sentence."""

from __future__ import annotations

import time

import pytest
import serial

from tiltlog.errors import PortError, SimUrlError
from tiltlog.firmware import binary_protocol as bp
from tiltlog.recording.ports import open_port
from tiltlog.sim.url import parse_sim_url

from .streaming import Capture, open_sim


@pytest.mark.parametrize(
    ("url", "message"),
    [
        (
            "sim://nosuch",
            "sim://nosuch could not be opened: there is no simulator scenario "
            "'nosuch'; the scenarios are static, long, angles, steps, wheel, file.",
        ),
        (
            "sim://wheel?rpmm=3",
            "sim://wheel?rpmm=3 could not be opened: the wheel scenario has "
            "no option 'rpmm'; its options are decay, duration, mode, noise, period, profile, "
            "push_every, radius, rest, rpm, seed, spinup, trial.",
        ),
        (
            "sim://static?rate=5000",
            "sim://static?rate=5000 could not be opened: option 'rate' "
            "must be a whole number of Hz from 1 to 1000, not '5000'.",
        ),
        (
            "sim://static?speed=fast",
            "sim://static?speed=fast could not be opened: option "
            "'speed' must be 'max', 'realtime' or a factor greater than 0, not 'fast'.",
        ),
        (
            "sim://static?faults=zap:1",
            "sim://static?faults=zap:1 could not be opened: there is "
            "no simulator fault 'zap'; the faults are bitflip, drop, garbage, text, traceback, "
            "eio, eio_burst, reset, stall, eio_at, unplug.",
        ),
        (
            "sim://static?rate=10&rate=20",
            "sim://static?rate=10&rate=20 could not be opened: "
            "option 'rate' is given twice in 'sim://static?rate=10&rate=20'; give it once.",
        ),
    ],
)
def test_bad_urls_end_as_one_sentence(url, message):
    with pytest.raises(PortError) as err:
        open_port(url)
    assert str(err.value) == message


def test_pyserial_itself_raises_its_own_exception_type():
    with pytest.raises(serial.SerialException, match="^there is no simulator scenario"):
        open_sim("sim://nosuch")


def test_url_options_are_parsed():
    opts = parse_sim_url(
        "sim://wheel?rpm=45&rate=500&speed=2.5&seed=9&ticks_start=12&faults=text:1"
    )
    assert (opts.scenario, opts.rate_hz, opts.speed, opts.seed, opts.ticks_start) == (
        "wheel",
        500,
        2.5,
        9,
        12,
    )
    assert dict(opts.scenario_options) == {"rpm": "45", "seed": "9"}
    assert opts.faults.text_per_s == 1.0
    assert parse_sim_url("sim://static").speed is None  # max by default
    assert parse_sim_url("sim://static?speed=realtime").speed == 1.0
    with pytest.raises(SimUrlError, match="^A simulator URL starts with sim://"):
        parse_sim_url("loop://")


def test_open_port_gives_a_working_port():
    port = open_port("sim://static?rate=100&seed=2")
    assert port.is_open and port.name == "sim://static?rate=100&seed=2"
    assert port.scenario_duration_s == 30.0
    assert port.scenario.name == "static"
    waiting = port.in_waiting
    assert waiting == bp.OVERHEAD + bp.HELLO_SIZE
    assert port.read(waiting)[:2] == bp.SYNC
    assert port.fault_counts.as_dict()["bit_errors"] == 0
    port.close()
    assert not port.is_open
    with pytest.raises(serial.PortNotOpenError):
        port.read(1)
    with pytest.raises(serial.PortNotOpenError):
        port.write(b"x")
    with pytest.raises(serial.PortNotOpenError):
        _ = port.in_waiting


def test_read_honours_the_timeout():
    port = open_sim("sim://static", timeout=0)
    assert len(port.read(10)) == 10  # part of the HELLO
    assert len(port.read(1000)) == bp.OVERHEAD + bp.HELLO_SIZE - 10
    begin = time.monotonic()
    assert port.read(1) == b""  # idle board, timeout 0: at once, not blocking for a byte
    assert time.monotonic() - begin < 1.0  # (1 s: a margin for a busy machine)
    port.timeout = 0.1
    begin = time.monotonic()
    assert port.read(1) == b""
    assert 0.09 <= time.monotonic() - begin < 2.0  # waits the timeout, then gives up
    port.timeout = None  # blocking: returns exactly size once the board streams
    port.write(bytes(bp.Encoder().command(bp.CMD_START)))
    assert len(port.read(5000)) == 5000


def test_reset_input_buffer_drops_what_waits():
    port = open_sim("sim://static")
    assert port.in_waiting > 0
    port.reset_input_buffer()
    assert port.read(100) == b""


def test_commands_through_the_port():
    port = open_sim("sim://static?rate=50")
    cap = Capture(port)
    cap.feed(port.read(4096))
    assert cap.hello().info["sample_rate_hz"] == 50
    seq = cap.command(bp.CMD_SET_FILTER, bp.SET_FILTER_FMT, 0.002, 0.004, 0.05)
    cap.feed(port.read(4096))
    assert cap.hello().info["r_measure"] == pytest.approx(0.05)
    bad = cap.command(bp.CMD_SET_RATE, bp.SET_RATE_FMT, 0)
    cap.feed(port.read(4096))
    errors = [r for r in cap.events if type(r).__name__ == "Error"]
    assert [e.cmd_seq for e in errors] == [bad] and errors[0].code == bp.ERR_BAD_VALUE
    assert seq != bad
