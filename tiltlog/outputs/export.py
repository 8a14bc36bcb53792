"""`tiltlog export FILE --csv OUT`: a recording as one table, one row per sample, for R.

Every value is derived from the lossless `/imu/frames` samples (the raw counts and, per boot, the
board's scale factors and calibrated bias), never from the rounded JSON topics, by the functions the
recorder uses for /tilt (tiltlog.wire.units): the gyro-integrated angle restarts at each board
boot there and here alike, so the two agree to the 9 significant digits /tilt stores (the
tests check every row).

Columns (docs/export.md), time first; the groups `--topics` selects are marked:

    time_s                                        device seconds since the first sample
    accel_{x,y,z}_g gyro_{x,y,z}_dps temperature_c   imu
    angle_acc_deg angle_gyro_deg angle_board_kalman_deg gyro_rate_dps   tilt
    truth_angle_deg truth_rate_dps                 truth (simulated recordings)
    reference_angle_deg marker                     markers
    raw_ax … raw_gz t_us                           imu (the counts as the MPU6050 sent them)
    seq boot                                       always: which frame, which board boot

On a terminal (the CLI's show_progress) a bar on stderr shows the stages, in rows: reading the
recording, then writing its rows.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tiltlog.errors import ExportError
from tiltlog.files import check_output_path
from tiltlog.firmware import binary_protocol as bp
from tiltlog.metrics.references import nearest_samples, recording_holds
from tiltlog.outputs.csv_writer import write_series_csv
from tiltlog.outputs.progress import Report, bars, chain
from tiltlog.recording import layout
from tiltlog.recording.reader import Recording, open_recording
from tiltlog.wire import units

RAW_NAMES = tuple(f"raw_{name}" for name in bp.RAW_FIELDS)
IMU_COLUMNS = (
    "accel_x_g", "accel_y_g", "accel_z_g", "gyro_x_dps", "gyro_y_dps", "gyro_z_dps",
    "temperature_c",
)  # fmt: skip

# Column groups, in output order, and the recording topics that name them.
GROUPS = ("imu", "tilt", "truth", "markers")
_TOPIC_GROUPS = {
    layout.IMU.topic: "imu",
    layout.TILT.topic: "tilt",
    layout.TRUTH.topic: "truth",
    layout.MARKERS.topic: "markers",
}

# Decimals written per column: time to the nanosecond; values computed in float64 from the raw
# counts to 1e-9 (far below one count: 6e-5 g, 0.008 °/s); float32 values (the board's angle,
# the simulator's truth) to 1e-6, all a float32 near 100° resolves.
_DECIMALS = {
    "time_s": 9,
    "temperature_c": 6,
    "angle_board_kalman_deg": 6,
    "truth_angle_deg": 6,
    "truth_rate_dps": 6,
    "reference_angle_deg": 6,
}


@dataclass(frozen=True, kw_only=True)
class ExportOptions:
    """What to export. topics: group names or topic names (None: every group with data)."""

    topics: tuple[str, ...] | None = None
    start_s: float | None = None  # device seconds since the first sample, inclusive
    end_s: float | None = None  # inclusive
    force: bool = False  # overwrite an existing output file


@dataclass(frozen=True)
class ExportResult:
    path: Path
    rows: int
    columns: tuple[str, ...]
    problems: tuple[str, ...] = ()  # what the recording lost to damage (one sentence each)


def export_csv(
    source: Path | str,
    out: Path | str,
    *,
    options: ExportOptions = ExportOptions(),
    show_progress: bool = False,
    progress: Report | None = None,
) -> ExportResult:
    """Writes the recording at source as one CSV table at out (see the module docstring).

    show_progress draws a bar on stderr; ``progress(stage, done, total)`` hears the same
    stages: "reading" (then the rows are known) and "writing" its rows."""
    # Check the output first: a wrong path should not cost reading an hour of samples.
    out = check_output_path(out, force=options.force, inputs=[source])
    with bars(enabled=show_progress) as shown:
        report = chain(shown.add(f"exporting {Path(source).name}:"), progress)
        # the reader does not say how far it has got: reading is one step, its amount unknown
        # until it ends; writing moves with each chunk of rows written
        report("reading", 0, None)
        recording = open_recording(source)
        columns = export_columns(recording, options=options)
        count = len(next(iter(columns.values())))
        report("reading", count, count)
        report("writing", 0, count)
        rows = write_series_csv(
            out,
            columns,
            decimals=column_decimals(),
            force=options.force,
            inputs=[source],
            rows_written=lambda done, total: report("writing", done, total),
        )
        report("writing", rows, rows)
    return ExportResult(out, rows, tuple(columns), tuple(recording.problems()))


def column_decimals() -> dict[str, int]:
    """Decimals per column name, for write_series_csv (others: csv_out.DEFAULT_DECIMALS)."""
    return dict(_DECIMALS)


def build_table(recording: Recording, *, options: ExportOptions = ExportOptions()):
    """The export as a pandas DataFrame (pandas is imported only here: export_csv does not
    need it, and importing it costs half a second)."""
    import pandas as pd

    return pd.DataFrame(export_columns(recording, options=options))


def export_columns(
    recording: Recording, *, options: ExportOptions = ExportOptions()
) -> dict[str, np.ndarray]:
    """One row per sample of the chosen time range, columns of the chosen groups, in order."""
    samples = recording.load_samples()  # first: a foreign MCAP is told it has no samples
    spans = recording.device_spans(samples)  # each boot with its own calibration
    truth = recording.load_truth()
    markers = recording.load_markers()
    nothing = np.full(len(samples), np.nan)
    truth_angle, truth_rate = (
        truth.aligned_to(samples.device_time_ns) if truth is not None else (nothing, nothing)
    )
    holds = recording_holds(samples.time_s, truth_angle if truth is not None else None, markers)
    groups = _resolve_groups(
        options.topics,
        has_data={"truth": truth is not None, "markers": bool(markers or holds)},
    )
    time_ns = samples.device_time_ns
    time_s = samples.time_s
    lo, hi = _row_range(time_s, options.start_s, options.end_s, recording)
    raw = samples.raw
    cols: dict[str, np.ndarray] = {"time_s": time_s}
    if "imu" in groups:
        block = np.hstack(
            [
                units.per_span(units.accel_g, raw, spans),
                units.per_span(units.gyro_dps, raw, spans),
                units.temperature_c(raw)[:, None],
            ]
        )
        cols.update(zip(IMU_COLUMNS, block.T, strict=True))
    if "tilt" in groups:
        acc = units.per_span(units.acc_angle_deg, raw, spans)
        rate = units.per_span(units.tilt_rate_dps, raw, spans)
        cols["angle_acc_deg"] = acc
        cols["angle_gyro_deg"] = units.gyro_angle_deg(time_ns, samples.boot, acc, rate)
        cols["angle_board_kalman_deg"] = samples.board_angle.astype(np.float64)
        cols["gyro_rate_dps"] = rate
    if "truth" in groups:
        cols["truth_angle_deg"], cols["truth_rate_dps"] = truth_angle, truth_rate
    if "markers" in groups:
        cols["reference_angle_deg"] = _reference_column(time_s, holds)
        cols["marker"] = _marker_column(time_s, markers)
    if "imu" in groups:
        cols.update(zip(RAW_NAMES, raw.T, strict=True))
        cols["t_us"] = samples.t_us
    cols["seq"] = samples.seq
    cols["boot"] = samples.boot
    return {name: values[lo:hi] for name, values in cols.items()}


def _resolve_groups(topics: tuple[str, ...] | None, *, has_data: dict[str, bool]) -> set[str]:
    """Group names from --topics; by default every group the recording has data for."""
    if topics is None:
        return {g for g in GROUPS if has_data.get(g, True)}
    chosen = set()
    for name in topics:
        key = name.strip()
        group = _TOPIC_GROUPS.get(key, key if key in GROUPS else None)
        if group is None:
            valid = ", ".join(f"{t} ({g})" for t, g in _TOPIC_GROUPS.items())
            raise ExportError(f"Unknown topic {name!r} for export; choose from {valid}.")
        chosen.add(group)
    if not chosen:
        raise ExportError(f"No topics given; choose from {', '.join(_TOPIC_GROUPS)}.")
    return chosen


def _row_range(
    time_s: np.ndarray, start: float | None, end: float | None, recording: Recording
) -> tuple[int, int]:
    """Rows with start <= time_s <= end, after checking the range lies within the recording."""
    duration = float(time_s[-1])
    where = f"{recording.path} lasts {duration:.3f} s"
    for label, value in (("start", start), ("end", end)):
        if value is not None and not np.isfinite(value):
            raise ExportError(f"The {label} time must be a number of seconds, not {value}.")
    if start is not None and not 0 <= start <= duration:
        raise ExportError(f"The start time {start:g} s is outside the recording: {where}.")
    if end is not None and not 0 <= end <= duration:
        raise ExportError(f"The end time {end:g} s is outside the recording: {where}.")
    if start is not None and end is not None and not start < end:
        raise ExportError(f"The start time {start:g} s must be before the end time {end:g} s.")
    lo = 0 if start is None else int(np.searchsorted(time_s, start, side="left"))
    hi = len(time_s) if end is None else int(np.searchsorted(time_s, end, side="right"))
    if hi <= lo:
        raise ExportError(f"There are no samples between {start:g} s and {end:g} s ({where}).")
    return lo, hi


def _marker_column(time_s: np.ndarray, markers) -> np.ndarray:
    """Each marker's label on the sample nearest its time (labels sharing a row joined by ;)."""
    out = np.full(len(time_s), None, dtype=object)
    if markers:
        rows = nearest_samples(time_s, np.array([m.device_time_s for m in markers]))
        for row, marker in zip(rows, markers, strict=True):
            out[row] = marker.label if out[row] is None else f"{out[row]}; {marker.label}"
    return out


def _reference_column(time_s: np.ndarray, holds) -> np.ndarray:
    """The reference angle in force at each sample, NA where none: the holds replay's metrics
    use (tiltlog.metrics.references — reference markers, else a simulation's truth), in time
    order, so a later hold wins a shared sample."""
    ref = np.full(len(time_s), np.nan)
    for hold in holds:
        ref[(time_s >= hold.start_s) & (time_s <= hold.end_s)] = hold.reference_deg
    return ref
