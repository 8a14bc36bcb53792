"""Motion scenarios for the study's five experiments, each with ground truth as a function of time.

A scenario is built from a name and string options, as they arrive in a port URL
(``sim://wheel?rpm=30&radius=0.1&seed=3``); every option has a default, and an unknown name or
a bad value is a :class:`ScenarioError` with one plain sentence. Truth is evaluated vectorised
(arrays of seconds since power-on), so the sensor model can ask for a whole block at once.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from functools import lru_cache
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from tiltlog.errors import ScenarioError
from tiltlog.sim.hand import HandMotion, Move
from tiltlog.sim.profiles import DEFAULT_PROFILE, PROFILE_NAMES, option_defaults
from tiltlog.sim.sampled import SampledMotion
from tiltlog.sim.sensor_model import MotionTruth
from tiltlog.sim.wheel import UnbalancedWheel, UnbalancedWheelMotion, push_schedule

Truth = MotionTruth


@dataclass(frozen=True)
class Hold:
    """A stretch during which the board rests at a known angle."""

    start_s: float
    end_s: float
    angle_deg: float


# -- motions ---------------------------------------------------------------------------------


class SegmentMotion:
    """Holds joined by minimum-jerk moves (a quintic in time: zero rate and acceleration at both
    ends), which is how a hand or a support moves a board between angles."""

    def __init__(self, holds: list[Hold]) -> None:
        starts, lengths, begin, delta = [], [], [], []
        for i, hold in enumerate(holds):
            starts.append(hold.start_s)
            lengths.append(max(hold.end_s - hold.start_s, 1e-9))
            begin.append(hold.angle_deg)
            delta.append(0.0)
            if i + 1 < len(holds):
                nxt = holds[i + 1]
                starts.append(hold.end_s)
                lengths.append(nxt.start_s - hold.end_s)
                begin.append(hold.angle_deg)
                delta.append(nxt.angle_deg - hold.angle_deg)
        self._starts = np.array(starts)
        self._lengths = np.array(lengths)
        self._begin = np.array(begin)
        self._delta = np.array(delta)

    def __call__(self, t_s: np.ndarray) -> Truth:
        t = np.asarray(t_s, dtype=float)
        i = np.clip(np.searchsorted(self._starts, t, side="right") - 1, 0, len(self._starts) - 1)
        length = self._lengths[i]
        s = np.clip((t - self._starts[i]) / length, 0.0, 1.0)
        d = self._delta[i]
        angle = self._begin[i] + d * s**3 * (10 - 15 * s + 6 * s**2)
        rate = d / length * 30 * s**2 * (1 - s) ** 2
        accel = d / length**2 * 60 * s * (1 - s) * (1 - 2 * s)
        return Truth(angle, rate, accel, 0.0)


@dataclass(frozen=True)
class WheelMotion:
    """Rest, then a spin-up at constant angular acceleration to ``peak_dps``; a motor then holds
    the speed, a hand-pushed wheel coasts down exponentially (time constant ``decay_s``)."""

    rest_s: float
    spinup_s: float
    peak_dps: float
    radius_m: float
    decay_s: float | None  # None: driven at constant speed

    def __call__(self, t_s: np.ndarray) -> Truth:
        tau = np.maximum(np.asarray(t_s, dtype=float) - self.rest_s, 0.0)
        up = self.spinup_s
        w = self.peak_dps
        spinning = tau < up
        after = np.maximum(tau - up, 0.0)
        if self.decay_s is None:
            coast_angle, coast_rate, coast_accel = w * after, np.full_like(tau, w), 0.0 * tau
        else:
            fade = np.exp(-after / self.decay_s)
            coast_angle = w * self.decay_s * (1.0 - fade)
            coast_rate = w * fade
            coast_accel = -coast_rate / self.decay_s
        accel_up = w / up if up > 0 else 0.0
        angle = np.where(spinning, 0.5 * accel_up * tau**2, 0.5 * w * up + coast_angle)
        rate = np.where(spinning, accel_up * tau, coast_rate)
        accel = np.where(spinning, np.where(tau > 0, accel_up, 0.0), coast_accel)
        return Truth(angle, rate, accel, self.radius_m)


class TableMotion(SampledMotion):
    """A user's recorded angle trace, linearly interpolated; rate and acceleration by finite
    differences; before the first and after the last row the board rests at the end angle."""

    def __init__(self, time_s: np.ndarray, angle_deg: np.ndarray, radius_m: float) -> None:
        rate = np.gradient(angle_deg, time_s)
        super().__init__(time_s, angle_deg, rate, np.gradient(rate, time_s), radius_m)


# -- the scenario record ---------------------------------------------------------------------


@dataclass(frozen=True)
class Scenario:
    """A motion with its ground truth and the metadata an analysis needs to score it."""

    name: str
    experiment: int | None  # the study's experiment number (1-5); None for a user's file
    duration_s: float
    seed: int
    noise_scale: float
    motion: Callable[[np.ndarray], Truth] = field(repr=False)
    reference_angles_deg: tuple[float, ...] = ()
    holds: tuple[Hold, ...] = ()
    step_times_s: tuple[float, ...] = ()  # when each move between holds begins
    radius_m: float = 0.0
    options: Mapping[str, Any] = field(default_factory=dict)  # every option, resolved
    profile: str = DEFAULT_PROFILE  # tiltlog.sim.profiles: the bench the board sits on
    trial: int = 1  # which trial of its experiment (the study profile's session timeline)

    def truth(self, t_s: np.ndarray | float) -> Truth:
        """Ground truth at ``t_s`` seconds since power-on (array in, arrays out)."""
        return self.motion(np.atleast_1d(np.asarray(t_s, dtype=float)))


# -- options ---------------------------------------------------------------------------------


def _number(name: str, text: str, *, minimum: float = 0.0, strict: bool = False) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ScenarioError(f"Option '{name}' must be a number, not '{text}'.") from None
    if not math.isfinite(value) or value < minimum or (strict and value == minimum):
        bound = "greater than" if strict else "at least"
        raise ScenarioError(f"Option '{name}' must be {bound} {minimum:g}, not '{text}'.")
    return value


def _positive(name: str, text: str) -> float:
    return _number(name, text, strict=True)


def _non_negative(name: str, text: str) -> float:
    return _number(name, text)


def _any_number(name: str, text: str) -> float:
    return _number(name, text, minimum=-math.inf)


def _seed(name: str, text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise ScenarioError(f"Option '{name}' must be a whole number, not '{text}'.") from None
    if value < 0:
        raise ScenarioError(f"Option '{name}' must be zero or more, not '{text}'.")
    return value


def _angle_list(name: str, text: str) -> tuple[float, ...]:
    parts = [p for p in text.replace(";", ",").split(",") if p.strip()]
    if not parts:
        raise ScenarioError(f"Option '{name}' must list at least one angle, like '0,30,45,60'.")
    return tuple(_any_number(name, p.strip()) for p in parts)


def _mode(name: str, text: str) -> str:
    if text not in ("motor", "hand", "unbalanced"):
        raise ScenarioError(
            f"Option '{name}' must be 'motor', 'hand' or 'unbalanced', not '{text}'."
        )
    return text


def _profile(name: str, text: str) -> str:
    if text not in PROFILE_NAMES:
        choices = " or ".join(f"'{p}'" for p in PROFILE_NAMES)
        raise ScenarioError(f"Option '{name}' must be {choices}, not '{text}'.")
    return text


def _trial(name: str, text: str) -> int:
    value = _seed(name, text)
    if value < 1:
        raise ScenarioError(f"Option '{name}' must be 1 or more, not '{text}'.")
    return value


def _text(name: str, text: str) -> str:
    if not text:
        raise ScenarioError(f"Option '{name}' must not be empty.")
    return text


_COMMON = {
    "seed": (_seed, "0"),
    "noise": (_non_negative, "1"),
    "profile": (_profile, DEFAULT_PROFILE),
    "trial": (_trial, "1"),
}
_OPTIONS: dict[str, dict[str, tuple[Callable[[str, str], Any], str | None]]] = {
    "static": {"duration": (_positive, "30"), "angle": (_any_number, "0")},
    "long": {"duration": (_positive, "120"), "angle": (_any_number, "0")},
    "angles": {
        "angles": (_angle_list, "0,30,45,60"),
        "hold": (_positive, "10"),
        "move": (_positive, "3"),
    },
    "steps": {
        "angles": (_angle_list, "0,30,45,60"),
        "hold": (_positive, "5"),
        "move": (_positive, "0.15"),
        # The hand (tiltlog.sim.hand): 0 and 0 move the board by its rotation alone.
        "carry": (_any_number, "0"),  # m carried sideways during each move
        "jolt": (_non_negative, "0"),  # g: the landing's peak
        "jolt_length": (_positive, "0.02"),  # s: the landing's first lobe
    },
    "wheel": {
        "rpm": (_non_negative, "30"),
        "radius": (_non_negative, "0.1"),
        "mode": (_mode, "motor"),
        "duration": (_positive, "30"),
        "rest": (_non_negative, "2"),
        "spinup": (_non_negative, "1"),
        "decay": (_positive, "8"),
        # mode=unbalanced (tiltlog.sim.wheel): the heavy side's pendulum and the hand's pushes
        "period": (_positive, "4"),
        "push_every": (_positive, "15"),
    },
    "file": {"path": (_text, None), "radius": (_non_negative, "0")},
}
SCENARIO_NAMES = tuple(_OPTIONS)


def scenario_options(name: str) -> dict[str, str | None]:
    """Each option of scenario ``name`` with its default as text (None: required)."""
    _check_name(name)
    return {key: default for key, (_, default) in {**_OPTIONS[name], **_COMMON}.items()}


def _check_name(name: str) -> None:
    if name not in _OPTIONS:
        known = ", ".join(SCENARIO_NAMES)
        raise ScenarioError(f"There is no simulator scenario '{name}'; the scenarios are {known}.")


def _resolve(name: str, given: Mapping[str, Any]) -> dict[str, Any]:
    spec = {**_OPTIONS[name], **_COMMON}
    unknown = sorted(set(given) - set(spec))
    if unknown:
        known = ", ".join(sorted(spec))
        raise ScenarioError(
            f"The {name} scenario has no option '{unknown[0]}'; its options are {known}."
        )
    # The profile first: it changes the defaults of other options.
    profile = _profile("profile", str(given.get("profile", DEFAULT_PROFILE)).strip())
    defaults = option_defaults(profile, name)
    values = {}
    for key, (parse, default) in spec.items():
        text = given.get(key, defaults.get(key, default))
        if text is None:
            raise ScenarioError(f"The {name} scenario needs the option '{key}'.")
        values[key] = parse(key, str(text).strip())
    return values


# -- builders --------------------------------------------------------------------------------


def _held(name: str, experiment: int, o: dict[str, Any]) -> Scenario:
    hold = Hold(0.0, o["duration"], o["angle"])
    return Scenario(
        name,
        experiment,
        o["duration"],
        o["seed"],
        o["noise"],
        SegmentMotion([hold]),
        reference_angles_deg=(o["angle"],),
        holds=(hold,),
    )


def _sequence(name: str, experiment: int, o: dict[str, Any]) -> Scenario:
    holds, t = [], 0.0
    for angle in o["angles"]:
        holds.append(Hold(t, t + o["hold"], angle))
        t += o["hold"] + o["move"]
    duration = holds[-1].end_s
    steps = tuple(h.end_s for h in holds[:-1])
    refs = tuple(dict.fromkeys(o["angles"]))
    motion: Callable[[np.ndarray], Truth] = SegmentMotion(holds)
    if o.get("carry", 0.0) != 0.0 or o.get("jolt", 0.0) > 0.0:  # the steps scenario's hand
        moves = [Move(h.end_s, nxt.start_s - h.end_s) for h, nxt in zip(holds, holds[1:])]
        motion = HandMotion(motion, moves, o["carry"], o["jolt"], o["jolt_length"])
    return Scenario(
        name,
        experiment,
        duration,
        o["seed"],
        o["noise"],
        motion,
        reference_angles_deg=refs,
        holds=tuple(holds),
        step_times_s=steps,
    )


def _wheel(o: dict[str, Any]) -> Scenario:
    decay = o["decay"] if o["mode"] == "hand" else None
    motion: Callable[[np.ndarray], Truth]
    if o["mode"] == "unbalanced":
        motion = _unbalanced_wheel(o)
    else:
        motion = WheelMotion(o["rest"], o["spinup"], o["rpm"] * 6.0, o["radius"], decay)
    rest = (Hold(0.0, o["rest"], 0.0),) if o["rest"] > 0 else ()
    return Scenario(
        "wheel",
        5,
        o["duration"],
        o["seed"],
        o["noise"],
        motion,
        holds=rest,
        step_times_s=(o["rest"],),
        radius_m=o["radius"],
    )


def _unbalanced_wheel(o: dict[str, Any]) -> UnbalancedWheelMotion:
    """Pushed by hand from the end of the rest, every ``push_every`` s; integrated a second
    past the duration, so a board that boots late still sees the motion to its end."""
    span = max(o["duration"] - o["rest"], 0.0) + 1.0
    wheel = UnbalancedWheel(
        period_s=o["period"],
        decay_s=o["decay"],
        push_dps=o["rpm"] * 6.0,
        push_s=o["spinup"],
        push_due_s=push_schedule(0.0, o["push_every"], span),
        duration_s=span,
    )
    return UnbalancedWheelMotion(wheel, o["rest"], o["radius"])


def _from_file(o: dict[str, Any]) -> Scenario:
    time_s, angle_deg = load_angle_table(Path(o["path"]))
    motion = TableMotion(time_s, angle_deg, o["radius"])
    return Scenario(
        "file",
        None,
        float(time_s[-1]),
        o["seed"],
        o["noise"],
        motion,
        radius_m=o["radius"],
    )


def load_angle_table(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Read a CSV of ``time_s, angle_deg`` rows (a header line is allowed)."""
    try:
        lines = path.read_text().splitlines()
    except OSError as err:
        raise ScenarioError(f"Cannot read the angle file {path}: {err.strerror}.") from err
    rows = []
    for number, line in enumerate(lines, start=1):
        cells = [c.strip() for c in line.split(",")]
        if not line.strip() or (number == 1 and not _is_number(cells[0])):
            continue
        if len(cells) < 2 or not (_is_number(cells[0]) and _is_number(cells[1])):
            raise ScenarioError(
                f"Line {number} of {path} is not 'time_s, angle_deg' numbers: '{line}'."
            )
        rows.append((float(cells[0]), float(cells[1])))
    if len(rows) < 2:
        raise ScenarioError(f"The angle file {path} needs at least two rows of time_s, angle_deg.")
    table = np.array(rows)
    if np.any(np.diff(table[:, 0]) <= 0):
        raise ScenarioError(f"The times in {path} must increase from row to row.")
    return table[:, 0], table[:, 1]


def _is_number(text: str) -> bool:
    try:
        return math.isfinite(float(text))
    except ValueError:
        return False


def make_scenario(name: str, options: Mapping[str, Any] | None = None) -> Scenario:
    """Build scenario ``name`` from option strings, e.g. ``{"rpm": "30", "seed": "3"}``."""
    _check_name(name)
    o = _resolve(name, options or {})
    if name == "static":
        scenario = _held(name, 1, o)
    elif name == "long":
        scenario = _held(name, 2, o)
    elif name == "angles":
        scenario = _sequence(name, 3, o)
    elif name == "steps":
        scenario = _sequence(name, 4, o)
    elif name == "wheel":
        scenario = _wheel(o)
    else:
        scenario = _from_file(o)
    return _with_options(scenario, o)


@lru_cache(maxsize=1)
def study_durations() -> dict[int, float]:
    """How long each of the study's experiments 1-4 runs with its default options (s): the
    study profile's session timeline puts its trials back to back."""
    return {1: _seconds("static"), 2: _seconds("long"), 3: _seconds("angles"), 4: _seconds("steps")}


def _seconds(name: str) -> float:
    return make_scenario(name).duration_s


def _with_options(scenario: Scenario, resolved: dict[str, Any]) -> Scenario:
    return replace(
        scenario,
        options=MappingProxyType(resolved),
        profile=resolved["profile"],
        trial=resolved["trial"],
    )
