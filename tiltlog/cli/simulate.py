"""`tiltlog simulate`: a recording from the simulated device, at full speed, through the very
path a real board's bytes take (sim:// port → decoder → recorder)."""

from __future__ import annotations

from pathlib import Path
from urllib.parse import urlencode

from tiltlog.errors import ConfigError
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
    `tiltlog record --port sim://…` (tiltlog.record)."""
    options = dict(options or {})
    if scenario not in SCENARIO_NAMES:
        raise ConfigError(
            f"Unknown scenario {scenario!r}; choose one of {', '.join(SCENARIO_NAMES)}."
        )
    return record_session(
        RecordOptions(
            port=scenario_url(scenario, options),
            output=output,
            trial=trial,
            note=note,
            force=force,
            live=False,
        )
    )
