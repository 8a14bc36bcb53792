"""``sim://`` for pyserial: the simulated board (tiltlog.sim.device) behind a real port's API.

pyserial finds this module as ``protocol_sim`` in a package listed in
``serial.protocol_handler_packages`` (tiltlog.recording.ports.register_url_handlers adds it),
like its own
protocol_loop and protocol_socket; ``serial.serial_for_url("sim://wheel?rpm=30")`` then returns
this class, opened. Reads honour ``timeout`` (None: block, 0: never wait, else seconds), errors
are pyserial's own types, and once the simulated cable is pulled read and write fail exactly as
the posix port does when a USB device goes away.

Beyond a real port it exposes ``device`` (the SimulatedDevice), ``scenario``,
``scenario_duration_s`` (when the recorder may stop) and ``fault_counts``.

With ``ahead`` set before it is opened (tiltlog.recording.ports.open_port(ahead=True), what
`tiltlog simulate` uses), the board runs in a process of its own, ahead of the reads
(tiltlog.sim.ahead): the same bytes in the same batches for the recorder's reads, made while
it records. ``device`` is then that process's pipe, and ``fault_counts`` is not known here.
"""

from __future__ import annotations

from serial.serialutil import PortNotOpenError, SerialBase, SerialException, to_bytes

from tiltlog.errors import TiltlogError
from tiltlog.sim.ahead import AheadDevice
from tiltlog.sim.device import SimulatedDevice, played_scenario
from tiltlog.sim.faults import FaultCounts
from tiltlog.sim.scenarios import Scenario
from tiltlog.sim.url import SimOptions, parse_sim_url


def _clause(err: Exception) -> str:
    # pyserial's messages are clauses ("could not open port …"), and tiltlog.recording.ports
    # puts them after "<port> could not be opened:": lower-case the first letter, drop the
    # full stop.
    text = str(err).strip().rstrip(".")
    return text[:1].lower() + text[1:]


class Serial(SerialBase):
    """The simulated board as a pyserial port."""

    def __init__(self, *args, **kwargs) -> None:
        self.device: SimulatedDevice | AheadDevice | None = None
        self.options: SimOptions | None = None
        self.ahead = False  # run the board in a process of its own (set before open())
        self._scenario: Scenario | None = None
        super().__init__(*args, **kwargs)

    def open(self) -> None:
        if self.is_open:
            raise SerialException("Port is already open.")
        if self._port is None:
            raise SerialException("Port must be configured before it can be used.")
        self.options = self.from_url(self.port)
        try:
            if self.ahead:
                self._scenario = played_scenario(self.options)
                self.device = AheadDevice(self.port, timeout=self._timeout)
            else:
                self.device = SimulatedDevice(self.options)
                self._scenario = self.device.scenario
        except (TiltlogError, ValueError) as err:
            raise SerialException(_clause(err)) from err
        self._reconfigure_port()
        self.is_open = True

    def from_url(self, url: str) -> SimOptions:
        """The options of a sim:// URL; SerialException with one sentence if they are wrong."""
        try:
            return parse_sim_url(url)
        except (TiltlogError, ValueError) as err:
            raise SerialException(_clause(err)) from err

    def _reconfigure_port(self) -> None:
        pass  # USB CDC: baud rate, parity and the rest mean nothing to the board

    def close(self) -> None:
        if self.device is not None:
            self.device.close()
        self.is_open = False

    # -- what a recorder may ask beyond a real port ------------------------------------------

    def _dev(self) -> SimulatedDevice | AheadDevice:
        if not self.is_open or self.device is None:
            raise PortNotOpenError()
        return self.device

    @property
    def scenario(self) -> Scenario:
        self._dev()
        return self._scenario

    @property
    def scenario_duration_s(self) -> float:
        self._dev()
        return self._scenario.duration_s

    @property
    def fault_counts(self) -> FaultCounts:
        device = self._dev()
        if isinstance(device, AheadDevice):
            raise AttributeError("a board running ahead in its own process keeps its counts")
        return device.fault_counts

    # -- the port ----------------------------------------------------------------------------

    @property
    def in_waiting(self) -> int:
        return self._dev().in_waiting

    def read(self, size: int = 1) -> bytes:
        return self._dev().read(size, self._timeout)

    def write(self, data) -> int:
        return self._dev().write(to_bytes(data))

    def flush(self) -> None:
        self._dev()

    def reset_input_buffer(self) -> None:
        device = self._dev()
        if isinstance(device, AheadDevice):
            raise SerialException("a board running ahead cannot drop its input buffer")
        device.reset_input_buffer()

    def reset_output_buffer(self) -> None:
        self._dev()  # writes reach the board at once: there is nothing queued to drop

    @property
    def out_waiting(self) -> int:
        self._dev()
        return 0

    def _update_break_state(self) -> None:
        pass

    def _update_rts_state(self) -> None:
        pass

    def _update_dtr_state(self) -> None:
        pass

    @property
    def cts(self) -> bool:
        self._dev()
        return True

    @property
    def dsr(self) -> bool:
        self._dev()
        return True

    @property
    def ri(self) -> bool:
        self._dev()
        return False

    @property
    def cd(self) -> bool:
        self._dev()
        return True
