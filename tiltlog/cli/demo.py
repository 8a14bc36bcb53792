"""`tiltlog demo`: the study's five experiments, three trials each, on the simulated device.

Each trial is recorded through the same path as a real board (sim:// port → decoder →
recorder), replayed with the default filter, and summarised in the study's form beside the
study's own numbers. The folder it names keeps the recordings, a CSV of one trial (for R), a
replayed MCAP and a layout (for Foxglove), and the study's figure of each experiment, drawn
from its trials (tiltlog plot).

It runs on the simulator's ``study`` profile (the study's bench, its environment fitted to the
study's table) unless told ``--profile datasheet`` (the MPU6050 of its datasheet alone), and says
which on its first line. Its output is short: the closing table of all five experiments beside
the study's findings (tiltlog.outputs.study_summary), then its files; ``--verbose`` puts every
table replay makes, and the noise figures beside the study's, before it.

Exp 3 is replayed with the study's procedure as well (the filter restarted at each hold), so the
table shows the error against the angle both ways.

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
from tiltlog.outputs.study_findings import study_checks
from tiltlog.outputs.study_summary import summary_table
from tiltlog.recording.reader import open_recording
from tiltlog.replay import ReplayOptions, TrialResult, prepare, replay_recording
from tiltlog.sim.profiles import PROFILE_NAMES, PROFILE_SUMMARY

DEFAULT_FOLDER = Path("tiltlog-demo")
DEFAULT_PROFILE = "study"  # the demo's; the simulator's own default is datasheet


@dataclass(frozen=True)
class DemoResult:
    folder: Path
    results: tuple[TrialResult, ...]
    csv: Path
    replayed: Path
    layout: Path
    figures: tuple[Path, ...]  # one per experiment, of its trials
    profile: str = DEFAULT_PROFILE
    trials: int = 3

    def report(self, *, verbose: bool = False) -> str:
        """The profile line, (verbose: every table and the noise figures,) the closing table,
        the files."""
        lines = [profile_line(self.profile), ""]
        if verbose:
            lines += [format_results(self.results), "", study_comparison(self.results), ""]
        checks = study_checks(self.results)
        lines += [summary_table(checks, profile=self.profile, trials=self.trials), ""]
        lines.append(
            f"Recordings, {self.csv.name} (for R), {self.replayed.name} and {self.layout.name}"
        )
        lines.append("(for Foxglove: Layouts → Import from file…) are in")
        lines.append(f"{self.folder}/.")  # a line of its own: a folder's path can be long
        lines.append("Figures: " + ", ".join(p.name for p in self.figures) + ".")
        lines.append("Next: tiltlog info FILE · tiltlog replay FILE --q 1e-4:1e-2:9log ·")
        lines.append("      tiltlog tune FILE… --objective truth")
        return "\n".join(lines)


def profile_line(profile: str) -> str:
    """The output's first line: the profile, what it is, and the other one."""
    other = next(p for p in PROFILE_NAMES if p != profile)
    default = " (the default)" if other == DEFAULT_PROFILE else ""
    return f"Profile {profile}: {PROFILE_SUMMARY[profile]}; or --profile {other}{default}."


def replay_options(experiment: Experiment) -> ReplayOptions:
    """Exp 3 with the study's procedure as well (its filter restarted at each hold, beside the
    continuous one); every other experiment with replay's defaults."""
    return ReplayOptions(restart_at_holds=experiment == Experiment.ANGLES)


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
    profile: str = DEFAULT_PROFILE,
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
    if profile not in PROFILE_NAMES:
        choices = " or ".join(PROFILE_NAMES)
        raise ConfigError(f"--profile must be {choices}, not {profile!r}.")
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
                    # A different seed per trial, as three real trials differ; the trial
                    # number places it in the study profile's session (trials back to back
                    # after power-on). A trial cut short raises Stopped and is not kept.
                    simulate_to_file(
                        experiment.value,
                        path,
                        options={"seed": str(trial), "profile": profile, "trial": str(trial)},
                        force=True,
                        trial=trial,
                        note="tiltlog demo",
                    )
                    inputs = prepare(open_recording(path))
                    replayed = replay_recording(inputs, replay_options(experiment))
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
    return DemoResult(
        folder, tuple(results), csv, replayed_path, layout, tuple(figures), profile, trials
    )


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
