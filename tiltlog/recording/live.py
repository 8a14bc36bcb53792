"""The recorder's terminal side: a live status panel (rich) and marker keys.

Keys while recording: `m` sets a marker; digits (with `-` and `.`) then Enter set a
reference-angle marker ("the rig is at 45° from here"); Backspace edits, Esc clears.
Ctrl-C stops the recording (the file is finished first).
"""

from __future__ import annotations

import os
import select
import sys

from tiltlog.recording.terminal_text import for_terminal

BOARD_LINE_CHARS = 70  # the board's last text line, as much as fits beside its label


def _human_bytes(n: int) -> str:
    for unit in ("B", "kB", "MB", "GB"):
        if n < 1024 or unit == "GB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    return f"{n} B"


def _angle(value: float | None) -> str:
    return "—" if value is None else f"{value:+8.3f}°"


def render_status(state) -> str:
    """The panel's text (plain; also used by tests and --no-live summaries)."""
    lines = [
        f"file      {state.path}  ({_human_bytes(state.file_size)})",
        f"port      {state.port}",
        f"elapsed   {state.elapsed_s:7.1f} s   device time {state.device_s:7.1f} s",
        f"samples   {state.samples:>9}   rate {state.rate_hz:7.1f} Hz",
        f"frames    ok {state.frames_ok}   lost {state.frames_lost} ({state.loss_percent:.2f} %)   "
        f"CRC errors {state.crc_errors}   resets {state.resets}   "
        f"discarded {state.bytes_discarded} B",
        f"angle     acc {_angle(state.angle_acc)}   board Kalman {_angle(state.angle_board)}",
        f"markers   {state.markers}   [m] mark   [digits + Enter] reference angle"
        + (f"   typing: {state.typed}°" if state.typed else ""),
    ]
    if state.last_text:
        # What the board printed, control characters escaped: it must not drive the terminal.
        lines.append(f"board     {for_terminal(state.last_text, BOARD_LINE_CHARS)}")
    lines.append("Ctrl-C stops and finishes the file.")
    return "\n".join(lines)


class LiveDisplay:
    """A rich Live panel on stderr, refreshed by update(state)."""

    def __enter__(self) -> LiveDisplay:
        from rich.console import Console
        from rich.live import Live
        from rich.panel import Panel
        from rich.text import Text

        self._panel = Panel
        self._text = Text
        self._live = Live(console=Console(stderr=True), auto_refresh=False, transient=False)
        self._live.__enter__()
        return self

    def update(self, state) -> None:
        # Text, not a markup string: "[m] mark" must print as typed, not as a rich tag.
        panel = self._panel(self._text(render_status(state)), title="tiltlog record")
        self._live.update(panel, refresh=True)

    def __exit__(self, *exc) -> None:
        self._live.__exit__(*exc)


class KeyReader:
    """Non-blocking marker keys from a terminal's stdin (cbreak mode while recording)."""

    def __init__(self, stream=None) -> None:
        self._stream = stream or sys.stdin
        self._saved = None
        self.typed = ""
        self._queue: list[tuple[str, float | None]] = []

    def __enter__(self) -> KeyReader:
        if not self._stream.isatty():
            return self
        import termios
        import tty

        fd = self._stream.fileno()
        self._saved = termios.tcgetattr(fd)
        tty.setcbreak(fd)  # keys arrive one by one; Ctrl-C still raises SIGINT
        return self

    def __exit__(self, *exc) -> None:
        if self._saved is not None:
            import termios

            termios.tcsetattr(self._stream.fileno(), termios.TCSADRAIN, self._saved)
            self._saved = None

    def feed(self, text: str) -> None:
        """Interprets typed characters (the terminal's, or a test's)."""
        for ch in text:
            if ch in "mM":
                self._queue.append(("mark", None))
            elif ch.isdigit() or (ch in "-." and ch not in self.typed):
                self.typed += ch
            elif ch in "\r\n":
                if self.typed.strip("-.") != "":
                    angle = float(self.typed)
                    self._queue.append((f"reference {angle:g}°", angle))
                self.typed = ""
            elif ch in "\x7f\b":
                self.typed = self.typed[:-1]
            elif ch == "\x1b":
                self.typed = ""

    def markers(self) -> list[tuple[str, float | None]]:
        """Markers completed since the last call: (label, reference angle or None)."""
        if self._saved is not None:
            fd = self._stream.fileno()
            while select.select([fd], [], [], 0)[0]:
                chunk = os.read(fd, 64)
                if not chunk:
                    break
                self.feed(chunk.decode(errors="ignore"))
        out, self._queue = self._queue, []
        return out
