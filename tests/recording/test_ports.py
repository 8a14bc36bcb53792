"""`tiltlog ports` and `--port auto`: the port list with RP2040 boards marked, and the choice of
the one board attached; the sentences a failed open becomes."""

from __future__ import annotations

import errno
from types import SimpleNamespace

import pytest
import serial

from tiltlog.errors import PortError
from tiltlog.recording import ports
from tiltlog.recording.ports import describe_ports, resolve_port


def port(device, vid=None, pid=None, description="n/a"):
    return SimpleNamespace(device=device, vid=vid, pid=pid, description=description)


PICO = port("/dev/ttyACM0", 0x2E8A, 0x0005, "Board in FS mode")
PICO2 = port("/dev/ttyACM1", 0x2E8A, 0x0005, "Board in FS mode")
FTDI = port("/dev/ttyUSB0", 0x0403, 0x6001, "FT232R USB UART")
BUILTIN = port("/dev/ttyS0")


@pytest.fixture
def attached(monkeypatch):
    def attach(*found):
        monkeypatch.setattr(ports, "_list_ports", lambda: list(found))

    return attach


def test_describe_ports_marks_rp2040_boards(attached):
    attached(FTDI, PICO, BUILTIN)
    lines = describe_ports().splitlines()
    assert lines[0] == "* /dev/ttyACM0         2e8a:0005  Board in FS mode"
    assert lines[1] == "  /dev/ttyS0           ----:----  n/a"
    assert lines[2] == "  /dev/ttyUSB0         0403:6001  FT232R USB UART"
    assert lines[3].startswith("* = RP2040 board") and "--port auto" in lines[3]


def test_a_usb_description_is_device_text_shown_escaped(attached):
    attached(port("/dev/ttyACM3", 0x2E8A, 0x0005, "Pico\x1b[2J\x1b]0;owned\x07"))
    line = describe_ports().splitlines()[0]
    assert "\x1b" not in line and "\x07" not in line
    assert line.endswith("Pico\\x1b[2J\\x1b]0;owned\\x07")


def test_describe_ports_without_any(attached):
    attached()
    assert describe_ports() == "No serial ports found. (Without a board, try --port sim://static.)"


def test_auto_picks_the_one_board(attached):
    attached(FTDI, PICO, BUILTIN)
    assert resolve_port("auto") == "/dev/ttyACM0"
    assert resolve_port("/dev/ttyUSB0") == "/dev/ttyUSB0"  # anything else as given


def test_auto_without_a_board(attached):
    attached(FTDI)
    with pytest.raises(PortError, match=r"^No RP2040 board \(USB vendor id 0x2E8A\) is attached"):
        resolve_port("auto")


def test_auto_with_several_boards_asks_to_choose(attached):
    attached(PICO2, FTDI, PICO)
    with pytest.raises(PortError) as err:
        resolve_port("auto")
    assert str(err.value) == (
        "Several RP2040 boards are attached (/dev/ttyACM1, /dev/ttyACM0); choose one with --port."
    )


@pytest.mark.parametrize(
    ("err", "fragment"),
    [
        (
            serial.SerialException(errno.ENOENT, "could not open port: No such file"),
            "does not exist; plug the board in",
        ),
        (
            serial.SerialException(errno.EACCES, "could not open port: Permission denied"),
            "Permission denied opening /dev/ttyACM0; add yourself to the dialout group",
        ),
        (
            serial.SerialException("Could not exclusively lock port /dev/ttyACM0: [Errno 11]"),
            "/dev/ttyACM0 is busy: another program",
        ),
        (serial.SerialException(errno.EBUSY, "Device or resource busy"), "is busy"),
        (
            serial.SerialException(errno.EIO, "I/O error."),
            "could not be opened: [Errno 5] I/O error.",
        ),
    ],
)
def test_open_failures_become_one_sentence(err, fragment):
    message = str(ports._port_error("/dev/ttyACM0", err))
    assert fragment in message
    assert message.endswith(".") and "\n" not in message


def test_the_ports_command_runs():
    from tests.helpers.cli import run

    done = run("ports")  # the real process: whatever this machine has, one line each
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip()
