"""Files replay writes: an MCAP with the original topics plus one topic per replayed filter
configuration (so Foxglove overlays them on /tilt), and the series as CSV for R."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from tiltlog import __version__
from tiltlog.estimation.sweep import config_label
from tiltlog.files import atomic_output, check_output_path
from tiltlog.recording import layout, messages
from tiltlog.recording.mcap_writer import McapWriter
from tiltlog.recording.reader import Recording
from tiltlog.replay import TrialResult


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
            )

        for schema, channel in _original_channels(recording):
            register(schema, channel)  # every channel, also those without messages
        replay_ids = _replay_channels(writer, result)
        for name, meta in _metadata(recording).items():
            writer.add_metadata(name, meta)
        writer.add_metadata(layout.META_REPLAY, _replay_metadata(recording, result))
        for schema, channel, message in _original_messages(recording):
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
            body = messages.replay_messages(
                result.t, result.estimates[name], None, filter_name, config
            )
            writer.add_messages(channel_id, log_times, body, log_times)
            copied += len(body)
        writer.finish()
    return copied


def _original_channels(recording: Recording):
    """(schema, channel) of every channel in an indexed file's summary (none if recovered)."""
    if recording.recovered:
        return []
    from mcap.reader import make_reader

    with recording.path.open("rb") as src:
        summary = make_reader(src).get_summary()
    return [(summary.schemas.get(ch.schema_id), ch) for _, ch in sorted(summary.channels.items())]


def _original_messages(recording: Recording):
    """(schema, channel, message) of every message, also from a file that was never closed."""
    import struct

    from mcap.exceptions import McapError
    from mcap.records import Channel, Message, Schema
    from mcap.stream_reader import StreamReader

    with recording.path.open("rb") as src:
        if not recording.recovered:
            from mcap.reader import make_reader

            yield from make_reader(src).iter_messages(log_time_order=False)
            return
        schemas, channels = {}, {}
        try:
            for record in StreamReader(src, validate_crcs=True).records:
                if isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    channels[record.id] = record
                elif isinstance(record, Message) and record.channel_id in channels:
                    channel = channels[record.channel_id]
                    yield schemas.get(channel.schema_id), channel, record
        except (McapError, struct.error, ValueError, EOFError):
            return  # the cut: everything before it was copied


def _replay_channels(writer: McapWriter, result: TrialResult) -> dict[str, tuple[int, str, str]]:
    schema_id = writer.add_schema(
        layout.REPLAY_SCHEMA, "jsonschema", layout.schema_bytes(layout.REPLAY_SCHEMA)
    )
    out = {}
    for name, (topic, filter_name, config) in replay_topics(result).items():
        cid = writer.add_channel(
            topic, "json", schema_id, {"filter": filter_name, "config": config}
        )
        out[name] = (cid, filter_name, config)
    return out


def _metadata(recording: Recording) -> dict[str, dict[str, str]]:
    out = {layout.META_SESSION: recording.session}
    if recording.device is not None:
        out[layout.META_DEVICE] = recording.device.to_metadata()
    if recording.link_summary:
        out[layout.META_LINK_SUMMARY] = recording.link_summary
    return out


def _replay_metadata(recording: Recording, result: TrialResult) -> dict[str, str]:
    topics = {topic: {"filter": f, "config": c} for topic, f, c in replay_topics(result).values()}
    return {
        "source": str(recording.path),
        "tiltlog_version": __version__,
        "topics": json.dumps(topics),
    }


def series_columns(result: TrialResult, truth: np.ndarray | None) -> dict[str, np.ndarray]:
    """The replayed series as named columns (degrees), time first."""
    columns = {"time_s": result.t}
    names = {"acc": "angle_acc_deg", "gyro": "angle_gyro_deg", "board": "angle_board_kalman_deg"}
    for est, values in result.estimates.items():
        if est in names:
            columns[names[est]] = values
    if truth is not None:
        columns["truth_angle_deg"] = truth
    topics = replay_topics(result)
    for est in result.estimates:
        if est in topics:
            column = topics[est][0].removeprefix(layout.REPLAY_PREFIX)
            columns[f"replay_{column}_deg"] = result.estimates[est]
    return columns
