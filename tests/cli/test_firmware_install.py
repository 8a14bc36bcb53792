"""tiltlog.cli.firmware_install: the mpremote invocation, its errors, and releasing a busy board."""

from __future__ import annotations

import importlib
import importlib.util
import inspect
import os
import subprocess
import sys
import time
import tty

import pytest

from tests.firmware import fakes
from tests.helpers.cli import assert_one_sentence_error, run
from tiltlog.cli import firmware_install as fi
from tiltlog.errors import TiltlogError
from tiltlog.firmware import binary_protocol as bp
from tiltlog.firmware import firmware_dir, main
from tiltlog.sim.pty_bridge import PtyBridge


class Recorder:
    def __init__(self, returncode=0, stderr=""):
        self.calls = []
        self.returncode = returncode
        self.stderr = stderr

    def __call__(self, cmd, **kwargs):
        self.calls.append((cmd, kwargs))
        return subprocess.CompletedProcess(cmd, self.returncode, "", self.stderr)


def test_install_runs_one_mpremote_session_copying_every_file_then_reset():
    run = Recorder()
    names = fi.install("/dev/ttyACM0", run=run, mpremote=["mpremote"], release=False)
    assert names == list(fi.FIRMWARE_FILES)
    ((cmd, kwargs),) = run.calls
    folder = firmware_dir()
    assert cmd == [
        "mpremote",
        "connect",
        "/dev/ttyACM0",
        "cp",
        *(str(folder / n) for n in fi.FIRMWARE_FILES),
        ":",
        "+",
        "reset",
    ]
    assert kwargs["capture_output"] and not kwargs["check"]
    assert kwargs["timeout"] == fi.TIMEOUT_S == 20
    assert cmd[-4].endswith("main.py")  # copied last


def test_every_firmware_module_is_in_the_install_list():
    # (in a wheel the folder is the package tiltlog.firmware: its __init__.py is the host's)
    on_disk = {p.name for p in firmware_dir().glob("*.py")} - {"__init__.py"}
    assert on_disk == set(fi.FIRMWARE_FILES)


def test_no_reset_leaves_it_off():
    cmd = fi.install_command("a0", [fi.Path("x.py")], ["mpremote"], reset=False)
    assert cmd == ["mpremote", "connect", "a0", "cp", "x.py", ":"]


def test_mpremote_failure_becomes_one_sentence_with_its_last_line():
    run = Recorder(returncode=1, stderr="Traceback...\nmpremote: failed to access /dev/ttyACM9\n")
    with pytest.raises(fi.FirmwareInstallError) as info:
        fi.install("/dev/ttyACM9", run=run, mpremote=["mpremote"], release=False)
    msg = str(info.value)
    assert msg.startswith("mpremote could not copy the firmware to /dev/ttyACM9 (exit 1)")
    assert msg.endswith("failed to access /dev/ttyACM9")
    assert isinstance(info.value, TiltlogError)


def test_missing_mpremote_says_how_to_install_it(monkeypatch):
    monkeypatch.setattr(fi.shutil, "which", lambda name: None)
    monkeypatch.setattr(fi.importlib.util, "find_spec", lambda name: None)
    with pytest.raises(fi.FirmwareInstallError, match="pip install mpremote"):
        fi.find_mpremote()
    with pytest.raises(fi.FirmwareInstallError, match="pip install mpremote"):
        fi.install("/dev/ttyACM0", run=Recorder(), release=False)


def test_mpremote_is_found_on_path_or_as_a_module(monkeypatch, tmp_path):
    exe = tmp_path / "mpremote"
    exe.write_text("#!/bin/sh\n")
    exe.chmod(0o755)
    monkeypatch.setenv("PATH", str(tmp_path))
    assert fi.find_mpremote() == [str(exe)]
    monkeypatch.setattr(fi.shutil, "which", lambda name: None)
    monkeypatch.setattr(fi.importlib.util, "find_spec", lambda name: object())
    assert fi.find_mpremote() == [sys.executable, "-m", "mpremote"]


def test_missing_firmware_files_are_named(tmp_path):
    (tmp_path / "main.py").write_text("")
    with pytest.raises(fi.FirmwareInstallError, match="binary_protocol.py, config.py"):
        fi.firmware_files(tmp_path)


def test_the_exit_frame_makes_a_streaming_loop_give_the_repl_back():
    frame = fi.exit_frame()
    assert b"\x03\x03" not in frame
    fw = main.Firmware(
        fakes.FakeMPU6050Bus(),
        fakes.FakeClock(),
        port := fakes.FakePort(),
        config={"calib_samples": 2, "autostart": True},
    )
    fw.start()
    fw.step()
    port.feed(frame)
    fw.step()
    assert not fw.running


def test_release_board_writes_the_exit_frame_to_a_real_serial_device():
    master, slave = os.openpty()
    tty.setraw(slave)
    try:
        assert fi.release_board(os.ttyname(slave), settle_s=0.05)
        got = os.read(master, 100)
    finally:
        os.close(master)
        os.close(slave)
    frames = bp.FrameReader().feed(got)
    assert [f[0] for f in frames] == [bp.CMD_EXIT]


def test_release_board_is_best_effort_on_a_port_pyserial_cannot_open():
    assert fi.release_board("/dev/definitely-not-a-board", settle_s=0) is False


# ---- a board that does not answer: the real mpremote, on a real pty ----


class SilentPty:
    """A raw pty nobody answers on: a port that opens and then says nothing."""

    def __enter__(self) -> str:
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        return os.ttyname(self.slave)

    def __exit__(self, *exc) -> None:
        os.close(self.master)
        os.close(self.slave)


def _simulated_board():
    """tiltlog's own simulated board: it leaves its loop for the REPL banner on CMD_EXIT, but
    never answers mpremote's raw-REPL handshake."""
    return PtyBridge.from_url("sim://static?speed=realtime")


@pytest.mark.parametrize(
    "board", [SilentPty, _simulated_board], ids=["silent pty", "simulated board pty"]
)
def test_a_board_that_does_not_answer_is_given_up_on_in_one_sentence(board):
    # mpremote itself would wait for ever here (it reads a pty with no timeout)
    assert importlib.util.find_spec("mpremote"), "the test extra installs mpremote"
    with board() as opened:
        path = opened if isinstance(opened, str) else opened.path
        started = time.monotonic()
        done = run("firmware", "install", "--port", path, "--timeout", "2", timeout=60)
        took = time.monotonic() - started
    assert_one_sentence_error(
        done, f"The board on {path} did not answer mpremote within 2 s", "--timeout"
    )
    assert took < 15


def test_the_default_time_limit_is_in_the_help_and_is_the_librarys():
    done = run("firmware", "install", "--help")
    assert done.returncode == 0, done.stderr
    assert "--timeout" in done.stdout and "20 by default" in " ".join(done.stdout.split())
    command = importlib.import_module("tiltlog.cli.app").firmware_install
    default = inspect.signature(command).parameters["timeout"].default
    assert default == fi.TIMEOUT_S


def test_a_time_limit_that_is_not_positive_is_refused():
    with pytest.raises(fi.ConfigError, match="--timeout must be a positive"):
        fi.install("/dev/ttyACM0", run=Recorder(), mpremote=["mpremote"], timeout_s=0)
