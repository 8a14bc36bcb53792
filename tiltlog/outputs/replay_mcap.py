"""Files replay writes: an MCAP with the original topics plus one topic per replayed filter
configuration (so Foxglove overlays them on /tilt), and the series as CSV for R with, beside it,
the table of which configuration each replayed column is (docs/export.md, "Replay's CSV").

The replayed MCAP keeps the recording's layout: every channel in its chunk group
(tiltlog.recording.layout; /imu/frames in chunks of its own, so replay and export load a
replayed file as fast as its source), the replayed topics in a group of their own, and every
metadata record of the source in its order (one tiltlog.device record per board boot: a
replayed file replays the same). Replaying a replayed file replaces its /replay/ topics and
its tiltlog.replay record rather than adding a second set beside them.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from tiltlog import __version__
from tiltlog.errors import OutputError
from tiltlog.estimation.baselines import ComplementaryConfig
from tiltlog.estimation.sweep import config_label
from tiltlog.files import atomic_output, check_output_path
from tiltlog.kalman import KalmanConfig
from tiltlog.outputs.csv_writer import EXACT
from tiltlog.outputs.export import column_decimals
from tiltlog.recording import layout, messages
from tiltlog.recording.mcap_writer import McapWriter
from tiltlog.recording.reader import Recording
from tiltlog.replay import ReplayInputs, ReplayOptions, TrialResult


def replay_topics(result: TrialResult) -> dict[str, tuple[str, str, str]]:
    """estimate name -> (topic, filter, config text) for every replayed (non-baseline) series.

    Sweep topics are numbered (/replay/kalman_03) rather than named after their parameters:
    dots and '=' in a topic name would make Foxglove's message paths ambiguous. The
    configuration is in each message and in the channel metadata.
    """
    return planned_topics(result.labels, result.configs, "complementary" in result.names)


def planned_topics(
    labels: Sequence[str], configs: Sequence[KalmanConfig], complementary: bool
) -> dict[str, tuple[str, str, str]]:
    """replay_topics before the replay has run: from the Kalman labels and configurations
    (tiltlog.replay names them) and whether the complementary filter runs."""
    topics = {}
    for i, (label, config) in enumerate(zip(labels, configs)):
        suffix = "kalman" if len(labels) == 1 else f"kalman_{i:02d}"
        topics[label] = (layout.replay_topic(suffix), "kalman", config_label(config))
    if complementary:
        topics["complementary"] = (layout.replay_topic("complementary"), "complementary", "")
    return topics


def write_replay_mcap(
    recording: Recording, result: TrialResult, path: Path, *, force: bool = False
) -> int:
    """Copies every message of the recording and adds the replayed topics of a replay whose
    series were kept (replay_recording's keep_series); returns the count of messages."""
    missing = [name for name in replay_topics(result) if name not in result.estimates]
    if missing:
        raise OutputError(
            f"The replay of {recording.path} did not keep the series of {missing[0]} (a sweep "
            "larger than its memory budget streams them); write its MCAP with ReplayMcap."
        )
    topics = replay_topics(result)
    with ReplayMcap(recording, path, topics=topics, t=result.t, force=force) as out:
        for name, (_topic, filter_name, _config) in topics.items():
            bias = result.bias_series.get(name) if filter_name == "kalman" else None
            out.add_series(name, result.estimates[name], bias)
    return out.count


class ReplayMcap:
    """A replayed MCAP written as the replay runs: on entering, the recording's channels,
    metadata and messages are copied and the replayed topics registered; each block of series
    is then written as it comes (``add_block``, a replay's SeriesSink), so a sweep never holds
    more than one block. The file appears whole or not at all (tiltlog.files.atomic_output):
    leaving with an exception leaves no file, and an existing one untouched."""

    def __init__(
        self,
        recording: Recording,
        path: Path,
        *,
        topics: dict[str, tuple[str, str, str]],
        t: np.ndarray,
        force: bool = False,
    ) -> None:
        """``topics`` are planned_topics(); ``t`` the samples' device seconds (the replay's)."""
        self._recording = recording
        self._t = t
        offset = recording.log_time_offset_ns()
        self._log_times = (np.round(t * 1e9).astype(np.int64) + offset).tolist()
        self._path = check_output_path(path, force=force, inputs=[recording.path])
        self._topics = topics
        self._force = force
        self.count = 0  # messages written
        self._closed = False

    def __enter__(self) -> ReplayMcap:
        recording = self._recording
        self._output = atomic_output(self._path, force=self._force)
        out = self._output.__enter__()
        try:
            self._writer = writer = McapWriter(
                out, profile=layout.PROFILE, library=f"{layout.LIBRARY_PREFIX} {__version__} replay"
            )
            self.count = _copy_recording(writer, recording, self._topics)
            self._ids = _replay_channels(writer, self._topics)
        except BaseException:
            self._output.__exit__(*sys.exc_info())
            raise
        return self

    def add_block(self, labels: Sequence[str], angle: np.ndarray, bias: np.ndarray | None) -> None:
        """One block of Kalman series (rows in labels' order), as a replay hands it over."""
        for i, label in enumerate(labels):
            self.add_series(label, angle[i], None if bias is None else bias[i])

    def add_series(self, name: str, angle: np.ndarray, bias: np.ndarray | None = None) -> None:
        channel_id, filter_name, config = self._ids[name]
        body = messages.replay_messages(self._t, angle, bias, filter_name, config)
        self._writer.add_messages(channel_id, self._log_times, body, self._log_times)
        self.count += len(body)

    def close(self) -> None:
        """Finishes the file and renames it into place (leaving the block does it too)."""
        self.__exit__(None, None, None)

    def __exit__(self, kind, value, traceback) -> bool | None:
        if self._closed:
            return None
        self._closed = True
        if kind is None:
            try:
                self._writer.finish()
            except BaseException:
                if not self._output.__exit__(*sys.exc_info()):
                    raise
                return None
        return self._output.__exit__(kind, value, traceback)


def _copy_recording(writer: McapWriter, recording: Recording, topics) -> int:
    """Every channel, metadata record and message of the recording (but an earlier replay's
    topics and record: this replay's take their place), then this replay's record."""
    copied = 0
    ids: dict[int, int] = {}
    schema_ids: dict[int, int] = {}

    def register(schema, channel) -> None:
        if schema is not None and schema.id not in schema_ids:
            schema_ids[schema.id] = writer.add_schema(schema.name, schema.encoding, schema.data)
        ids[channel.id] = writer.add_channel(
            channel.topic,
            channel.message_encoding,
            schema_ids.get(channel.schema_id, 0),
            dict(channel.metadata),
            chunk_group=layout.chunk_group(channel.topic),
        )

    for schema, channel in _original_channels(recording):
        if not _replaced(channel):
            register(schema, channel)  # every channel, also those without messages
    for name, meta in _metadata(recording):
        writer.add_metadata(name, meta)
    writer.add_metadata(layout.META_REPLAY, _replay_metadata(recording, topics))
    for schema, channel, message in _original_messages(recording):
        if _replaced(channel):
            continue
        if channel.id not in ids:
            register(schema, channel)
        writer.add_message(
            ids[channel.id],
            message.log_time,
            message.data,
            message.publish_time,
            message.sequence,
        )
        copied += 1
    return copied


def _replaced(channel) -> bool:
    """A topic of an earlier replay (the source is itself a replayed file): this replay's own
    topics take its place."""
    return channel.topic.startswith(layout.REPLAY_PREFIX)


def _original_channels(recording: Recording):
    """(schema, channel) of every channel of the recording, in id order."""
    scan = recording.scan
    return [(scan.schemas.get(ch.schema_id), ch) for _, ch in sorted(scan.channels.items())]


def _original_messages(recording: Recording):
    """(schema, channel, message) of every message that passes its chunk's checks, also from
    a file that was never closed (tiltlog.recording.mcap_scan)."""
    scan = recording.scan
    for message in scan.messages():
        channel = scan.channels.get(message.channel_id)
        if channel is not None:
            yield scan.schemas.get(channel.schema_id), channel, message


def _replay_channels(writer: McapWriter, topics) -> dict[str, tuple[int, str, str]]:
    schema_id = writer.add_schema(
        layout.REPLAY_SCHEMA, "jsonschema", layout.schema_bytes(layout.REPLAY_SCHEMA)
    )
    out = {}
    for name, (topic, filter_name, config) in topics.items():
        cid = writer.add_channel(
            topic,
            "json",
            schema_id,
            {"filter": filter_name, "config": config},
            chunk_group=layout.REPLAY_CHUNK_GROUP,
        )
        out[name] = (cid, filter_name, config)
    return out


def _metadata(recording: Recording) -> list[tuple[str, dict[str, str]]]:
    """Every metadata record of the source, in file order (one tiltlog.device per boot, each
    with where it applies), except an earlier replay's tiltlog.replay record."""
    return [(name, dict(meta)) for name, meta in recording.metadata_records
            if name != layout.META_REPLAY]  # fmt: skip


def _replay_metadata(recording: Recording, topics) -> dict[str, str]:
    topics = {topic: {"filter": f, "config": c} for topic, f, c in topics.values()}
    return {
        "source": str(recording.path),
        "tiltlog_version": __version__,
        "topics": json.dumps(topics),
    }


# ---- the CSV for R (docs/export.md, "Replay's CSV") ----
UNWRAPPED = "_unwrapped"  # in a column name: the series made continuous through ±180°

# The configuration table's parameters are written exactly: they reproduce the columns.
CONFIG_DECIMALS = {"q_angle": EXACT, "q_bias": EXACT, "r_measure": EXACT, "alpha": EXACT}


def series_decimals() -> dict[str, int]:
    """Decimals per column: a column export writes too is written as export writes it (the
    same text for the same name; float32 sources to 1e-6), the rest csv_writer's default."""
    decimals = column_decimals()
    decimals["angle_board_kalman" + UNWRAPPED + "_deg"] = decimals["angle_board_kalman_deg"]
    return decimals


def replay_columns(result: TrialResult, *, unwrapped: bool) -> dict[str, str]:
    """estimate name -> its CSV column: replay_<topic suffix>_deg, replay_<…>_unwrapped_deg
    when the replay made the series continuous (the wheel)."""
    tail = UNWRAPPED + "_deg" if unwrapped else "_deg"
    return {
        name: "replay_" + topic.removeprefix(layout.REPLAY_PREFIX) + tail
        for name, (topic, _filter, _config) in replay_topics(result).items()
    }


def series_columns(
    result: TrialResult, inputs: ReplayInputs, *, unwrapped: bool, kalman: Mapping | None = None
) -> dict[str, np.ndarray]:
    """The replayed series as named columns (degrees), time first.

    A name means one thing in every tiltlog CSV: angle_acc_deg and angle_board_kalman_deg are
    the wrapped angles export writes; with ``unwrapped`` (the replay made its estimates
    continuous, tiltlog.replay.unwraps) the series it scored are added beside them as
    angle_acc_unwrapped_deg and angle_board_kalman_unwrapped_deg, and the replayed columns are
    named …_unwrapped_deg. angle_gyro_deg and truth_angle_deg are continuous everywhere.
    ``kalman`` gives the Kalman series by label where the result did not keep them (a sweep's
    series spooled to disk, tiltlog.outputs.series_spool).
    """
    est = {**result.estimates, **(kalman or {})}
    columns = {"time_s": result.t, "angle_acc_deg": np.asarray(inputs.acc_angle, np.float64)}
    if unwrapped:
        columns["angle_acc" + UNWRAPPED + "_deg"] = est["acc"]
    columns["angle_gyro_deg"] = est["gyro"]
    columns["angle_board_kalman_deg"] = inputs.board_angle.astype(np.float64)
    if unwrapped:
        columns["angle_board_kalman" + UNWRAPPED + "_deg"] = est["board"]
    if inputs.truth is not None:
        columns["truth_angle_deg"] = inputs.truth
    for name, column in replay_columns(result, unwrapped=unwrapped).items():
        columns[column] = est[name]
    return columns


def configs_path(csv_path: Path) -> Path:
    """Where the configuration table of a replay CSV goes: <csv stem>.configs.csv beside it."""
    return csv_path.with_name(csv_path.stem + ".configs.csv")


def config_table(
    result: TrialResult, options: ReplayOptions, *, unwrapped: bool
) -> dict[str, np.ndarray]:
    """One row per replay_* column of the CSV: which topic and filter, with every parameter
    that reproduces it (NA where the filter has no such parameter)."""
    rows = []
    columns = replay_columns(result, unwrapped=unwrapped)
    nan = float("nan")
    for name, (topic, filter_name, _config) in replay_topics(result).items():
        if filter_name == "kalman":
            c = result.configs[result.labels.index(name)]
            params = (c.q_angle, c.q_bias, c.r_measure, nan)
            default, precision = c.is_default, options.precision
        else:  # complementary: computed in float64 whatever --float32 says
            params = (nan, nan, nan, options.alpha)
            default, precision = options.alpha == ComplementaryConfig().alpha, "float64"
        rows.append((columns[name], topic, filter_name, *params, precision, unwrapped, default))
    names = ("column", "topic", "filter", "q_angle", "q_bias", "r_measure", "alpha",
             "precision", "unwrapped", "is_default")  # fmt: skip
    kinds = (object, object, object, np.float64, np.float64, np.float64, np.float64,
             object, bool, bool)  # fmt: skip
    return {
        name: np.array([row[i] for row in rows], dtype=kind)
        for i, (name, kind) in enumerate(zip(names, kinds, strict=True))
    }
