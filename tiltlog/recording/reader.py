"""Reading tiltlog recordings: metadata, topic counts, and the lossless sample columns, fast.

The samples are loaded from the `/imu/frames` topic (the SAMPLE frames exactly as received,
batched; see docs/recording.md), never from the per-sample JSON topics: for each chunk the
summary's chunk index points at the chunk's Message Index for that one channel, so only those
few messages are parsed, and the frames are decoded with one numpy structured dtype.

A file that was not closed (power cut, kill -9) has no summary; it is read record by record up
to the last complete chunk, and the Recording says it was recovered.
"""

from __future__ import annotations

import base64
import json
import os
import struct
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from tiltlog.errors import TiltlogError
from tiltlog.firmware import binary_protocol as bp
from tiltlog.recording import layout
from tiltlog.recording.mcap_writer import MAGIC
from tiltlog.wire.columns import decode_samples
from tiltlog.wire.device_info import DeviceInfo

# A TRUTH frame as a record (docs/protocol.md): header, bp.TRUTH_FMT's payload, CRC.
TRUTH_DTYPE = np.dtype(
    [("head", "V6"), ("t_us", "<u4"), ("angle_deg", "<f4"), ("rate_dps", "<f4"), ("crc", "<u4")]
)
assert TRUTH_DTYPE.itemsize == bp.OVERHEAD + bp.TRUTH_SIZE


class RecordingError(TiltlogError):
    """A file that is not a readable tiltlog recording."""


@dataclass(frozen=True)
class Samples:
    """The samples of a recording as columns (one row per SAMPLE frame received)."""

    device_time_ns: np.ndarray  # int64, since the first sample; monotonic across resets
    seq: np.ndarray  # uint16
    boot: np.ndarray  # int32: which board boot each sample belongs to
    t_us: np.ndarray  # uint32: the board's own ticks
    raw: np.ndarray  # (n, 7) int16: ax, ay, az, temp, gx, gy, gz as read
    board_angle: np.ndarray  # float32: the on-board filter's angle

    def __len__(self) -> int:
        return len(self.seq)

    @property
    def time_s(self) -> np.ndarray:
        return self.device_time_ns * 1e-9


@dataclass(frozen=True)
class Truth:
    device_time_ns: np.ndarray
    angle_deg: np.ndarray
    rate_dps: np.ndarray


@dataclass(frozen=True)
class Marker:
    device_time_s: float
    label: str
    reference_angle_deg: float | None


@dataclass
class Recording:
    """An opened recording. Cheap: columns are loaded on demand with load_samples()."""

    path: Path
    device: DeviceInfo | None
    session: dict[str, str]
    link_summary: dict[str, str]
    topic_counts: dict[str, int]
    start_ns: int
    end_ns: int
    recovered: bool  # True when the file had no summary (not closed) and was read to its end
    _records: list | None = field(default=None, repr=False)  # a scanned file's messages
    _index: tuple | None = field(default=None, repr=False)  # an indexed file's summary
    _batches: list | None = field(default=None, repr=False)

    def require_device(self) -> DeviceInfo:
        if self.device is None:
            raise RecordingError(
                f"{self.path} has no tiltlog.device metadata, so its raw counts cannot be "
                "converted; it was not recorded by tiltlog record."
            )
        return self.device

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

    def load_truth(self) -> Truth | None:
        """The simulator's ground truth, or None for a recording of real hardware."""
        batches = [m for m in self._frame_batches() if m.get("truth_count")]
        if not batches:
            return None
        raw = b"".join(base64.b64decode(m["truth_frames"]) for m in batches)
        times = b"".join(base64.b64decode(m["truth_device_time_ns"]) for m in batches)
        frames = np.frombuffer(raw, dtype=TRUTH_DTYPE)
        return Truth(
            np.frombuffer(times, "<i8"),
            frames["angle_deg"].astype(np.float64),
            frames["rate_dps"].astype(np.float64),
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
            metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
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
        _index=(summary, {ch.topic: cid for cid, ch in channels.items()}),
    )


def _recording(path, metadata, topic_counts, start_ns, end_ns, **access) -> Recording:
    device = metadata.get(layout.META_DEVICE)
    return Recording(
        path=path,
        device=DeviceInfo.from_metadata(device) if device else None,
        session=metadata.get(layout.META_SESSION, {}),
        link_summary=metadata.get(layout.META_LINK_SUMMARY, {}),
        topic_counts=topic_counts,
        start_ns=start_ns,
        end_ns=end_ns,
        recovered="_records" in access,
        **access,
    )


def _open_by_scanning(path: Path) -> Recording:
    """A file without a summary: read every complete record, stop quietly at the cut."""
    from mcap.exceptions import McapError
    from mcap.records import Channel, Message, Metadata
    from mcap.stream_reader import StreamReader

    records: list[tuple[str, dict]] = []
    metadata: dict[str, dict[str, str]] = {}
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
                    metadata[record.name] = dict(record.metadata)
        except (McapError, struct.error, ValueError, EOFError):
            pass  # the file ends mid-record: everything before the cut is kept
    return _recording(path, metadata, counts, start or 0, end or 0, _records=records)


# ---- message access ----
def _iter_topic_messages(rec: Recording, topic: str):
    """(log_time, JSON message) of one topic, in log-time order, parsing nothing else."""
    if rec._records is not None:
        for t, log_time, msg in rec._records:
            if t == topic:
                yield log_time, msg
        return
    summary, ids = rec._index
    channel_id = ids.get(topic)
    if channel_id is None:
        return
    wanted = []
    with rec.path.open("rb") as f:
        for chunk in sorted(summary.chunk_indexes, key=lambda c: c.message_start_time):
            index_offset = chunk.message_index_offsets.get(channel_id)
            if index_offset is not None:
                wanted.append((_message_index(f, index_offset), _read_chunk(f, chunk)))
    # Decompressing whole chunks (every topic is in them) is most of a load's time; zstandard
    # releases the GIL, so the chunks are decompressed on all cores, in order.
    raw = [stored for _, stored in wanted]
    if len(raw) > 1 and (os.cpu_count() or 1) > 1:
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(max_workers=min(os.cpu_count() or 1, 8)) as pool:
            chunks = list(pool.map(_decompress, raw))
    else:
        chunks = [_decompress(stored) for stored in raw]
    for (entries, _), records in zip(wanted, chunks):
        for log_time, offset in entries:
            (length,) = struct.unpack_from("<Q", records, offset + 1)
            yield log_time, json.loads(records[offset + 31 : offset + 9 + length])


def _message_index(f, index_offset: int) -> list[tuple[int, int]]:
    """(log_time, offset in the chunk's records) of one channel's messages, by log time."""
    f.seek(index_offset)
    opcode, _length = struct.unpack("<BQ", f.read(9))
    _channel, nbytes = struct.unpack("<HI", f.read(6))
    entries = np.frombuffer(f.read(nbytes), dtype="<u8").reshape(-1, 2)
    order = np.argsort(entries[:, 0], kind="stable")
    return [tuple(e) for e in entries[order].tolist()]


def _read_chunk(f, chunk) -> tuple[str, bytes, int]:
    """(compression, stored bytes, uncompressed size) of a chunk's records."""
    f.seek(chunk.chunk_start_offset + 9)  # past opcode and record length
    head = f.read(8 * 3 + 4 + 4)
    _start, _end, uncompressed_size, _crc, clen = struct.unpack("<QQQII", head)
    compression = f.read(clen).decode()
    (size,) = struct.unpack("<Q", f.read(8))
    return compression, f.read(size), uncompressed_size


def _decompress(stored: tuple[str, bytes, int]) -> bytes:
    compression, data, uncompressed_size = stored
    if compression == "":
        return data
    if compression == "zstd":
        import zstandard

        return zstandard.ZstdDecompressor().decompress(data, max_output_size=uncompressed_size)
    if compression == "lz4":
        import lz4.frame

        return lz4.frame.decompress(data)
    raise RecordingError(f"a chunk uses compression {compression!r}, which tiltlog cannot read.")


def _samples_from_batches(batches: list[dict]) -> Samples:
    frames = [base64.b64decode(m["sample_frames"]) for m in batches]
    times = [np.frombuffer(base64.b64decode(m["sample_device_time_ns"]), "<i8") for m in batches]
    boots = [np.full(m["sample_count"], m["boot"], np.int32) for m in batches]
    columns = decode_samples(b"".join(frames))
    return Samples(
        device_time_ns=np.concatenate(times) if times else np.zeros(0, np.int64),
        seq=columns.seq,
        boot=np.concatenate(boots) if boots else np.zeros(0, np.int32),
        t_us=columns.t_us,
        raw=columns.raw,
        board_angle=columns.angle,
    )


def truth_columns(time_ns: np.ndarray, truth) -> tuple[np.ndarray, np.ndarray]:
    """The TRUTH frame of each sample (same device time), NaN where it was lost or absent."""
    angle = np.full(len(time_ns), np.nan)
    rate = np.full(len(time_ns), np.nan)
    if truth is None or not len(truth.device_time_ns):
        return angle, rate
    idx = np.searchsorted(time_ns, truth.device_time_ns)
    ok = idx < len(time_ns)
    ok[ok] = time_ns[idx[ok]] == truth.device_time_ns[ok]
    angle[idx[ok]] = truth.angle_deg[ok]
    rate[idx[ok]] = truth.rate_dps[ok]
    return angle, rate
