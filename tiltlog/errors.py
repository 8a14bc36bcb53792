"""Every error tiltlog reports to the user, one class per kind of failure.

Each is raised with a whole sentence that says what went wrong and what to do; the CLI prints
that sentence and exits with ``exit_code`` (1; 130 or 143 for ``Stopped``), with no traceback.
Catch a kind (``PortError``, ``RecordingError`` …) where a caller can do something about it,
``TiltlogError`` at the boundary.
"""


class TiltlogError(Exception):
    """Base of every error tiltlog reports to the user as one plain sentence."""

    exit_code = 1


class Terminated(BaseException):
    """SIGTERM, raised in the main thread by the command line's handler (tiltlog.cli.app) as
    Python raises KeyboardInterrupt on Ctrl-C. A BaseException, like KeyboardInterrupt, so
    that no ``except Exception`` takes it for an ordinary failure and carries on."""


class Interrupted(KeyboardInterrupt):
    """Ctrl-C, as the command line's handler (tiltlog.cli.signals) raises it: a KeyboardInterrupt
    that every ``except KeyboardInterrupt`` takes, in a class of its own because CPython (3.10
    to 3.13) marks the process as ended by Ctrl-C when code run by a string ``exec`` ends in a
    KeyboardInterrupt of exactly that class, even if a caller catches it; under ``python -m``
    the process then kills itself with SIGINT at exit whatever exit code it asked for. numba
    runs generated source through ``exec`` while it compiles, so a Ctrl-C there turned
    "Stopped by Ctrl-C" and exit 130 into a death by SIGINT (-2)."""


class Stopped(TiltlogError):
    """Ctrl-C or SIGTERM stopped a command before it was done: "Stopped by Ctrl-C; …" says
    what was and was not kept. Exit code 130 for Ctrl-C and 143 for SIGTERM (128 + the
    signal's number), as a shell reports a process those signals ended."""

    def __init__(self, by: str, what: str) -> None:
        super().__init__(f"Stopped by {by}; {what}")
        self.by = by
        self.exit_code = 143 if by == "SIGTERM" else 130

    @staticmethod
    def signal_of(interruption: BaseException) -> str:
        """What a KeyboardInterrupt, Terminated or Stopped stands for: "Ctrl-C" or "SIGTERM"."""
        if isinstance(interruption, Stopped):
            return interruption.by
        return "SIGTERM" if isinstance(interruption, Terminated) else "Ctrl-C"


class ConfigError(TiltlogError):
    """An invalid option or parameter: a non-positive noise variance, an unknown experiment,
    metric, filter or objective, a duration or rate out of range."""


class DataError(TiltlogError):
    """Data a computation cannot work with: too few samples, series of different lengths,
    time steps that are not positive, a step too small to measure."""


class PortError(TiltlogError):
    """The serial port could not be found or opened."""


class BoardError(TiltlogError):
    """The device on the port refused a request, did not answer it, or speaks a newer
    protocol."""


class NotATiltlogBoard(BoardError):
    """The device on the port never sent a tiltlog HELLO: not the tiltlog firmware."""


class Disconnected(TiltlogError):
    """The port failed mid-recording: a pulled cable, a board that went away."""


class RecordingError(TiltlogError):
    """A file that is not a readable tiltlog recording, or lacks what was asked of it."""


class OutputError(TiltlogError):
    """An output file that cannot or must not be written."""


class DiskFullError(OutputError):
    """The disk filled up while writing."""


class ReplayError(TiltlogError):
    """A replay that cannot give what was asked of it."""


class TuneError(TiltlogError):
    """A tune whose objective cannot be scored on the recordings given."""


class ExportError(TiltlogError):
    """An export that cannot be made as asked: unknown topics, a range outside the file."""


class FirmwareInstallError(TiltlogError):
    """mpremote is missing or failed, or the firmware files are not where they should be."""


class SimulatorError(TiltlogError):
    """A simulated device that cannot be built as asked."""


class ScenarioError(SimulatorError):
    """An unknown scenario, or a scenario option it does not take or cannot use."""


class FaultSpecError(SimulatorError, ValueError):
    """A malformed fault list (pyserial reports a ValueError from a URL as a bad URL)."""


class SimUrlError(SimulatorError, ValueError):
    """A sim:// URL that cannot be understood (a ValueError, as pyserial expects)."""
