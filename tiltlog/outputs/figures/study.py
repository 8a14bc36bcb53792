"""`tiltlog plot`: the study's figure of one recording or of the trials of one experiment.

The output is checked before any work (its suffix, the folder, an existing file, one of the
inputs), the kind follows the recordings' experiment unless asked for, every recording is
replayed with the default filter (tiltlog.outputs.figures.trials), and the figure is drawn by
the kind's module and written whole (tiltlog.outputs.figures.canvas).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from tiltlog.errors import ConfigError
from tiltlog.experiments import Experiment
from tiltlog.outputs.figures import accuracy, noise, series, steps, wheel
from tiltlog.outputs.figures.canvas import check_figure_path, save
from tiltlog.outputs.figures.kinds import Kind, choose_kind
from tiltlog.outputs.figures.trials import PlotTrial, load_trials
from tiltlog.recording.reader import open_recording
from tiltlog.recording.session import Session

FIGURES: dict[Kind, Callable[[Sequence[PlotTrial]], object]] = {
    Kind.SERIES: series.figure,
    Kind.NOISE: noise.figure,
    Kind.ACCURACY: accuracy.figure,
    Kind.STEPS: steps.figure,
    Kind.WHEEL: wheel.figure,
}


@dataclass(frozen=True, kw_only=True)
class PlotRequest:
    files: tuple[Path, ...]
    output: Path | None = None  # None: default_output()
    kind: Kind | None = None  # None: the recordings' experiment's
    force: bool = False


@dataclass(frozen=True)
class PlotRun:
    path: Path
    kind: Kind
    files: tuple[Path, ...]
    warnings: tuple[str, ...]  # the replay's, one sentence each (a damaged file, …)

    def summary(self) -> str:
        what = self.files[0].name if len(self.files) == 1 else f"{len(self.files)} recordings"
        return f"Wrote the {self.kind} figure of {what} to {self.path}"


def default_output(files: Sequence[Path], kind: Kind) -> Path:
    """Beside the first recording: `<stem>-<kind>.png`, `<stem>-trials-<kind>.png` for
    several (one recording's own figure keeps its name)."""
    first = Path(files[0])
    middle = "-trials" if len(files) > 1 else ""
    return first.with_name(f"{first.stem}{middle}-{kind}.png")


def build_figure(trials: Sequence[PlotTrial], kind: Kind):
    """The matplotlib Figure of `kind` for these trials (not saved)."""
    return FIGURES[kind](trials)


def plot_recordings(request: PlotRequest) -> PlotRun:
    files = tuple(Path(f) for f in request.files)
    if not files:
        raise ConfigError("Give at least one recording to plot.")
    if request.output is not None:  # before any work, even opening the recordings
        check_figure_path(request.output, force=request.force, inputs=files)
    recordings = [open_recording(path) for path in files]
    experiments = [_experiment(recording.session) for recording in recordings]
    kind = choose_kind(experiments, files, request.kind)
    output = request.output
    if output is None:
        output = check_figure_path(default_output(files, kind), force=request.force,
                                   inputs=files)  # fmt: skip
    trials = load_trials(recordings, kind)
    save(build_figure(trials, kind), output, force=request.force)
    warnings = tuple(w for trial in trials for w in _said_of(trial))
    return PlotRun(path=Path(output), kind=kind, files=files, warnings=warnings)


def _experiment(meta: dict[str, str]) -> Experiment:
    return Session.from_metadata(meta).experiment


def _said_of(trial: PlotTrial) -> list[str]:
    return [f"{trial.result.path.name}: {w}" for w in trial.result.warnings]
