"""`tiltlog replay` end to end: files in, report and optional MCAP / CSV out.

The CLI parses options into a ReplayRequest and calls run_replay(); everything here is
library code usable from scripts and tests.
"""

from __future__ import annotations

import json
import sys
from contextlib import ExitStack
from dataclasses import dataclass, replace
from pathlib import Path

from tiltlog.errors import ConfigError, OutputError
from tiltlog.files import check_output_path
from tiltlog.outputs.csv_writer import write_series_csv
from tiltlog.outputs.output_size import check_output_sizes
from tiltlog.outputs.progress import Report, bars, chain
from tiltlog.outputs.replay_mcap import (
    CONFIG_DECIMALS,
    ReplayMcap,
    config_table,
    configs_path,
    planned_topics,
    series_columns,
    series_decimals,
)
from tiltlog.outputs.report import format_results, results_json
from tiltlog.outputs.series_spool import SeriesSpool
from tiltlog.recording.reader import open_recording
from tiltlog.replay import (
    ReplayOptions,
    TrialResult,
    kalman_configs,
    kalman_labels,
    prepare,
    replay_recording,
    unwraps,
)


@dataclass(frozen=True, kw_only=True)
class ReplayRequest:
    files: tuple[Path, ...]
    options: ReplayOptions
    mcap_out: Path | None = None
    csv_out: Path | None = None
    force: bool = False
    jobs: int = 1  # files replayed at once, each in a process of its own

    def __post_init__(self) -> None:
        if self.jobs < 1:
            raise ConfigError(f"--jobs must be 1 or more, not {self.jobs}.")


@dataclass(frozen=True)
class FileTargets:
    """Where one file's outputs go (None: not written)."""

    mcap: Path | None = None
    csv: Path | None = None
    configs: Path | None = None  # the CSV's configuration table

    def paths(self) -> list[Path]:
        return [p for p in (self.mcap, self.csv, self.configs) if p is not None]


@dataclass(frozen=True)
class ReplayRun:
    results: tuple[TrialResult, ...]
    written: tuple[Path, ...]

    def report(self, as_json: bool) -> str:
        if as_json:
            return json.dumps(results_json(self.results), indent=2)
        text = format_results(self.results)
        if self.written:
            text += "\n\nWrote " + ", ".join(str(p) for p in self.written)
        return text


def _targets(out: Path | None, files: tuple[Path, ...], suffix: str, force: bool) -> list:
    """One output per input: `out` itself for one file, `out/<stem>-replay<suffix>` for several."""
    if out is None:
        return [None] * len(files)
    if len(files) == 1 and not out.is_dir():
        targets = [out]
    else:
        if not out.is_dir():
            raise OutputError(
                f"With several recordings, {out} must be an existing folder to write one "
                f"{suffix} file per recording into."
            )
        targets = [out / f"{f.stem}-replay{suffix}" for f in files]
    return [check_output_path(target, force=force, inputs=files) for target in targets]


def _of_file(report: Report, path: Path) -> Report:
    """report with each stage named "FILE: stage"."""
    return lambda stage, done, total: report(f"{path.name}: {stage}", done, total)


def run_replay(
    request: ReplayRequest, *, show_progress: bool | None = None, progress: Report | None = None
) -> ReplayRun:
    """Replays each file; a bar on stderr (default: when it is a terminal) shows the stages of
    the file being replayed and, for several, how many are done. ``progress(stage, done,
    total)`` hears the same stages, each named "FILE: stage" (tiltlog.replay's, then loading
    and writing)."""
    if not request.files:
        raise ConfigError("Give at least one recording to replay.")
    mcaps = _targets(request.mcap_out, request.files, ".mcap", request.force)
    csvs = _targets(request.csv_out, request.files, ".csv", request.force)
    # beside each CSV, which configuration each replay_* column is (checked before any work)
    configs = [
        None if c is None else check_output_path(configs_path(c), force=request.force,
                                                 inputs=request.files)
        for c in csvs
    ]  # fmt: skip
    targets = [FileTargets(m, c, t) for m, c, t in zip(mcaps, csvs, configs)]
    show = sys.stderr.isatty() if show_progress is None else show_progress
    if request.jobs > 1 and len(request.files) > 1:
        results = _in_processes(request, targets, show)
    else:
        results = []
        with bars(enabled=show) as shown:
            several = len(request.files) > 1
            files = shown.add("replaying", total=len(request.files)) if several else None
            stages = chain(shown.add(), progress)
            # with nobody listening, the engine runs exactly as it does without a callback
            listening = show or progress is not None
            for path, target in zip(request.files, targets):
                report = _of_file(stages, path)
                results.append(replay_file(path, request, target, report=report if listening
                                           else None))  # fmt: skip
                if files is not None:
                    files.advance()
    written = [p for target in targets for p in target.paths()]
    return ReplayRun(tuple(results), tuple(written))


def replay_file(
    path: Path, request: ReplayRequest, target: FileTargets = FileTargets(), *, report=None
) -> TrialResult:
    """One recording replayed with the request's options, its outputs written to ``target``:
    the per-file step of run_replay. Files are independent, so this is what a process pool
    (``--jobs``) or a cluster engine maps over a lab's recordings (docs/replay.md, "Scale")."""
    quiet = report is None
    report = report or _silent
    # loading (the reader's and prepare's) is one step: its amount is known only after
    report("loading", 0, None)
    recording = open_recording(path)
    inputs = prepare(recording)
    report("loading", 1, 1)
    return _replay_file(recording, inputs, request, target.mcap, target.csv, target.configs,
                        report, not quiet)  # fmt: skip


def _silent(_stage, _done, _total) -> None:
    pass


def _in_processes(request: ReplayRequest, targets: list[FileTargets], show: bool) -> list:
    """The files replayed ``request.jobs`` at a time, each in a process of its own; a bar counts
    the files done. Each result comes back without its series (they stay in the process that
    computed them: the report needs only the figures)."""
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from multiprocessing import get_context

    results: list = [None] * len(request.files)
    workers = min(request.jobs, len(request.files))
    with bars(enabled=show) as shown:
        files = shown.add("replaying", total=len(request.files))
        # spawn: a fresh interpreter, whatever threads this process has started
        with ProcessPoolExecutor(workers, mp_context=get_context("spawn")) as pool:
            futures = {
                pool.submit(_replay_without_series, path, request, target): k
                for k, (path, target) in enumerate(zip(request.files, targets))
            }
            for future in as_completed(futures):
                results[futures[future]] = future.result()
                files.advance()
    return results


def _replay_without_series(path: Path, request: ReplayRequest, target: FileTargets):
    result = replay_file(path, request, target)
    return replace(result, estimates={}, bias_series={})


def _replay_file(recording, inputs, request, mcap_out, csv_out, configs_out, report,
                 listening: bool) -> TrialResult:  # fmt: skip
    """One file's replay, its series streamed into the MCAP and the CSV as each block of the
    sweep is done (tiltlog.replay's SeriesSink), so a sweep of any size holds one block."""
    options = request.options
    labels = kalman_labels(options)
    topics = planned_topics(labels, kalman_configs(options), "complementary" in options.filters)
    check_output_sizes(inputs, recording, topics, mcap_out, csv_out, force=request.force)
    with ExitStack() as stack:
        spool = None
        if csv_out is not None:
            spool = stack.enter_context(SeriesSpool(csv_out.parent, labels, len(inputs.t)))
        mcap = None
        if mcap_out is not None:  # the recording is copied first, the series as they come
            report("copying to MCAP", 0, None)
            mcap = stack.enter_context(
                ReplayMcap(recording, mcap_out, topics=topics, t=inputs.t, force=request.force)
            )
            report("copying to MCAP", 1, 1)
        sinks = [sink.add_block for sink in (mcap, spool) if sink is not None]
        result = replay_recording(
            inputs,
            options,
            progress=report if listening else None,
            series=_fan_out(sinks) if sinks else None,
            with_bias=mcap is not None,
        )
        if mcap is not None:
            report("writing MCAP", 0, None)
            for name, (_topic, filter_name, _config) in topics.items():
                if filter_name != "kalman":
                    mcap.add_series(name, result.estimates[name])
            mcap.close()  # finished and renamed into place before the CSV is written
            report("writing MCAP", 1, 1)
        if spool is not None:
            report("writing CSV", 0, None)
            unwrapped = unwraps(inputs, options)
            write_series_csv(
                csv_out,
                series_columns(result, inputs, unwrapped=unwrapped, kalman=spool.columns()),
                decimals=series_decimals(),
                force=request.force,
                inputs=request.files,
            )
            write_series_csv(
                configs_out,
                config_table(result, options, unwrapped=unwrapped),
                decimals=CONFIG_DECIMALS,
                force=request.force,
                inputs=request.files,
            )
            report("writing CSV", 1, 1)
    return result


def _fan_out(sinks):
    def series(labels, angle, bias) -> None:
        for sink in sinks:
            sink(labels, angle, bias)

    return series
