"""The recorder's terminal side: the status panel's text, marker keys, and markers reaching the
/markers topic of a recording made through a real pty."""

from __future__ import annotations

import json
from pathlib import Path

from mcap.reader import make_reader

from tests.helpers.recordings import assert_judged_complete, served
from tiltlog.record import LiveState, RecordOptions, record_session
from tiltlog.recording import layout
from tiltlog.recording.live import KeyReader, LiveDisplay, render_status


def test_render_status_shows_what_the_loop_knows():
    state = LiveState(
        path=Path("static_1.mcap"),
        port="/dev/ttyACM0",
        elapsed_s=12.34,
        device_s=12.0,
        samples=12001,
        rate_hz=1000.2,
        frames_ok=12050,
        frames_lost=3,
        loss_percent=100 * 3 / 12053,  # as the decoder's LinkStats.loss_percent gives it
        crc_errors=2,
        resets=1,
        bytes_discarded=95,
        angle_acc=30.1234,
        angle_board=-0.5,
        file_size=3 * 1024 * 1024,
        markers=2,
        last_text="free memory: 1000 bytes",
        typed="4",
    )
    lines = render_status(state).splitlines()
    assert lines[0] == "file      static_1.mcap  (3.0 MB)"
    assert lines[1] == "port      /dev/ttyACM0"
    assert lines[2] == "elapsed      12.3 s   device time    12.0 s"
    assert lines[3] == "samples       12001   rate  1000.2 Hz"
    assert lines[4] == (
        "frames    ok 12050   lost 3 (0.02 %)   CRC errors 2   resets 1   discarded 95 B"
    )
    assert lines[5] == "angle     acc  +30.123°   board Kalman   -0.500°"
    assert lines[6].startswith("markers   2   [m] mark") and lines[6].endswith("typing: 4°")
    assert lines[7] == "board     free memory: 1000 bytes"
    assert lines[8] == "Ctrl-C stops and finishes the file."


def test_render_status_before_any_sample():
    text = render_status(LiveState(path=Path("r.mcap"), port="sim://static"))
    assert "angle     acc —   board Kalman —" in text
    assert "(0 B)" in text and "lost 0 (0.00 %)" in text and "typing" not in text


# What a device could print to drive the terminal: erase the screen, retitle the window (OSC,
# ST-terminated), a C1 CSI, DEL, a backspace and a tab.
DEVICE_ESCAPES = "\x1b[2J\x1b]0;pwned\x1b\\ \x9b31mred\x7f\x08\tend"
SHOWN_ESCAPES = "\\x1b[2J\\x1b]0;pwned\\x1b\\ \\x9b31mred\\x7f\\x08\\tend"


def _raw_controls(text: str) -> list[str]:
    """The control characters (C0 but the panel's own line breaks, DEL, C1) in text."""
    return [ch for ch in text if (ord(ch) < 0x20 and ch != "\n") or 0x7F <= ord(ch) <= 0x9F]


def test_the_board_line_shows_control_characters_escaped():
    state = LiveState(path=Path("r.mcap"), port="/dev/ttyACM0", last_text=DEVICE_ESCAPES)
    text = render_status(state)
    assert _raw_controls(text) == []
    assert f"board     {SHOWN_ESCAPES}" in text.splitlines()


def test_a_long_board_line_is_cut_to_the_panel():
    state = LiveState(path=Path("r.mcap"), port="p", last_text="\x1b[1m" + "y" * 500)
    (board,) = [line for line in render_status(state).splitlines() if line.startswith("board")]
    assert board == "board     \\x1b[1m" + "y" * (70 - 7 - 1) + "…"


def test_the_rich_panel_writes_no_device_control_character(capsys):
    state = LiveState(path=Path("r.mcap"), port="/dev/ttyACM0", last_text=DEVICE_ESCAPES)
    with LiveDisplay() as display:
        display.update(state)
    err = capsys.readouterr().err
    assert _raw_controls(err) == []
    assert "\\x1b]0;pwned" in err


def test_key_reader_marks_and_reference_angles():
    keys = KeyReader()
    keys.feed("m")
    assert keys.markers() == [("mark", None)]
    keys.feed("45")
    assert keys.typed == "45" and keys.markers() == []
    keys.feed("\r")
    assert keys.markers() == [("reference 45°", 45.0)] and keys.typed == ""
    keys.feed("-12.5\n")
    assert keys.markers() == [("reference -12.5°", -12.5)]
    keys.feed("307\x7f\n")  # backspace
    assert keys.markers() == [("reference 30°", 30.0)]
    keys.feed("99\x1b\n")  # Esc clears what was typed: Enter then sets nothing
    assert keys.markers() == [] and keys.typed == ""
    keys.feed("--..\n")  # signs and points alone are no angle
    assert keys.markers() == []
    keys.feed("M")
    assert keys.markers() == [("mark", None)]


class ScriptedKeys(KeyReader):
    """Keys typed while recording: one string fed per loop iteration (the loop calls markers()
    once an iteration), through the real KeyReader's interpretation."""

    def __init__(self, script: list[str]) -> None:
        super().__init__()
        self._script = list(script)
        self.entered = self.exited = False

    def __enter__(self):
        self.entered = True
        return self

    def __exit__(self, *exc) -> None:
        self.exited = True

    def markers(self):
        if self._script:
            self.feed(self._script.pop(0))
        return super().markers()


def test_markers_reach_the_recording_with_their_reference_angle(tmp_path):
    path = tmp_path / "markers.mcap"
    keys = ScriptedKeys(["m", "4", "5", "\r", "", "-7.5\n"])
    with served("sim://static?rate=500&speed=max") as (bridge, _tee):
        result = record_session(
            RecordOptions(port=bridge.path, output=path, duration_s=2.0), keys=keys
        )
    assert keys.entered and keys.exited
    counts = assert_judged_complete(path, result.samples)  # /markers validate too
    assert counts[layout.MARKERS.topic] == 3
    with path.open("rb") as f:
        marks = [
            json.loads(m.data)
            for _, _, m in make_reader(f).iter_messages(topics=[layout.MARKERS.topic])
        ]
    assert [(m["label"], m["reference_angle_deg"]) for m in marks] == [
        ("mark", None),
        ("reference 45°", 45.0),
        ("reference -7.5°", -7.5),
    ]
    times = [m["device_time_s"] for m in marks]
    assert times == sorted(times) and 0 <= times[0] <= times[-1] <= 2.0
