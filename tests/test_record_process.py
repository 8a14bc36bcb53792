"""`tiltlog record --port <pty>` as a user runs it: a real process on a real device node, stopped by
SIGINT, SIGTERM, a pulled cable or kill -9; and the ports it must refuse, in one sentence."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import threading

import numpy as np
import pytest
import serial

from tests.helpers.cli import TILTLOG, assert_one_sentence_error
from tests.helpers.cli import run as cli_run
from tests.helpers.recordings import (
    assert_judged_complete,
    full_disk_soon,
    record_and_kill_9,
    recorded_frames,
    served,
    start_record,
    wait_for,
)
from tiltlog.firmware import binary_protocol as bp
from tiltlog.recording.reader import open_recording

start = start_record  # (the name every test here uses)


def run(port: str, output, *args: str, **popen) -> subprocess.CompletedProcess:
    proc = start(port, output, *args, **popen)
    out, err = proc.communicate(timeout=60)
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, err)


@pytest.mark.parametrize(
    ("sig", "reason"), [(signal.SIGINT, "Ctrl-C"), (signal.SIGTERM, "SIGTERM")]
)
def test_a_signal_ends_with_a_complete_file_holding_every_sample_received(tmp_path, sig, reason):
    path = tmp_path / "signal.mcap"
    with served("sim://static?rate=1000&speed=max&seed=2") as (bridge, tee):
        proc = start(bridge.path, path)
        wait_for(lambda: tee.delivered > 200_000, "the recording to stream")
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    assert "Traceback" not in err
    got = recorded_frames(path)
    assert out.startswith(f"Recorded {len(got)} samples (")
    assert out.rstrip().endswith(
        f"0 frames lost, 0 CRC errors, 0 board resets; stopped by {reason}."
    )
    sent, _ = tee.decoded()
    assert len(got) > 3000 and np.array_equal(got, sent[: len(got)])  # no gap, byte for byte
    assert_judged_complete(path, len(got))


def test_a_pulled_cable_exits_non_zero_with_one_sentence_and_a_complete_file(tmp_path):
    path = tmp_path / "pulled.mcap"
    with served("sim://static?rate=1000&speed=max&faults=unplug:3") as (bridge, tee):
        done = run(bridge.path, path)
    assert_one_sentence_error(done, "The board disconnected after ", "is complete")
    got = recorded_frames(path)
    assert f"holds all {len(got)} samples received" in done.stderr
    sent, _ = tee.decoded()
    assert len(got) > 2000 and np.array_equal(got, sent[: len(got)])
    assert_judged_complete(path, len(got))


def test_kill_9_loses_at_most_about_the_last_second(tmp_path):
    rate = 1000
    path = tmp_path / "killed.mcap"
    sent = record_and_kill_9(path, 3.5, rate)
    rec = open_recording(path)
    assert rec.recovered  # no summary: read record by record up to the last complete chunk
    got = recorded_frames(path)
    # Flushed once a wall second: at most ~1 s (+ the loop's 50 ms read, + what was in flight).
    assert len(got) >= len(sent) - 1.25 * rate
    assert np.array_equal(got, sent[: len(got)])


# ---- ports it must refuse ----


def test_a_missing_port_is_one_sentence_and_leaves_no_file(tmp_path):
    done = run(str(tmp_path / "ttyACM7"), tmp_path / "r.mcap")
    assert_one_sentence_error(done, "does not exist", "tiltlog ports")
    assert not (tmp_path / "r.mcap").exists()


def test_permission_denied_without_access_to_the_device_node(tmp_path):
    """The pty made mode 000, and the recorder run without the capabilities that let root
    ignore file modes (setpriv drops them from its bounding set): EACCES, as on a
    /dev/ttyACM0 for a user outside the dialout group. (Dropping to 'nobody' is not possible
    here: it may not run this checkout's Python.)"""
    setpriv = shutil.which("setpriv")
    assert setpriv, "setpriv (util-linux) is needed to drop root's file-mode override"
    with served("sim://static?speed=max") as (bridge, _tee):
        os.chmod(bridge.path, 0o000)
        proc = subprocess.run(
            [
                setpriv,
                "--bounding-set=-dac_override,-dac_read_search",
                "--",
                *TILTLOG,
                "record",
                "--port",
                bridge.path,
                "-o",
                str(tmp_path / "r.mcap"),
                "--no-live",
            ],
            capture_output=True,
            text=True,
            timeout=60,
            check=False,
        )
    assert_one_sentence_error(proc, "Permission denied", "dialout")
    assert not (tmp_path / "r.mcap").exists()


def test_a_port_another_program_holds_is_busy(tmp_path):
    with served("sim://static?speed=max") as (bridge, _tee):
        with serial.Serial(bridge.path, exclusive=True):
            done = run(bridge.path, tmp_path / "r.mcap")
    assert_one_sentence_error(done, "is busy", "close that program")
    assert not (tmp_path / "r.mcap").exists()


class FakeBoard:
    """A pty served by a thread: `greeting` at once, then `reply(data)` for what arrives."""

    def __init__(self, greeting: bytes, reply) -> None:
        import tty

        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        self.path = os.ttyname(self.slave)
        self._reply = reply
        self._stop = threading.Event()
        os.write(self.master, greeting)
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._thread.start()

    def _serve(self) -> None:
        import select

        while not self._stop.is_set():
            if select.select([self.master], [], [], 0.02)[0]:
                try:
                    data = os.read(self.master, 4096)
                except OSError:
                    return
                answer = self._reply(data)
                if answer:
                    os.write(self.master, answer)

    def __enter__(self) -> FakeBoard:
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join(2)
        os.close(self.master)
        os.close(self.slave)


REPL = (
    b"MicroPython v1.24.1 on 2024-11-29; Raspberry Pi Pico with RP2040\r\n"
    b'Type "help()" for more information.\r\n>>> '
)


def test_a_board_at_the_repl_is_not_a_tiltlog_board(tmp_path):
    # Its REPL echoes what it is sent, as MicroPython does, and prints the prompt again.
    with FakeBoard(b"", lambda data: data + b"\r\n" + REPL) as board:
        done = run(board.path, tmp_path / "r.mcap")
    assert_one_sentence_error(done, "MicroPython v1.24.1", "tiltlog firmware install --port")
    assert not (tmp_path / "r.mcap").exists()


def test_a_board_with_a_newer_protocol_asks_for_an_upgrade(tmp_path):
    from tests.helpers.streams import HELLO

    hello = bytes(bp.Encoder().hello(dict(HELLO, protocol_version=bp.PROTOCOL_VERSION + 1)))
    with FakeBoard(b"", lambda data: hello) as board:
        done = run(board.path, tmp_path / "r.mcap")
    assert_one_sentence_error(done, f"protocol version {bp.PROTOCOL_VERSION + 1}", "upgrade")
    assert not (tmp_path / "r.mcap").exists()


def test_a_full_disk_stops_with_one_sentence_and_keeps_what_fit(tmp_path):
    """A real ENOSPC: a 512 KiB tmpfs (mounting needs root; this sandbox allows it), filled
    by a realtime 1 kHz board in a few seconds."""
    with full_disk_soon(tmp_path / "disk") as disk:
        path = disk / "r.mcap"
        with served("sim://static?rate=1000&speed=realtime") as (bridge, _tee):
            done = run(bridge.path, path)
        assert_one_sentence_error(done, "The disk is full", "Free some space")
        rec = open_recording(path)
        assert rec.recovered
        assert len(rec.load_samples()) > 1000  # every chunk that fit is readable


def test_a_recording_stopped_before_its_duration_says_so_wherever_it_is_read(tmp_path):
    """Ctrl-C at a few seconds of a 60 s recording: the file is whole, and info, replay and
    export say it is shorter than asked for (the demo refuses such a trial outright)."""
    path = tmp_path / "short.mcap"
    with served("sim://static?rate=1000&speed=max&seed=2") as (bridge, _tee):
        proc = start(bridge.path, path, "--duration", "60")
        wait_for(lambda: path.exists() and path.stat().st_size > 300_000, "the file to grow")
        proc.send_signal(signal.SIGINT)
        _out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    rec = open_recording(path)
    assert rec.link_summary["stopped_by"] == "Ctrl-C"
    duration = float(rec.link_summary["duration_s"])
    assert duration < 60
    expected = f"was stopped by Ctrl-C after {duration:.1f} s of the 60 s asked for"
    assert [p for p in rec.problems() if expected in p]
    for command in (["info"], ["replay"], ["export", "--csv", str(tmp_path / "s.csv")]):
        done = cli_run(command[0], str(path), *command[1:])
        assert done.returncode == 0, done.stderr
        assert expected in done.stdout + done.stderr
