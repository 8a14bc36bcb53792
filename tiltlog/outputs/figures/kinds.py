"""Which figure `tiltlog plot` draws: one kind per experiment of the study, and a plain series.

No matplotlib here: the command line imports this for its `--kind` choices.
"""

from __future__ import annotations

from collections.abc import Sequence
from enum import Enum
from pathlib import Path

from tiltlog.errors import ConfigError
from tiltlog.experiments import Experiment


class Kind(str, Enum):
    SERIES = "series"  # angle against time, any recording
    NOISE = "noise"  # Exp 1/2: the settled series and each estimate's histogram
    ACCURACY = "accuracy"  # Exp 3: each hold's error against its reference angle
    STEPS = "steps"  # Exp 4: the step responses, aligned at each step
    WHEEL = "wheel"  # Exp 5: angle against time and against the fitted rotation

    def __str__(self) -> str:
        return self.value

    @property
    def metrics(self) -> tuple[str, ...]:
        """The replay metrics the figure draws (replay adds truth where there is one); a
        series needs none, and asks for the cheapest, the axis check."""
        return _METRICS[self]


_METRICS = {
    Kind.SERIES: ("axis",),
    Kind.NOISE: ("noise",),
    Kind.ACCURACY: ("accuracy",),
    Kind.STEPS: ("steps",),
    Kind.WHEEL: ("periodic",),
}

_BY_EXPERIMENT = {
    Experiment.STATIC: Kind.NOISE,
    Experiment.LONG: Kind.NOISE,
    Experiment.ANGLES: Kind.ACCURACY,
    Experiment.STEPS: Kind.STEPS,
    Experiment.WHEEL: Kind.WHEEL,
    Experiment.FREE: Kind.SERIES,
}


def kind_for(experiment: Experiment) -> Kind:
    """The figure the study drew for this experiment (a free recording: the series)."""
    return _BY_EXPERIMENT[experiment]


def choose_kind(
    experiments: Sequence[Experiment], files: Sequence[Path], requested: Kind | None = None
) -> Kind:
    """`requested`, else the experiment's kind; recordings of several experiments need one."""
    if requested is not None:
        return requested
    found = list(dict.fromkeys(experiments))
    if len(found) > 1:
        first = {e: f for f, e in reversed(list(zip(files, experiments)))}
        named = ", ".join(f"{first[e].name} is {e}" for e in found)
        raise ConfigError(
            f"These recordings are of different experiments ({named}), so they are not trials "
            "of one; plot them separately, or choose one figure for all with --kind."
        )
    return kind_for(found[0])
