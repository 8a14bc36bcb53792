"""Serve a SimulatedDevice on a real pseudo-terminal, so any program opens it by path.

``os.openpty()`` gives a master and a slave; a thread copies the device's output to the master
and whatever arrives on the master to the device. The slave's path (``/dev/pts/N``) then behaves
like a board's ``/dev/ttyACM0``: pyserial, Thonny or a terminal opens it by its path, and the
bytes are those the same URL gives through ``sim://``. A pulled cable (fault ``unplug``) closes
the master: the slave side sees the hang-up a real unplug causes.

``python -m tiltlog.sim.pty_bridge "sim://wheel?rpm=30"`` prints the path and serves until
Ctrl-C.
"""

from __future__ import annotations

import os
import select
import threading
import tty

from serial import SerialException

from tiltlog.errors import TiltlogError
from tiltlog.sim.device import SimulatedDevice
from tiltlog.sim.url import parse_sim_url

_CHUNK = 4096
_POLL_S = 0.005  # how long the thread waits for the host when the board has nothing to send


class PtyBridge:
    """A SimulatedDevice behind the slave end of a pty (``path``); ``close()`` ends it."""

    def __init__(self, device: SimulatedDevice) -> None:
        self.device = device
        self._master, self._slave = os.openpty()
        # Raw from the start: the line discipline must neither echo nor translate a byte,
        # even before a program opens the slave and sets its own modes.
        tty.setraw(self._slave)
        self.path = os.ttyname(self._slave)
        self._stop = threading.Event()
        self.error: BaseException | None = None  # what ended the thread, if not close()
        self._thread = threading.Thread(target=self._serve, name="tiltlog-pty-bridge", daemon=True)
        self._thread.start()

    @classmethod
    def from_url(cls, url: str) -> PtyBridge:
        return cls(SimulatedDevice(parse_sim_url(url)))

    def __enter__(self) -> PtyBridge:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self.device.close()
        for fd in (self._master, self._slave):
            if fd is not None:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self._master = self._slave = None

    def _serve(self) -> None:
        master = self._master
        pending = b""
        try:
            while not self._stop.is_set():
                if not pending:
                    try:
                        pending = self.device.read(_CHUNK, timeout=0)
                    except SerialException:
                        break  # the cable was pulled: hang up the pty
                want_write = [master] if pending else []
                readable, writable, _ = select.select([master], want_write, [], _POLL_S)
                if readable:
                    data = os.read(master, _CHUNK)
                    if data:
                        self.device.write(data)
                if writable and pending:
                    sent = os.write(master, pending)
                    pending = pending[sent:]
        except OSError as err:  # the slave side went away for good
            self.error = err
        finally:
            if not self._stop.is_set():
                self._hang_up()

    def _hang_up(self) -> None:
        # Closing both ends makes every later read of the slave fail, as on a USB unplug.
        for name in ("_master", "_slave"):
            fd = getattr(self, name)
            if fd is not None:
                setattr(self, name, None)
                try:
                    os.close(fd)
                except OSError:
                    pass


def main(argv: list[str] | None = None) -> int:
    import sys

    args = sys.argv[1:] if argv is None else argv
    url = args[0] if args else "sim://static?speed=realtime"
    try:
        bridge = PtyBridge.from_url(url)
    except (TiltlogError, ValueError) as err:  # a bad URL: say why in one sentence
        print(err, file=sys.stderr)
        return 2
    print(bridge.path, flush=True)
    try:
        bridge._thread.join()
    except KeyboardInterrupt:
        pass
    finally:
        bridge.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
