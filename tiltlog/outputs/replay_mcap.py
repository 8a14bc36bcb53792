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
from pathlib import Path

import numpy as np

from tiltlog import __version__
from tiltlog.estimation.baselines import ComplementaryConfig
from tiltlog.estimation.sweep import config_label
from tiltlog.files import atomic_output, check_output_path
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
    topics = {}
    for i, (label, config) in enumerate(zip(result.labels, result.configs)):
        suffix = "kalman" if len(result.labels) == 1 else f"kalman_{i:02d}"
        topics[label] = (layout.replay_topic(suffix), "kalman", config_label(config))
    if "complementary" in result.estimates:
        topics["complementary"] = (layout.replay_topic("complementary"), "complementary", "")
    return topics


def write_replay_mcap(
    recording: Recording, result: TrialResult, path: Path, *, force: bool = False
) -> int:
    """Copies every message of the recording and adds the replayed topics; returns the count.

    The file appears whole or not at all (tiltlog.files.atomic_output)."""
    check_output_path(path, force=force, inputs=[recording.path])
    offset = recording.log_time_offset_ns()
    copied = 0
    with atomic_output(path, force=force) as out:
        writer = McapWriter(
            out, profile=layout.PROFILE, library=f"{layout.LIBRARY_PREFIX} {__version__} replay"
        )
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
        replay_ids = _replay_channels(writer, result)
        for name, meta in _metadata(recording):
            writer.add_metadata(name, meta)
        writer.add_metadata(layout.META_REPLAY, _replay_metadata(recording, result))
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
        log_times = (np.round(result.t * 1e9).astype(np.int64) + offset).tolist()
        for name, (channel_id, filter_name, config) in replay_ids.items():
            # the Kalman filter's own bias estimate at each sample; None (null): no bias state
            bias = result.bias_series.get(name) if filter_name == "kalman" else None
            body = messages.replay_messages(
                result.t, result.estimates[name], bias, filter_name, config
            )
            writer.add_messages(channel_id, log_times, body, log_times)
            copied += len(body)
        writer.finish()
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


def _replay_channels(writer: McapWriter, result: TrialResult) -> dict[str, tuple[int, str, str]]:
    schema_id = writer.add_schema(
        layout.REPLAY_SCHEMA, "jsonschema", layout.schema_bytes(layout.REPLAY_SCHEMA)
    )
    out = {}
    for name, (topic, filter_name, config) in replay_topics(result).items():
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


def _replay_metadata(recording: Recording, result: TrialResult) -> dict[str, str]:
    topics = {topic: {"filter": f, "config": c} for topic, f, c in replay_topics(result).values()}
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
    result: TrialResult, inputs: ReplayInputs, *, unwrapped: bool
) -> dict[str, np.ndarray]:
    """The replayed series as named columns (degrees), time first.

    A name means one thing in every tiltlog CSV: angle_acc_deg and angle_board_kalman_deg are
    the wrapped angles export writes; with ``unwrapped`` (the replay made its estimates
    continuous, tiltlog.replay.unwraps) the series it scored are added beside them as
    angle_acc_unwrapped_deg and angle_board_kalman_unwrapped_deg, and the replayed columns are
    named …_unwrapped_deg. angle_gyro_deg and truth_angle_deg are continuous everywhere.
    """
    est = result.estimates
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
