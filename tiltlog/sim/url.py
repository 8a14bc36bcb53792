"""``sim://`` URLs: which scenario the simulated device plays, how fast, and with which faults.

``sim://SCENARIO?rate=100&speed=max&faults=bitflip:1,stall:5/0.5&seed=1&rpm=30…``: the device
options are below; every other option belongs to the scenario (tiltlog.sim.scenarios checks
it, so an unknown name or a bad value is refused with one sentence saying what is allowed).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from urllib.parse import parse_qsl, urlsplit

from tiltlog.errors import SimUrlError
from tiltlog.firmware import binary_protocol as bp
from tiltlog.sim.clock import TICKS_PERIOD
from tiltlog.sim.faults import FaultPlan, parse_faults
from tiltlog.sim.scenarios import make_scenario

SCHEME = "sim"
DEVICE_OPTIONS = ("rate", "speed", "faults", "ticks_start", "gyro_axis")


@dataclass(frozen=True)
class SimOptions:
    """Everything a sim:// URL says, validated."""

    scenario: str = "static"
    scenario_options: Mapping[str, str] = field(default_factory=lambda: MappingProxyType({}))
    rate_hz: int | None = None  # None: the firmware's default (firmware/config.py)
    speed: float | None = None  # virtual seconds per wall second; None: as fast as possible
    faults: FaultPlan = FaultPlan()
    ticks_start: int = 0  # the board's ticks_us() at power-on (to cross the wrap early)
    gyro_axis: int | None = None  # the firmware's gyro_axis (0 x, 1 y, 2 z); None: its default

    @property
    def seed(self) -> int:
        return int(self.scenario_options.get("seed", 0))


def _rate(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = None
    if value is None or not bp.MIN_RATE_HZ <= value <= bp.MAX_RATE_HZ:
        raise SimUrlError(
            f"Option 'rate' must be a whole number of Hz from {bp.MIN_RATE_HZ} to "
            f"{bp.MAX_RATE_HZ}, not '{text}'."
        )
    return value


def _speed(text: str) -> float | None:
    if text == "max":
        return None
    if text == "realtime":
        return 1.0
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise SimUrlError(
            f"Option 'speed' must be 'max', 'realtime' or a factor greater than 0, not '{text}'."
        )
    return value


def _ticks(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = -1
    if not 0 <= value < TICKS_PERIOD:
        raise SimUrlError(
            f"Option 'ticks_start' must be a whole number of microseconds from 0 to "
            f"{TICKS_PERIOD - 1}, not '{text}'."
        )
    return value


def _gyro_axis(text: str) -> int:
    if text not in ("0", "1", "2"):
        raise SimUrlError(f"Option 'gyro_axis' must be 0 (x), 1 (y) or 2 (z), not '{text}'.")
    return int(text)


def parse_sim_url(url: str) -> SimOptions:
    """Validate a sim:// URL (the scenario is built once here, so its errors surface now)."""
    parts = urlsplit(url)
    if parts.scheme != SCHEME:
        raise SimUrlError(f"A simulator URL starts with sim://, not '{url}'.")
    name = parts.netloc or parts.path.strip("/")
    if parts.netloc and parts.path.strip("/"):
        raise SimUrlError(
            f"A simulator URL is sim://SCENARIO?option=value&…, not '{url}' "
            "(put a file scenario's path in its 'path' option)."
        )
    device: dict[str, str] = {}
    scenario: dict[str, str] = {}
    for key, value in parse_qsl(parts.query, keep_blank_values=True):
        target = device if key in DEVICE_OPTIONS else scenario
        if key in target:
            raise SimUrlError(f"Option '{key}' is given twice in '{url}'; give it once.")
        target[key] = value
    # Building the scenario checks its name and options (ScenarioError is one sentence).
    make_scenario(name, scenario)
    return SimOptions(
        scenario=name,
        scenario_options=MappingProxyType(scenario),
        rate_hz=_rate(device["rate"]) if "rate" in device else None,
        speed=_speed(device.get("speed", "max")),
        faults=parse_faults(device.get("faults", "")),
        ticks_start=_ticks(device["ticks_start"]) if "ticks_start" in device else 0,
        gyro_axis=_gyro_axis(device["gyro_axis"]) if "gyro_axis" in device else None,
    )
