"""The study's five experiments, and a free recording: one definition of each.

Everything that names an experiment takes it from here: the session metadata stores its value,
replay scores it with its default metrics and unwraps its angles where it turns through ±180°,
reports print its title beside the study's own figures, and the simulator's scenario of the same
number reproduces it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum

from tiltlog.errors import ConfigError


@dataclass(frozen=True)
class _Facts:
    number: int | None  # the study's experiment number; None for a free recording
    title: str
    default_metrics: tuple[str, ...]  # names in tiltlog.metrics.registry (checked by a test)
    unwraps: bool = False  # the angle passes ±180°: estimates are made continuous
    steps_between_holds: bool = False  # the board moves from one reference angle to the next
    # The study's reported std of each signal (degrees, the mean of its 3 trials), paper §5.
    study_noise_deg: dict[str, float] = field(default_factory=dict)
    # What the study found where it gave no figure, in its words or close to them (paper §5),
    # by finding; tiltlog.outputs.study_findings checks tiltlog's trials against each.
    study_words: dict[str, str] = field(default_factory=dict)


class Experiment(str, Enum):
    """An experiment type; its value is what the session metadata and --experiment hold."""

    STATIC = "static"
    LONG = "long"
    ANGLES = "angles"
    STEPS = "steps"
    WHEEL = "wheel"
    FREE = "free"

    def __str__(self) -> str:  # the value in messages and file names, on every Python
        return self.value

    @property
    def number(self) -> int | None:
        return _FACTS[self].number

    @property
    def title(self) -> str:
        return _FACTS[self].title

    @property
    def default_metrics(self) -> tuple[str, ...]:
        return _FACTS[self].default_metrics

    @property
    def unwraps(self) -> bool:
        return _FACTS[self].unwraps

    @property
    def study_noise_deg(self) -> dict[str, float]:
        """The study's noise figures for this experiment (empty where it reported none)."""
        return dict(_FACTS[self].study_noise_deg)

    @property
    def study_words(self) -> dict[str, str]:
        """The study's findings in words (empty where it gave only figures)."""
        return dict(_FACTS[self].study_words)

    @property
    def steps_between_holds(self) -> bool:
        """The board moves between holds at reference angles: a response time can be scored."""
        return _FACTS[self].steps_between_holds

    @classmethod
    def parse(cls, text: str) -> Experiment:
        """The experiment named by text; one sentence naming the choices otherwise."""
        try:
            return cls(text)
        except ValueError:
            raise ConfigError(
                f"Unknown experiment {text!r}; choose one of {', '.join(e.value for e in cls)}."
            ) from None

    @classmethod
    def numbered(cls, number: int | None) -> Experiment:
        """The study's experiment with this number; a free recording for None."""
        for experiment in cls:
            if experiment.number == number:
                return experiment
        raise ConfigError(f"The study has no experiment {number}; it has 1 to 5.")

    @classmethod
    def study(cls) -> tuple[Experiment, ...]:
        """The study's five experiments, in its order."""
        return tuple(e for e in cls if e.number is not None)


_FACTS = {
    Experiment.STATIC: _Facts(
        1,
        "Experiment 1 — static, short",
        ("noise",),
        study_noise_deg={"acc": 0.192, "gyro": 0.136, "kalman": 0.075},
    ),
    Experiment.LONG: _Facts(
        2,
        "Experiment 2 — static, long",
        ("noise", "drift"),
        study_noise_deg={"acc": 0.172, "gyro": 0.217, "kalman": 0.063},
    ),
    # Noise over the whole series would mix in the moves; each hold's std (noise while holding)
    # is part of the accuracy result.
    Experiment.ANGLES: _Facts(
        3,
        "Experiment 3 — fixed angles",
        ("accuracy", "axis"),
        steps_between_holds=True,
        # §5.3.2: "the Kalman data drifts further away from the actual data as the angle
        # increases" (0° to 60°), explained by its re-calibrating at each angle
        study_words={"error_trend": "grows with the angle"},
    ),
    Experiment.STEPS: _Facts(
        4,
        "Experiment 4 — steps between fixed angles",
        ("steps", "accuracy", "axis"),
        steps_between_holds=True,
        # §6.4.2: "at every sudden jolt the Kalman's line needs time to recover"
        study_words={"recovery": "needs time to recover"},
    ),
    Experiment.WHEEL: _Facts(
        5,
        "Experiment 5 — rotating wheel",
        ("periodic", "axis"),
        unwraps=True,
        # §5.5: the accelerometer's angle "resembles a sine wave", the Kalman filter smooths it
        # "into almost a perfect sinusoidal curve"; a gyro axis perpendicular to the board
        # "produced little or no change"
        study_words={
            "acc_sine": "resembles a sine wave",
            "kalman_sine": "almost a perfect sinusoid",
            "acc_spikes": "many spikes, smoothed out",
            "gyro_blind": "little or no change",
        },
    ),
    Experiment.FREE: _Facts(None, "Free recording", ("axis",)),
}
