"""`tiltlog record --live` in a real terminal (tmux): the panel, marker keys, Ctrl-C."""

from __future__ import annotations

import shlex
import shutil
import subprocess
import sys
import time
import uuid
from pathlib import Path

from tiltlog.recording.reader import open_recording

TMUX = shutil.which("tmux")


def _tmux(socket: str, *args: str) -> str:
    assert TMUX, "tmux is missing: run scripts/test.sh, which installs it"
    done = subprocess.run(
        [TMUX, "-L", socket, *args], capture_output=True, text=True, timeout=20, check=False
    )
    return done.stdout


def _wait_for(socket: str, text: str, timeout: float = 20.0) -> str:
    end = time.monotonic() + timeout
    screen = ""
    while time.monotonic() < end:
        screen = _tmux(socket, "capture-pane", "-t", "rec", "-p")
        if text in screen:
            return screen
        time.sleep(0.2)
    raise AssertionError(f"{text!r} never appeared on the terminal:\n{screen}")


def test_live_panel_markers_and_ctrl_c_in_a_real_terminal(tmp_path: Path):
    socket = f"tiltlog-test-{uuid.uuid4().hex[:8]}"
    out = tmp_path / "live.mcap"
    command = (
        f"{shlex.quote(sys.executable)} -m tiltlog record "
        f"--port 'sim://static?speed=realtime&duration=600' -o {shlex.quote(str(out))} "
        "--experiment angles --live; echo EXIT=$?; sleep 60"
    )
    _tmux(socket, "new-session", "-d", "-s", "rec", "-x", "110", "-y", "30", command)
    try:
        screen = _wait_for(socket, "samples ")
        assert "tiltlog record" in screen and "[m] mark" in screen
        _wait_for(socket, "rate   100.0 Hz")  # a full second of streaming has been measured
        _tmux(socket, "send-keys", "-t", "rec", "m")
        _tmux(socket, "send-keys", "-t", "rec", "4", "5", "Enter")
        _wait_for(socket, "markers   2")
        _tmux(socket, "send-keys", "-t", "rec", "C-c")
        screen = _wait_for(socket, "EXIT=")
    finally:
        _tmux(socket, "kill-server")
    assert "EXIT=0" in screen
    assert "stopped by Ctrl-C" in screen.replace("\n", "")
    recording = open_recording(out)
    assert not recording.recovered  # Ctrl-C finished the file
    markers = recording.load_markers()
    assert [m.label for m in markers] == ["mark", "reference 45°"]
    assert markers[1].reference_angle_deg == 45.0
