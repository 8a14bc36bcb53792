"""`tiltlog replay` end to end: files in, report and optional MCAP / CSV out.

The CLI parses options into a ReplayRequest and calls run_replay(); everything here is
library code usable from scripts and tests.
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass
from pathlib import Path

from tiltlog.errors import ConfigError, OutputError
from tiltlog.files import check_output_path
from tiltlog.outputs.csv_writer import write_series_csv
from tiltlog.outputs.progress import Report, bars, chain
from tiltlog.outputs.replay_mcap import (
    CONFIG_DECIMALS,
    config_table,
    configs_path,
    series_columns,
    series_decimals,
    write_replay_mcap,
)
from tiltlog.outputs.report import format_results, results_json
from tiltlog.recording.reader import open_recording
from tiltlog.replay import ReplayOptions, TrialResult, prepare, replay_recording, unwraps


@dataclass(frozen=True, kw_only=True)
class ReplayRequest:
    files: tuple[Path, ...]
    options: ReplayOptions
    mcap_out: Path | None = None
    csv_out: Path | None = None
    force: bool = False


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
    results, written = [], []
    show = sys.stderr.isatty() if show_progress is None else show_progress
    with bars(enabled=show) as shown:
        several = len(request.files) > 1
        files = shown.add("replaying", total=len(request.files)) if several else None
        stages = chain(shown.add(), progress)
        # with nobody listening, the engine runs exactly as it does without a callback
        listening = show or progress is not None
        for path, mcap_out, csv_out, configs_out in zip(request.files, mcaps, csvs, configs):
            report = _of_file(stages, path)
            # loading (the reader's and prepare's) is one step: its amount is known only after
            report("loading", 0, None)
            recording = open_recording(path)
            inputs = prepare(recording)
            report("loading", 1, 1)
            result = replay_recording(
                inputs, request.options, progress=report if listening else None
            )
            results.append(result)
            if mcap_out is not None:
                report("writing MCAP", 0, None)
                write_replay_mcap(recording, result, mcap_out, force=request.force)
                report("writing MCAP", 1, 1)
                written.append(mcap_out)
            if csv_out is not None:
                report("writing CSV", 0, None)
                unwrapped = unwraps(inputs, request.options)
                write_series_csv(
                    csv_out,
                    series_columns(result, inputs, unwrapped=unwrapped),
                    decimals=series_decimals(),
                    force=request.force,
                    inputs=request.files,
                )
                write_series_csv(
                    configs_out,
                    config_table(result, request.options, unwrapped=unwrapped),
                    decimals=CONFIG_DECIMALS,
                    force=request.force,
                    inputs=request.files,
                )
                report("writing CSV", 1, 1)
                written += [csv_out, configs_out]
            if files is not None:
                files.advance()
    return ReplayRun(tuple(results), tuple(written))
