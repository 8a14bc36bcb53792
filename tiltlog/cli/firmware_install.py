"""Copy the firmware onto a board with mpremote (library side of `tiltlog firmware install`).

The board's REPL is busy while the tiltlog loop streams (Ctrl-C is turned off, see
docs/protocol.md), so install first sends CMD_EXIT over the port to hand it back, then runs
mpremote: one session that copies every firmware file to the board's root and resets it, so
the new main.py starts.

mpremote waits without end for a device that never answers its raw-REPL handshake (on a pty
it reads with no timeout at all), so install gives it a time limit, TIMEOUT_S by default: long
enough for the copy (a few seconds on an RP2040), short enough to say soon that the board did
not answer.
"""

from __future__ import annotations

import importlib.util
import shutil
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from tiltlog.errors import ConfigError, FirmwareInstallError, Stopped, Terminated
from tiltlog.firmware import firmware_dir

# What the board needs, in the order it is copied; main.py last, so a board reset half-way
# never starts a main.py whose modules are missing.
FIRMWARE_FILES = ("binary_protocol.py", "config.py", "mpu6050.py", "kalman.py", "main.py")
MPREMOTE_HINT = "pip install mpremote"
TIMEOUT_S = 20.0  # the whole mpremote session: connect, copy every file, reset


def find_mpremote() -> list[str]:
    """The command that runs mpremote: the executable on PATH, else `python -m mpremote`."""
    exe = shutil.which("mpremote")
    if exe:
        return [exe]
    if importlib.util.find_spec("mpremote") is not None:
        return [sys.executable, "-m", "mpremote"]
    raise FirmwareInstallError(
        f"mpremote is not installed, and tiltlog needs it to copy the firmware: {MPREMOTE_HINT}"
    )


def firmware_files(source: Path | None = None) -> list[Path]:
    """The firmware files to copy, checked to exist."""
    folder = Path(source) if source is not None else firmware_dir()
    files = [folder / name for name in FIRMWARE_FILES]
    missing = [f.name for f in files if not f.is_file()]
    if missing:
        raise FirmwareInstallError(f"{folder} lacks firmware file(s): {', '.join(missing)}")
    return files


def install_command(
    port: str, files: Sequence[Path], mpremote: Sequence[str], *, reset: bool = True
) -> list[str]:
    """One mpremote invocation: connect, copy the files to the board's root, then reset."""
    cmd = [*mpremote, "connect", port, "cp", *(str(f) for f in files), ":"]
    if reset:
        cmd += ["+", "reset"]
    return cmd


def exit_frame() -> bytes:
    """A CMD_EXIT frame (never containing 03 03, the loop's other way out)."""
    from tiltlog.wire.commands import CommandEncoder

    return CommandEncoder().exit_to_repl()[1]


def planned_command(port: str, *, source: Path | None = None) -> str:
    """The mpremote command install() would run, for --dry-run."""
    import shlex

    return shlex.join(install_command(port, firmware_files(source), find_mpremote()))


def release_board(port: str, *, settle_s: float = 0.3) -> bool:
    """Ask a running tiltlog loop on `port` to give the REPL back; False if the port won't open.

    mpremote's own Ctrl-C cannot stop a streaming loop (kbd_intr is off while it runs).
    """
    try:
        import serial  # pyserial

        with serial.serial_for_url(port, baudrate=115200, timeout=0.1) as link:
            link.write(exit_frame())
            link.flush()
            time.sleep(settle_s)
            link.reset_input_buffer()  # the frames it sent before leaving
    except (ImportError, OSError, ValueError):  # serial.SerialException is an OSError
        return False
    return True


def install(
    port: str,
    *,
    source: Path | None = None,
    reset: bool = True,
    release: bool = True,
    run: Callable[..., subprocess.CompletedProcess] = subprocess.run,
    mpremote: Sequence[str] | None = None,
    timeout_s: float = TIMEOUT_S,
) -> list[str]:
    """Copy the firmware to the board on `port` (a device path or an mpremote shortcut).

    Returns the names of the files copied. Raises FirmwareInstallError with mpremote's own
    message when it fails, or saying the board did not answer when mpremote has not finished
    within `timeout_s` (it is then stopped).
    """
    if not timeout_s > 0:
        raise ConfigError(f"--timeout must be a positive number of seconds, not {timeout_s:g}.")
    files = firmware_files(source)
    command = install_command(port, files, mpremote or find_mpremote(), reset=reset)
    if release:
        release_board(port)
    try:
        proc = run(command, capture_output=True, text=True, check=False, timeout=timeout_s)
    except subprocess.TimeoutExpired:  # (run has killed mpremote)
        raise FirmwareInstallError(
            f"The board on {port} did not answer mpremote within {timeout_s:g} s, so the "
            "firmware was not copied (or only part of it): check that it is a MicroPython "
            "board on that port (tiltlog ports), unplug it and plug it in again, then run "
            "tiltlog firmware install again (--timeout gives it longer)."
        ) from None
    except (KeyboardInterrupt, Terminated) as err:  # (run has killed mpremote)
        raise Stopped(
            Stopped.signal_of(err),
            f"the copy to {port} was cut short, so the board may hold only part of the "
            f"firmware: run tiltlog firmware install --port {port} again.",
        ) from None
    if proc.returncode != 0:
        detail = (proc.stderr or proc.stdout or "").strip().splitlines()
        raise FirmwareInstallError(
            f"mpremote could not copy the firmware to {port} (exit {proc.returncode})"
            + (f": {detail[-1]}" if detail else "")
        )
    return [f.name for f in files]
