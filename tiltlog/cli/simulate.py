"""`tiltlog simulate`: a recording from the simulated device, at full speed, through the very
path a real board's bytes take (sim:// port → decoder → recorder).

Unlike a board's recording, which keeps every second received whatever stops it, a simulated
one is kept only whole: it is written to a temporary file beside the output and renamed onto it
when the scenario has been recorded to its end. Ctrl-C, SIGTERM or a failure leaves the output
as it was (an existing file intact, or none) and no temporary file.

An hour at 1 kHz takes minutes: on a terminal a bar on stderr shows the device seconds recorded
of the scenario's length and how many times real time that goes (tiltlog.outputs.progress).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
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
from tiltlog.outputs.progress import bars
from tiltlog.record import RecordOptions, RecordResult, record_session
from tiltlog.sim.scenarios import SCENARIO_NAMES, make_scenario
from tiltlog.sim.url import parse_sim_url

# progress(done_s, total_s): device seconds recorded of the scenario's length
DeviceSeconds = Callable[[float, float], None]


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
    show_progress: bool = False,
    progress: DeviceSeconds | None = None,
) -> RecordResult:
    """Records the whole scenario from the simulated device into `output`: its length, the
    experiment it reproduces and its reference angles come from the sim:// port, as for
    `tiltlog record --port sim://…` (tiltlog.record). Whole or not at all (the module
    docstring): a recording cut short by Ctrl-C or SIGTERM raises Stopped, a failure is said of
    `output`, and neither leaves a file. show_progress draws a bar on stderr; ``progress``
    hears the same device seconds, up to 4 times a second, then the total once it is whole."""
    options = dict(options or {})
    if trial != 1:
        # The trial is the scenario's too: the study profile starts each trial at its own
        # point of the session (a trial 1 leaves the URL as it always was).
        options.setdefault("trial", str(trial))
    if scenario not in SCENARIO_NAMES:
        raise ConfigError(
            f"Unknown scenario {scenario!r}; choose one of {', '.join(SCENARIO_NAMES)}."
        )
    output = check_output_path(output, force=force)
    not_kept = f"{output} was not written (a simulation is kept only when it reaches its end)."
    url = scenario_url(scenario, options)
    try:
        total = _length_s(url) if show_progress or progress is not None else None
        with bars(enabled=show_progress and total is not None) as shown:
            line = shown.add(f"simulating {scenario}", total=total, unit="s", rate="real time")
            seen = _Seen(line, progress, total) if total is not None else None
            with atomic_path(output, force=force) as tmp:
                try:
                    result = record_session(
                        RecordOptions(
                            port=url,
                            output=tmp,
                            trial=trial,
                            note=note,
                            force=True,
                            live=False,
                            ahead=True,
                        ),
                        display=seen,
                    )
                except Stopped:
                    raise
                except TiltlogError as err:
                    raise _said_of_output(err, output, tmp) from err
                if result.stopped_by_signal is not None:
                    raise Stopped(result.stopped_by_signal, not_kept)
            if seen is not None:
                seen.whole()
    except (KeyboardInterrupt, Terminated) as err:  # outside the recording's own signal handling
        raise Stopped(Stopped.signal_of(err), not_kept) from None
    return dataclasses.replace(result, path=output)


def _length_s(url: str) -> float | None:
    """The scenario's length in device seconds (what the recording will hold), or None when it
    cannot be known: the bar is left out, and record_session says what is wrong exactly as it
    does without one (so any failure here, not only a TiltlogError, must not end the command)."""
    try:
        sim = parse_sim_url(url)
        return float(make_scenario(sim.scenario, sim.scenario_options).duration_s)
    except Exception:
        return None


class _Seen:
    """record_session's display (tiltlog.record, where the live panel goes): its loop hands
    over the recording's state at most 4 times a second; this passes on the device seconds."""

    def __init__(self, line, progress: DeviceSeconds | None, total: float) -> None:
        self._line = line
        self._progress = progress
        self._total = total
        self._done = 0.0

    def __enter__(self) -> _Seen:
        return self

    def __exit__(self, *exc) -> None:
        return None

    def update(self, state) -> None:
        # the file's last sample may lie a sample period past the length asked for
        self._to(min(float(state.device_s), self._total))

    def whole(self) -> None:
        """The scenario was recorded to its end: the bar is full."""
        self._to(self._total)

    def _to(self, done: float) -> None:
        if done <= self._done:
            return
        self._done = max(done, self._done)
        self._line("", self._done, self._total)
        if self._progress is not None:
            self._progress(self._done, self._total)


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
