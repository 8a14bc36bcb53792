"""Finding and opening the board's serial port: device paths, `auto`, and pyserial URLs.

One code path for every kind of port: a device path, `sim://…` (tiltlog's simulated device,
registered here through pyserial's protocol_handler_packages), `socket://…` and `loop://` all
go through serial.serial_for_url. Failures become one sentence that says what to do.
"""

from __future__ import annotations

import errno

from tiltlog.errors import PortError
from tiltlog.recording.terminal_text import for_terminal

RP2040_USB_VID = 0x2E8A  # Raspberry Pi: RP2040 boards running MicroPython
SIM_HANDLER_PACKAGE = "tiltlog.sim.urlhandler"
READ_TIMEOUT_S = 0.05  # short, so the record loop stays responsive to Ctrl-C and its display


def register_url_handlers() -> None:
    """Lets serial.serial_for_url open sim:// URLs."""
    import serial

    if SIM_HANDLER_PACKAGE not in serial.protocol_handler_packages:
        serial.protocol_handler_packages.append(SIM_HANDLER_PACKAGE)


def _is_url(spec: str) -> bool:
    return "://" in spec


def resolve_port(spec: str) -> str:
    """`auto` becomes the device path of the one RP2040 board attached; anything else as is."""
    if spec != "auto":
        return spec
    boards = [p for p in _list_ports() if p.vid == RP2040_USB_VID]
    if not boards:
        raise PortError(
            "No RP2040 board (USB vendor id 0x2E8A) is attached; plug it in, or give its port "
            "with --port (tiltlog ports lists them)."
        )
    if len(boards) > 1:
        names = ", ".join(p.device for p in boards)
        raise PortError(f"Several RP2040 boards are attached ({names}); choose one with --port.")
    return boards[0].device


def open_port(spec: str, *, timeout: float = READ_TIMEOUT_S, ahead: bool = False):
    """Opens a port for the recorder: exclusive (no second program can read our bytes).
    ahead: a sim:// board runs in a process of its own, making its bytes while the recorder
    writes (tiltlog.sim.ahead; `tiltlog simulate`); other ports ignore it."""
    import serial

    register_url_handlers()
    device = resolve_port(spec)
    try:
        kwargs = {"timeout": timeout, "write_timeout": 1.0}
        if not _is_url(device):
            kwargs["exclusive"] = True
        # Baud rate is ignored by USB CDC, but pyserial wants one.
        port = serial.serial_for_url(device, baudrate=115200, do_not_open=True, **kwargs)
        if ahead and hasattr(port, "ahead"):
            port.ahead = True
        port.open()
        return port
    except serial.SerialException as err:
        raise _port_error(device, err) from err
    except ValueError as err:  # pyserial's answer to a malformed URL or option
        raise PortError(f"{device} is not a port tiltlog can open: {err}.") from err


def _port_error(device: str, err: Exception) -> PortError:
    code = getattr(err, "errno", None)
    text = str(err)
    if code == errno.ENOENT or "No such file" in text:
        return PortError(
            f"{device} does not exist; plug the board in, or run tiltlog ports to see the "
            "ports there are."
        )
    if code == errno.EACCES or "Permission denied" in text:
        return PortError(
            f"Permission denied opening {device}; add yourself to the dialout group "
            "(sudo usermod -aG dialout $USER, then log out and back in)."
        )
    if code == errno.EBUSY or "exclusively lock" in text or "busy" in text.lower():
        return PortError(
            f"{device} is busy: another program (Thonny, mpremote, a serial monitor) has it "
            "open; close that program and try again."
        )
    return PortError(f"{device} could not be opened: {text.rstrip('.')}.")


def _list_ports():
    from serial.tools import list_ports

    return list(list_ports.comports())


def describe_ports() -> str:
    """One line per serial port; likely tiltlog boards marked with *."""
    ports = _list_ports()
    if not ports:
        return "No serial ports found. (Without a board, try --port sim://static.)"
    lines = []
    for p in sorted(ports, key=lambda p: p.device):
        mark = "*" if p.vid == RP2040_USB_VID else " "
        ids = f"{p.vid:04x}:{p.pid:04x}" if p.vid is not None else "----:----"
        # the description is the device's own USB string: device text, shown escaped
        lines.append(f"{mark} {p.device:<20} {ids}  {for_terminal(p.description, 60)}")
    lines.append("* = RP2040 board (USB vendor id 0x2E8A): use it with --port auto")
    return "\n".join(lines)
