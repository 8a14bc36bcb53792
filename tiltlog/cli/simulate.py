"""`tiltlog simulate`: a recording from the simulated device, at full speed, through the very
path a real board's bytes take (sim:// port → decoder → recorder).

Unlike a board's recording, which keeps every second received whatever stops it, a simulated
one is kept only whole: it is written to a temporary file beside the output and renamed onto it
when the scenario has been recorded to its end. Ctrl-C, SIGTERM or a failure leaves the output
as it was (an existing file intact, or none) and no temporary file.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from urllib.parse import urlencode

from tiltlog.errors import (
    ConfigError,
    Disconnected,
    DiskFullError,
    OutputError,
    Stopped,
    Terminated,
    TiltlogError,
)
from tiltlog.files import atomic_path, check_output_path
from tiltlog.record import RecordOptions, RecordResult, record_session
from tiltlog.sim.scenarios import SCENARIO_NAMES


def parse_scenario_args(args: list[str]) -> dict[str, str]:
    """['--rpm', '30', '--seed=3'] -> {'rpm': '30', 'seed': '3'} (names as in sim:// URLs)."""
    options: dict[str, str] = {}
    i = 0
    while i < len(args):
        arg = args[i]
        if not arg.startswith("--") or len(arg) == 2:
            raise ConfigError(
                f"Unexpected argument {arg!r}; scenario options go as --name value, "
                "e.g. --rpm 30 --seed 2."
            )
        name, _, value = arg[2:].partition("=")
        if not _:
            if i + 1 >= len(args):
                raise ConfigError(f"Option --{name} needs a value, e.g. --{name} 2.")
            value = args[i + 1]
            i += 1
        options[name.replace("-", "_")] = value
        i += 1
    return options


def scenario_url(scenario: str, options: dict[str, str], *, speed: str = "max") -> str:
    query = {"speed": speed, **options}
    return f"sim://{scenario}?{urlencode(query)}"


def simulate_to_file(
    scenario: str,
    output: Path,
    *,
    options: dict[str, str] | None = None,
    force: bool = False,
    trial: int = 1,
    note: str = "",
) -> RecordResult:
    """Records the whole scenario from the simulated device into `output`: its length, the
    experiment it reproduces and its reference angles come from the sim:// port, as for
    `tiltlog record --port sim://…` (tiltlog.record). Whole or not at all (the module
    docstring): a recording cut short by Ctrl-C or SIGTERM raises Stopped, a failure is said of
    `output`, and neither leaves a file."""
    options = dict(options or {})
    if scenario not in SCENARIO_NAMES:
        raise ConfigError(
            f"Unknown scenario {scenario!r}; choose one of {', '.join(SCENARIO_NAMES)}."
        )
    output = check_output_path(output, force=force)
    not_kept = f"{output} was not written (a simulation is kept only when it reaches its end)."
    try:
        with atomic_path(output, force=force) as tmp:
            try:
                result = record_session(
                    RecordOptions(
                        port=scenario_url(scenario, options),
                        output=tmp,
                        trial=trial,
                        note=note,
                        force=True,
                        live=False,
                    )
                )
            except Stopped:
                raise
            except TiltlogError as err:
                raise _said_of_output(err, output, tmp) from err
            if result.stopped_by_signal is not None:
                raise Stopped(result.stopped_by_signal, not_kept)
    except (KeyboardInterrupt, Terminated) as err:  # outside the recording's own signal handling
        raise Stopped(Stopped.signal_of(err), not_kept) from None
    return dataclasses.replace(result, path=output)


def _said_of_output(err: TiltlogError, output: Path, tmp: Path) -> TiltlogError:
    """A simulation's failure said of `output`: record_session's sentence names the temporary
    file, and says what it keeps, but that file is removed."""
    # What failed, without record_session's account of what the file keeps (its __cause__)
    failure = err.__cause__ if isinstance(err.__cause__, TiltlogError) else err
    if isinstance(failure, Disconnected):
        return Disconnected(
            f"The simulated board disconnected before the scenario's end (an unplug fault), so "
            f"{output} was not written; to keep a recording cut by a pulled cable, record it: "
            f"tiltlog record --port 'sim://…&faults=unplug:T'."
        )
    if isinstance(failure, DiskFullError):
        return DiskFullError(
            f"The disk is full; {output} was not written. Free some space and try again."
        )
    cause = failure.__cause__
    if isinstance(failure, OutputError) and isinstance(cause, OSError):
        return OutputError(
            f"{output} cannot be written: {cause.strerror or cause}; choose a folder you can "
            "write to."
        )
    text = str(failure)
    if failure is err and str(tmp) not in text:
        return err  # before any sample, about no file: as it was raised
    text = text.replace(str(tmp), str(output))
    return type(failure)(f"{text} {output} was not written.")
