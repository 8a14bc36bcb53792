"""Reading tiltlog recordings: metadata, topic counts, and the lossless sample columns, fast.

The samples are loaded from the `/imu/frames` topic (the SAMPLE frames exactly as received,
batched; see docs/recording.md), never from the per-sample JSON topics: the recorder writes that
topic to chunks of its own, so mcap's reader, with every chunk's CRC checked, decompresses and
parses only those few messages, and the frames are decoded with one numpy structured dtype.

A file that was not closed (power cut, kill -9) has no summary; it is read record by record up
to the last complete chunk, and the Recording says it was recovered.
"""

from __future__ import annotations

import base64
import json
import struct
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from tiltlog.errors import RecordingError
from tiltlog.recording import layout
from tiltlog.recording.mcap_writer import MAGIC
from tiltlog.wire import columns
from tiltlog.wire.columns import Samples, TruthColumns
from tiltlog.wire.device_info import DeviceInfo, DeviceRecord, DeviceSpan, device_spans


@dataclass(frozen=True)
class Marker:
    device_time_s: float
    label: str
    reference_angle_deg: float | None


@dataclass
class Recording:
    """An opened recording. Cheap: columns are loaded on demand with load_samples()."""

    path: Path
    device: DeviceInfo | None  # the latest device record's (for a summary; convert per span)
    device_records: tuple[DeviceRecord, ...]  # every tiltlog.device record, in file order
    metadata_records: tuple[tuple[str, dict[str, str]], ...]  # every Metadata record, in order
    session: dict[str, str]
    link_summary: dict[str, str]
    topic_counts: dict[str, int]
    start_ns: int
    end_ns: int
    recovered: bool  # True when the file had no summary (not closed) and was read to its end
    _records: list | None = field(default=None, repr=False)  # a scanned file's messages
    _batches: list | None = field(default=None, repr=False)

    def require_device(self) -> DeviceInfo:
        if self.device is None:
            raise RecordingError(
                f"{self.path} has no tiltlog.device metadata, so its raw counts cannot be "
                "converted; it was not recorded by tiltlog record."
            )
        return self.device

    def device_spans(self, samples: Samples) -> tuple[DeviceSpan, ...]:
        """Where each boot and device record applies (tiltlog.wire.device_info.device_spans)."""
        self.require_device()
        return device_spans(self.device_records, samples.boot, samples.device_time_ns)

    def _frame_batches(self) -> list[dict]:
        if self._batches is None:
            self._batches = list(_iter_topic_messages(self, layout.FRAMES.topic))
        return [msg for _log_time, msg in self._batches]

    def log_time_offset_ns(self) -> int:
        """log_time − device time of the samples (docs/recording.md, Timing)."""
        self._frame_batches()
        for log_time, msg in self._batches:
            if msg["sample_count"]:
                first = np.frombuffer(base64.b64decode(msg["sample_device_time_ns"]), "<i8")[0]
                return int(log_time) - int(first)
        return self.start_ns

    def load_samples(self) -> Samples:
        batches = self._frame_batches()
        if not batches:
            raise RecordingError(
                f"{self.path} has no samples on the {layout.FRAMES.topic} topic; it is not a "
                "tiltlog recording, or nothing was received (see tiltlog info)."
            )
        return _samples_from_batches(batches)

    def load_truth(self) -> TruthColumns | None:
        """The simulator's ground truth, or None for a recording of real hardware."""
        batches = [m for m in self._frame_batches() if m.get("truth_count")]
        if not batches:
            return None
        raw = b"".join(base64.b64decode(m["truth_frames"]) for m in batches)
        times = b"".join(base64.b64decode(m["truth_device_time_ns"]) for m in batches)
        return TruthColumns.from_records(
            columns.records(raw, columns.TRUTH_DTYPE), np.frombuffer(times, "<i8")
        )

    def load_markers(self) -> list[Marker]:
        return [
            Marker(m["device_time_s"], m["label"], m.get("reference_angle_deg"))
            for _log_time, m in _iter_topic_messages(self, layout.MARKERS.topic)
        ]


# ---- opening ----
def open_recording(path: Path | str) -> Recording:
    """Opens a recording and reads its summary and metadata (not its samples)."""
    path = Path(path)
    try:
        with path.open("rb") as f:
            head = f.read(len(MAGIC))
    except FileNotFoundError as err:
        raise RecordingError(f"{path} does not exist.") from err
    except IsADirectoryError as err:
        raise RecordingError(f"{path} is a folder, not an MCAP recording.") from err
    except PermissionError as err:
        raise RecordingError(f"{path} cannot be read: permission denied.") from err
    if head != MAGIC:
        raise RecordingError(f"{path} is not an MCAP file (it does not start with the MCAP magic).")
    try:
        return _open_indexed(path)
    except _NoSummary:
        return _open_by_scanning(path)


class _NoSummary(Exception):
    pass


def _open_indexed(path: Path) -> Recording:
    from mcap.exceptions import McapError
    from mcap.reader import make_reader

    with path.open("rb") as f:
        try:
            reader = make_reader(f)
            summary = reader.get_summary()
            if summary is None:
                raise _NoSummary
            metadata = [(m.name, dict(m.metadata)) for m in reader.iter_metadata()]
        except (McapError, struct.error, ValueError, EOFError) as err:
            raise _NoSummary from err
    channels = summary.channels
    counts = summary.statistics.channel_message_counts if summary.statistics else {}
    topic_counts = {ch.topic: counts.get(cid, 0) for cid, ch in channels.items()}
    stats = summary.statistics
    return _recording(
        path,
        metadata,
        topic_counts,
        stats.message_start_time if stats else 0,
        stats.message_end_time if stats else 0,
    )


def _recording(path, metadata, topic_counts, start_ns, end_ns, **access) -> Recording:
    """``metadata``: (name, string map) of every Metadata record, in file order."""
    latest = dict(metadata)
    devices = tuple(_device_record(m) for name, m in metadata if name == layout.META_DEVICE)
    return Recording(
        path=path,
        device=devices[-1].device if devices else None,
        device_records=devices,
        metadata_records=tuple(metadata),
        session=latest.get(layout.META_SESSION, {}),
        link_summary=latest.get(layout.META_LINK_SUMMARY, {}),
        topic_counts=topic_counts,
        start_ns=start_ns,
        end_ns=end_ns,
        recovered="_records" in access,
        **access,
    )


def _device_record(meta: dict[str, str]) -> DeviceRecord:
    def optional_int(key: str) -> int | None:
        if key not in meta:
            return None  # written before the recorder stored it
        try:
            return int(meta[key])
        except ValueError as err:
            raise RecordingError(
                f"The recording's device metadata has a damaged {key!r} ({meta[key]!r}); the "
                "file is corrupt."
            ) from err

    return DeviceRecord(
        DeviceInfo.from_metadata(meta),
        optional_int(layout.DEVICE_BOOT),
        optional_int(layout.DEVICE_AFTER_NS),
    )


def _open_by_scanning(path: Path) -> Recording:
    """A file without a summary: read every complete record, stop quietly at the cut."""
    from mcap.exceptions import McapError
    from mcap.records import Channel, Message, Metadata
    from mcap.stream_reader import StreamReader

    records: list[tuple[str, dict]] = []
    metadata: list[tuple[str, dict[str, str]]] = []
    topics: dict[int, str] = {}
    counts: dict[str, int] = {}
    start = end = None
    with path.open("rb") as f:
        try:
            for record in StreamReader(f, skip_magic=False, validate_crcs=True).records:
                if isinstance(record, Channel):
                    topics[record.id] = record.topic
                    counts.setdefault(record.topic, 0)
                elif isinstance(record, Message):
                    topic = topics.get(record.channel_id, "")
                    counts[topic] = counts.get(topic, 0) + 1
                    start = record.log_time if start is None else min(start, record.log_time)
                    end = record.log_time if end is None else max(end, record.log_time)
                    if topic in (layout.FRAMES.topic, layout.MARKERS.topic):
                        records.append((topic, record.log_time, json.loads(record.data)))
                elif isinstance(record, Metadata):
                    metadata.append((record.name, dict(record.metadata)))
        except (McapError, struct.error, ValueError, EOFError):
            pass  # the file ends mid-record: everything before the cut is kept
    return _recording(path, metadata, counts, start or 0, end or 0, _records=records)


# ---- message access ----
def _iter_topic_messages(rec: Recording, topic: str):
    """(log_time, JSON message) of one topic, in log-time order, parsing nothing else.

    Indexed files are read with mcap's own reader, chunk CRCs checked: its chunk and Message
    Index access is as fast as tiltlog's hand-written one was (benchmarks/replay.py), because
    the speed comes from the chunk groups (one topic's chunks hold nothing else).
    """
    if rec._records is not None:
        for t, log_time, msg in rec._records:
            if t == topic:
                yield log_time, msg
        return
    from mcap.exceptions import McapError
    from mcap.reader import make_reader

    with rec.path.open("rb") as f:
        try:
            reader = make_reader(f, validate_crcs=True)
            for _schema, _channel, message in reader.iter_messages(topics=[topic]):
                yield message.log_time, json.loads(message.data)
        except (McapError, ValueError, EOFError, struct.error) as err:
            # zstandard's ZstdError and json's errors are ValueErrors too
            raise RecordingError(
                f"{rec.path} is damaged: its {topic} messages cannot be read ({err})."
            ) from err


def _samples_from_batches(batches: list[dict]) -> Samples:
    frames = [base64.b64decode(m["sample_frames"]) for m in batches]
    times = [np.frombuffer(base64.b64decode(m["sample_device_time_ns"]), "<i8") for m in batches]
    boots = [np.full(m["sample_count"], m["boot"], np.int32) for m in batches]
    return Samples.from_records(
        columns.records(b"".join(frames)),
        np.concatenate(times) if times else np.zeros(0, np.int64),
        np.concatenate(boots) if boots else np.zeros(0, np.int32),
    )
