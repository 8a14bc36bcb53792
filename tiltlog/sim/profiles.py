"""The simulator's profiles: which bench the simulated board sits on.

``datasheet`` is the MPU6050 of its datasheet on a quiet bench, each trial starting at
power-on: the model as it was before profiles existed, and still the default of every
scenario. ``study`` is the bench of the study (paper.md): its environment fitted to the study's
table (scripts/fit_study_profile.py reproduces the fit). A profile sets the sensor's
parameters, the environment's, the firmware settings of the board the study ran, and defaults
for scenario options; an option given explicitly always wins.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace
from types import MappingProxyType

from tiltlog.sim.bench import Bench
from tiltlog.sim.sensor_model import SensorParams

PROFILE_NAMES = ("datasheet", "study")
DEFAULT_PROFILE = "datasheet"
#: What each profile is, in a few words (the demo's first line says it).
PROFILE_SUMMARY: Mapping[str, str] = MappingProxyType(
    {
        "study": "the study's bench, fitted to the study's table",
        "datasheet": "the MPU6050 datasheet alone, on a quiet bench",
    }
)

#: Scenario options whose default the study profile changes, per scenario (text, as in a URL).
STUDY_OPTION_DEFAULTS: Mapping[str, Mapping[str, str]] = MappingProxyType(
    {
        # Exp 4 (tiltlog.sim.hand, docs/simulator.md "The hand and the unbalanced wheel"):
        # chosen, not fitted: the hand carries the board 5 cm to the next support (1.3 g at
        # peak in a 0.15 s move) and lands it with a 2 g jolt (20 ms lobe, 0.18 m/s).
        "steps": MappingProxyType({"carry": "0.05", "jolt": "2"}),
        # Exp 5 (tiltlog.sim.wheel): the study's wheel, pushed by hand with the power bank
        # weighing one side down (paper.md 6). Chosen: a hand at 34 rpm for at most 0.5 s
        # every 15 s turns it a revolution or two, then it rocks (4 s period), under ±250 °/s.
        "wheel": MappingProxyType({"mode": "unbalanced", "rpm": "34", "spinup": "0.5"}),
    }
)


def option_defaults(profile: str, scenario: str) -> Mapping[str, str]:
    """The defaults ``profile`` gives the options of ``scenario`` (beyond the scenario's own)."""
    if profile == "study":
        return STUDY_OPTION_DEFAULTS.get(scenario, {})
    return {}


# -- the study's bench (fitted by scripts/fit_study_profile.py; sources in docs/simulator.md) ---

#: Fitted: RMS horizontal vibration reaching the accelerometer, g (a band around 100 Hz).
STUDY_VIBRATION_G = 0.00251
#: Chosen: that many tones in the band (fewer make the Kalman's std vary more between trials).
STUDY_VIBRATION_TONES = 48
#: Assumed: the die (and the board around it) warms by this much after power-on, °C ...
STUDY_WARMUP_C = 3.0
#: ... fitted: with this time constant, s ...
STUDY_WARMUP_TAU_S = 101.9
#: ... fitted: moving the gyro's zero-rate output by this much per °C (datasheet: up to 0.16).
STUDY_GYRO_TEMPCO_DPS_PER_C = 0.0601
#: Chosen: a smaller bias random walk than the datasheet profile's guess.
STUDY_GYRO_BIAS_WALK = 0.0001
#: Assumed: the study's program averaged this many gyro reads, 1 ms apart, at start-up.
STUDY_CALIB_SAMPLES = 8000


@dataclass(frozen=True)
class Session:
    """When each trial of the study's session starts, in seconds after power-on (assumed: the
    study ran its trials "back to back", each a fresh run of its program on a board that stayed
    powered over USB; Exp 5 ran from a battery switched on for it)."""

    first_s: float = 20.0  # from plugging the board in to the first trial's program
    gap_s: float = 20.0  # between one trial's end and the next one's start
    order: tuple[int, ...] = (1, 2, 3, 4)  # experiments in session order, three trials each
    trials: int = 3

    def power_on_s(
        self, experiment: int | None, trial: int, durations: Mapping[int, float]
    ) -> float:
        """Seconds the board had been powered when ``trial`` of ``experiment`` started."""
        if experiment not in self.order:
            return 0.0  # Exp 5 (battery) and a free file: switched on for the trial
        t = self.first_s
        for number in self.order:
            for k in range(1, self.trials + 1):
                if number == experiment and k == min(trial, self.trials):
                    return t + (trial - k) * (durations[number] + self.gap_s)
                t += durations[number] + self.gap_s
        raise AssertionError("unreachable")


STUDY_SESSION = Session()


@dataclass(frozen=True)
class Profile:
    """Everything a profile decides about a simulated trial."""

    name: str
    params: SensorParams
    bench: Bench  # power_on_s is set per trial from the session
    firmware: Mapping[str, object]  # firmware/config.py settings the study's board ran
    session: Session | None  # None: every trial starts at power-on


def profile(name: str) -> Profile:
    """The named profile (one of PROFILE_NAMES)."""
    if name == "study":
        params = replace(
            SensorParams(),
            self_heating_c=STUDY_WARMUP_C,
            self_heating_tau_s=STUDY_WARMUP_TAU_S,
            gyro_offset_tempco_dps_per_c=STUDY_GYRO_TEMPCO_DPS_PER_C,
            gyro_bias_walk_dps_per_sqrt_s=STUDY_GYRO_BIAS_WALK,
        )
        bench = Bench(
            vibration_h_g=STUDY_VIBRATION_G,
            vibration_v_g=STUDY_VIBRATION_G,
            vibration_tones=STUDY_VIBRATION_TONES,
        )
        firmware = MappingProxyType({"calib_samples": STUDY_CALIB_SAMPLES})
        return Profile("study", params, bench, firmware, STUDY_SESSION)
    if name == "datasheet":
        return Profile("datasheet", SensorParams(), Bench(), MappingProxyType({}), None)
    raise ValueError(f"unknown profile {name!r}")
