"""`tiltlog demo`: the study's five experiments, three trials each, on the simulated device.

Each trial is recorded through the same path as a real board (sim:// port → decoder →
recorder), replayed with the default filter, and summarised in the study's form beside the
study's own numbers. The folder it names keeps the recordings, a CSV of one trial (for R), a
replayed MCAP and a layout (for Foxglove), and the study's figure of each experiment, drawn
from its trials (tiltlog plot).

Every trial counts whole or not at all: a recording cut short by Ctrl-C or SIGTERM is not kept
(tiltlog.cli.simulate), and the demo stops there, saying so, rather than compare a part of a
trial with the study.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

from tiltlog.errors import ConfigError, OutputError, Stopped, Terminated
from tiltlog.experiments import Experiment
from tiltlog.outputs.progress import progress
from tiltlog.outputs.report import format_results
from tiltlog.recording.reader import open_recording
from tiltlog.replay import ReplayOptions, TrialResult, prepare, replay_recording

DEFAULT_FOLDER = Path("tiltlog-demo")


@dataclass(frozen=True)
class DemoResult:
    folder: Path
    results: tuple[TrialResult, ...]
    csv: Path
    replayed: Path
    layout: Path
    figures: tuple[Path, ...]  # one per experiment, of its trials

    def report(self) -> str:
        lines = [format_results(self.results), "", study_comparison(self.results), ""]
        lines.append(
            f"Recordings, {self.csv.name} (for R), {self.replayed.name} and "
            f"{self.layout.name} (for Foxglove: Layouts → Import from file…) are in "
            f"{self.folder}/."
        )
        lines.append("Figures: " + ", ".join(p.name for p in self.figures) + ".")
        lines.append(
            "Next: tiltlog info FILE · tiltlog replay FILE --q 1e-4:1e-2:9log · "
            "tiltlog tune FILE… --objective truth"
        )
        return "\n".join(lines)


def study_comparison(results: tuple[TrialResult, ...]) -> str:
    """The study's reported noise figures beside ours (mean of three trials each)."""
    rows = [
        "The study's noise figures (std, degrees, mean of 3 trials) beside tiltlog's simulation:",
        f"  {'':<32}{'acc':>8}{'gyro':>8}{'kalman':>8}",
    ]
    for experiment in Experiment.study():
        study = experiment.study_noise_deg
        trials = [r for r in results if r.experiment == experiment]
        if not trials or not study:
            continue
        title = experiment.title.replace("Experiment", "Exp").replace(" —", "")
        rows.append(
            f"  {title + ' (study)':<32}"
            + "".join(f"{study[k]:8.3f}" for k in ("acc", "gyro", "kalman"))
        )
        ours = [
            sum(r.metrics["noise"][k].std_iqr for r in trials) / len(trials)
            for k in ("acc", "gyro", "kalman")
        ]
        rows.append(f"  {title + ' (tiltlog)':<32}" + "".join(f"{v:8.3f}" for v in ours))
    return "\n".join(rows)


def run_demo(
    folder: Path = DEFAULT_FOLDER,
    *,
    trials: int = 3,
    force: bool = False,
    show_progress: bool | None = None,
) -> DemoResult:
    from tiltlog.cli.simulate import simulate_to_file
    from tiltlog.files import atomic_output
    from tiltlog.outputs.export import ExportOptions, export_csv
    from tiltlog.outputs.figures.study import PlotRequest, plot_recordings
    from tiltlog.outputs.foxglove_layout import layout_json
    from tiltlog.outputs.replay_mcap import write_replay_mcap

    if trials < 1:
        raise ConfigError(f"--trials must be 1 or more, not {trials}.")
    folder = Path(folder)
    _make_folder(folder, force=force)
    show = sys.stderr.isatty() if show_progress is None else show_progress
    total = len(Experiment.study()) * trials
    results: list[TrialResult] = []
    try:
        with progress("demo: simulate, record, replay", total=total, enabled=show) as step:
            for experiment in Experiment.study():
                for trial in range(1, trials + 1):
                    path = folder / f"{experiment}-trial{trial}.mcap"
                    # A different seed per trial, as three real trials differ. A trial cut
                    # short raises Stopped and is not kept.
                    simulate_to_file(
                        experiment.value,
                        path,
                        options={"seed": str(trial)},
                        force=True,
                        trial=trial,
                        note="tiltlog demo",
                    )
                    replayed = replay_recording(prepare(open_recording(path)), ReplayOptions())
                    results.append(replayed)
                    step()
        csv = folder / "static-trial1.csv"
        export_csv(folder / "static-trial1.mcap", csv, options=ExportOptions(force=True))
        replayed_path = folder / "wheel-trial1-replay.mcap"
        wheel = next(r for r in results if r.experiment == Experiment.WHEEL and r.trial == 1)
        recording = open_recording(folder / "wheel-trial1.mcap")
        write_replay_mcap(recording, wheel, replayed_path, force=True)
        layout = folder / "tiltlog-layout.json"
        with atomic_output(layout, force=True) as out:
            out.write(layout_json().encode())
        figures = []
        with progress("demo: figures", total=len(Experiment.study()), enabled=show) as step:
            for experiment in Experiment.study():
                files = tuple(folder / f"{experiment}-trial{t}.mcap" for t in range(1, trials + 1))
                request = PlotRequest(files=files, output=folder / f"{experiment}.png", force=True)
                figures.append(plot_recordings(request).path)
                step()
    except (Stopped, KeyboardInterrupt, Terminated) as err:
        raise Stopped(
            Stopped.signal_of(err),
            f"the demo's table was not made: {len(results)} of {total} trials were recorded "
            f"and replayed whole (their recordings are in {folder}/; none cut short was kept).",
        ) from None
    except OSError as err:  # the folder, its files: anything else is a TiltlogError already
        raise OutputError(
            f"The demo cannot write in {folder} ({err.strerror or err}); give --folder a "
            "folder you can write to."
        ) from err
    return DemoResult(folder, tuple(results), csv, replayed_path, layout, tuple(figures))


def _make_folder(folder: Path, *, force: bool) -> None:
    """The demo's folder, made if missing: an OutputError if it holds files (without --force)
    or cannot be made or read."""
    try:
        if folder.exists() and any(folder.iterdir()) and not force:
            raise OutputError(
                f"{folder} already holds files; choose another folder or add --force to "
                "overwrite the demo's files there."
            )
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise OutputError(
            f"The demo cannot make its folder {folder} ({err.strerror or err}); run it where "
            "you can write, or give --folder a folder you can write to."
        ) from err
