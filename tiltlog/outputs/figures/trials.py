"""The recordings a figure draws, replayed: every number in a figure is the replay's own.

Each recording is replayed once, with replay's default Kalman configuration (the Arduino
library's, which the firmware also starts with; the board's own filter is drawn too) and the
metrics the figure shows (tiltlog.outputs.figures.kinds); a figure only draws what that replay
and the metrics computed.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from tiltlog.errors import ReplayError
from tiltlog.outputs.figures.kinds import Kind
from tiltlog.outputs.report import trial_labels
from tiltlog.recording.reader import Marker, Recording
from tiltlog.replay import (
    ReplayInputs,
    ReplayOptions,
    TrialResult,
    noise_windows,
    prepare,
    replay_recording,
    unwraps,
)


@dataclass(frozen=True)
class PlotTrial:
    """One recording as a figure sees it: the replay's inputs and result, and its markers."""

    inputs: ReplayInputs
    result: TrialResult
    markers: tuple[Marker, ...]
    name: str  # as the replay tables name it: "trial 2", or the file where trial numbers repeat
    unwrapped: bool  # the estimates were made continuous (the wheel): they pass ±180°

    @property
    def title(self) -> str:
        file = self.result.path.name
        return self.name if self.name == file else f"{self.name} ({file})"

    @property
    def t(self) -> np.ndarray:
        return self.result.t

    @property
    def end_s(self) -> float:
        return float(self.t[-1]) if len(self.t) else 0.0

    def noise_windows(self) -> dict[str, np.ndarray]:
        """The samples each estimate's noise counts: replay's own windows (after each
        filter's start-up, in each boot)."""
        result = self.result
        kalman = dict(zip(result.labels, result.configs))
        windows, _text, _warnings = noise_windows(self.inputs, kalman, result.estimates)
        return {name: window.mask() for name, window in windows.items()}


def replay_options(kind: Kind) -> ReplayOptions:
    """The default filter and the metrics the figure draws; the wheel's angles made
    continuous whatever the recording's experiment (its fit needs them so)."""
    return ReplayOptions(metrics=kind.metrics, unwrap=True if kind is Kind.WHEEL else None)


def load_trials(recordings: Sequence[Recording], kind: Kind) -> tuple[PlotTrial, ...]:
    """Each recording replayed for the figure of `kind`, named as the replay tables name it."""
    options = replay_options(kind)
    loaded = []
    for recording in recordings:
        inputs = prepare(recording)
        try:
            result = replay_recording(inputs, options)
        except ReplayError as err:
            raise ReplayError(_for_plot(str(err))) from err
        loaded.append((inputs, result, tuple(recording.load_markers())))
    names = trial_labels([result for _, result, _ in loaded])
    return tuple(
        PlotTrial(
            inputs=inputs,
            result=result,
            markers=markers,
            name=name,
            unwrapped=unwraps(inputs, options),
        )  # fmt: skip
        for (inputs, result, markers), name in zip(loaded, names)
    )


# A metric that cannot be computed says how to leave it out of a replay (--metrics); plot has
# no --metrics, its way out is another figure.
_LEAVE_OUT = re.compile(r"(;|, or) leave \w+ out with --metrics[^.]*\.$")


def _for_plot(sentence: str) -> str:
    return _LEAVE_OUT.sub(r"\1 draw another figure with --kind (series draws any recording).",
                          sentence)  # fmt: skip
