"""A small, fast, durable MCAP writer (https://mcap.dev/spec), zstd-chunked and fully indexed.

Why not `mcap.writer.Writer`: measured here, its `add_message` costs about 5.4 µs a message
(a dataclass and a dozen small writes per record), more than the whole per-sample budget of
the recorder with two messages per sample, and it closes a chunk only by size, never by time,
so it cannot promise "a crash loses at most a second". This writer builds message records in
bulk, closes a chunk (and fsyncs) whenever asked, and writes the same summary section
(schemas, channels, statistics, chunk and metadata indexes, summary offsets) so that indexed
readers — the `mcap` Python reader, Foxglove's `@mcap/core` — see a normal file. Tests read
every file it writes with both.

Layout written: magic, Header, Schemas and Channels (in the data section, before any chunk, so
a streaming reader of a truncated file knows every channel), then Chunks each followed by its
Message Index records, Metadata records where they were added, Data End, the summary, Footer.
"""

from __future__ import annotations

import os
import struct
import zlib
from itertools import accumulate, repeat
from typing import BinaryIO

import numpy as np

MAGIC = b"\x89MCAP0\r\n"

OP_HEADER = 0x01
OP_FOOTER = 0x02
OP_SCHEMA = 0x03
OP_CHANNEL = 0x04
OP_MESSAGE = 0x05
OP_CHUNK = 0x06
OP_MESSAGE_INDEX = 0x07
OP_CHUNK_INDEX = 0x08
OP_STATISTICS = 0x0B
OP_METADATA = 0x0C
OP_METADATA_INDEX = 0x0D
OP_SUMMARY_OFFSET = 0x0E
OP_DATA_END = 0x0F

_MESSAGE_HEAD = struct.Struct("<BQHIQQ")  # opcode, record length, channel, seq, log, publish
_MESSAGE_HEAD_SIZE = _MESSAGE_HEAD.size  # 31
_MESSAGE_FIXED = 22  # channel id + sequence + log time + publish time


# Every Metadata record this writer writes carries a CRC-32 of its name and its other entries
# under this key (8 hex digits): MCAP itself checks the bytes of chunks, not of metadata, and a
# flipped byte in a board's calibration would change every converted sample silently. Readers
# check and drop it (tiltlog.recording.mcap_scan); other readers show it as one more key.
METADATA_CRC_KEY = "tiltlog_crc32"


def metadata_crc(name: str, mapping: dict[str, str]) -> str:
    """The CRC entry of a metadata record: over its name and its serialised entries, the CRC
    entry itself excluded."""
    entries = {k: v for k, v in mapping.items() if k != METADATA_CRC_KEY}
    return f"{zlib.crc32(_string(name) + _string_map(entries)):08x}"


def metadata_crc_matches(name: str, mapping: dict[str, str], *, required: bool) -> bool:
    """True when the record's CRC entry matches it. A record without one passes unless
    ``required`` (its file's other records have one: this one's was destroyed)."""
    stored = mapping.get(METADATA_CRC_KEY)
    if stored is None:
        return not required
    return stored == metadata_crc(name, mapping)


def _string(text: str) -> bytes:
    raw = text.encode()
    return struct.pack("<I", len(raw)) + raw


def _string_map(mapping: dict[str, str]) -> bytes:
    body = b"".join(_string(k) + _string(v) for k, v in sorted(mapping.items()))
    return struct.pack("<I", len(body)) + body


def _record(opcode: int, body: bytes) -> bytes:
    return struct.pack("<BQ", opcode, len(body)) + body


class _OpenChunk:
    """Message records of one chunk being built, with their per-channel index."""

    def __init__(self) -> None:
        # Each record as its header and its body, apart: joined once, when the chunk is
        # written, rather than header + body per message (a copy of every body).
        self.pieces: list[bytes] = []
        self.length = 0
        # channel id -> (log times, offsets in the chunk's records), its Message Index
        self.index: dict[int, tuple[list[int], list[int]]] = {}
        self.start: int | None = None
        self.end = 0
        self.messages = 0


class McapWriter:
    """Writes one MCAP file to a binary stream. Use as a context manager, or call finish().

    With durable=True (and a real file) every closed chunk is flushed and fsync'd, so what
    reached the writer before the last flush_chunk() survives a crash of the process.

    Channels can be put in chunk groups (add_channel(chunk_group=…)): each group's messages go
    into chunks of their own, so a reader after one small channel decompresses only its chunks
    (the recorder keeps the lossless frame batches apart from the bulky per-sample JSON).
    """

    def __init__(
        self,
        stream: BinaryIO,
        *,
        profile: str = "",
        library: str = "tiltlog",
        compression: str = "zstd",
        level: int = 3,
        chunk_size: int = 4 * 1024 * 1024,
        durable: bool = False,
    ) -> None:
        if compression not in ("zstd", ""):
            raise ValueError("compression must be 'zstd' or '' (none)")
        self._stream = stream
        self._compression = compression
        self._compressor = None
        if compression == "zstd":
            import zstandard

            self._compressor = zstandard.ZstdCompressor(level=level)
        self._chunk_size = chunk_size
        self._durable = durable
        self._offset = 0
        self._data_crc = 0
        self._schemas: list[bytes] = []  # Schema records, for the summary
        self._channels: list[bytes] = []
        self._channel_counts: dict[int, int] = {}
        self._chunk_indexes: list[bytes] = []
        self._metadata_indexes: list[bytes] = []
        self._message_count = 0
        self._start_time: int | None = None
        self._end_time = 0
        self._finished = False
        self._group_of: dict[int, int] = {}  # channel id -> chunk group
        self._open: dict[int, _OpenChunk] = {}  # chunk group -> its chunk being built
        self._write(MAGIC + _record(OP_HEADER, _string(profile) + _string(library)))

    # ---- registration ----
    def add_schema(self, name: str, encoding: str, data: bytes) -> int:
        schema_id = len(self._schemas) + 1
        body = (
            struct.pack("<H", schema_id)
            + _string(name)
            + _string(encoding)
            + struct.pack("<I", len(data))
            + data
        )
        record = _record(OP_SCHEMA, body)
        self._schemas.append(record)
        self._write(record)
        return schema_id

    def add_channel(
        self,
        topic: str,
        message_encoding: str,
        schema_id: int,
        metadata: dict | None = None,
        *,
        chunk_group: int = 0,
    ) -> int:
        channel_id = len(self._channels) + 1
        self._group_of[channel_id] = chunk_group
        body = (
            struct.pack("<HH", channel_id, schema_id)
            + _string(topic)
            + _string(message_encoding)
            + _string_map(metadata or {})
        )
        record = _record(OP_CHANNEL, body)
        self._channels.append(record)
        self._channel_counts[channel_id] = 0
        self._write(record)
        return channel_id

    # ---- messages ----
    def add_message(
        self, channel_id: int, log_time: int, data: bytes, publish_time: int, sequence: int = 0
    ) -> None:
        self.add_messages(channel_id, [log_time], [data], [publish_time], [sequence])

    def add_messages(self, channel_id, log_times, datas, publish_times, sequences=None) -> None:
        """Adds many messages of one channel at once (lists of equal length, ints in ns)."""
        n = len(datas)
        if n == 0:
            return
        if sequences is None:
            sequences = repeat(0)
        pack = _MESSAGE_HEAD.pack
        head = _MESSAGE_HEAD_SIZE - _MESSAGE_FIXED  # the opcode and the length field
        sizes = [_MESSAGE_HEAD_SIZE + len(d) for d in datas]  # each whole record
        heads = [
            pack(OP_MESSAGE, size - head, channel_id, s, lt, pt)
            for size, s, lt, pt in zip(sizes, sequences, log_times, publish_times)
        ]
        group = self._group_of[channel_id]
        chunk = self._open.get(group)
        if chunk is None:
            chunk = self._open[group] = _OpenChunk()
        offsets = list(accumulate(sizes, initial=chunk.length))  # where each record starts
        times, places = chunk.index.setdefault(channel_id, ([], []))
        times.extend(log_times)
        places.extend(offsets[:-1])
        pieces = [b""] * (2 * n)
        pieces[0::2] = heads
        pieces[1::2] = datas
        chunk.pieces.extend(pieces)
        chunk.length = offsets[-1]
        lo, hi = min(log_times), max(log_times)
        if chunk.start is None or lo < chunk.start:
            chunk.start = lo
        if hi > chunk.end:
            chunk.end = hi
        chunk.messages += n
        self._channel_counts[channel_id] += n
        if chunk.length >= self._chunk_size:
            self._write_chunk(self._open.pop(group))
            if self._durable:
                self._sync()

    def add_metadata(self, name: str, metadata: dict[str, str]) -> None:
        """A Metadata record, with its CRC entry (METADATA_CRC_KEY) added."""
        metadata = {**metadata, METADATA_CRC_KEY: metadata_crc(name, metadata)}
        record = _record(OP_METADATA, _string(name) + _string_map(metadata))
        offset = self._offset
        self._write(record)
        self._metadata_indexes.append(
            _record(OP_METADATA_INDEX, struct.pack("<QQ", offset, len(record)) + _string(name))
        )
        if self._durable:
            self._sync()

    # ---- chunks ----
    def flush_chunk(self) -> None:
        """Closes every open chunk (one per chunk group), writes them with their indexes."""
        open_chunks, self._open = self._open, {}
        for _group, chunk in sorted(open_chunks.items()):
            self._write_chunk(chunk)
        if open_chunks and self._durable:
            self._sync()

    def _write_chunk(self, chunk: _OpenChunk) -> None:
        records = b"".join(chunk.pieces)
        compressed = self._compressor.compress(records) if self._compressor else records
        start, end = chunk.start, chunk.end
        body = (
            struct.pack("<QQQI", start, end, len(records), zlib.crc32(records))
            + _string(self._compression)
            + struct.pack("<Q", len(compressed))
            + compressed
        )
        chunk_record = _record(OP_CHUNK, body)
        chunk_offset = self._offset
        self._write(chunk_record)
        index_offsets = {}
        index_start = self._offset
        for channel_id, (times, places) in sorted(chunk.index.items()):
            entries = np.empty((len(times), 2), dtype="<u8")  # (log time, offset) pairs
            entries[:, 0] = times
            entries[:, 1] = places
            payload = entries.tobytes()
            index_offsets[channel_id] = self._offset
            self._write(
                _record(OP_MESSAGE_INDEX, struct.pack("<HI", channel_id, len(payload)) + payload)
            )
        offsets_body = b"".join(struct.pack("<HQ", c, o) for c, o in index_offsets.items())
        self._chunk_indexes.append(
            _record(
                OP_CHUNK_INDEX,
                struct.pack("<QQQQ", start, end, chunk_offset, len(chunk_record))
                + struct.pack("<I", len(offsets_body))
                + offsets_body
                + struct.pack("<Q", self._offset - index_start)
                + _string(self._compression)
                + struct.pack("<QQ", len(compressed), len(records)),
            )
        )
        self._message_count += chunk.messages
        if self._start_time is None or start < self._start_time:
            self._start_time = start
        self._end_time = max(self._end_time, end)

    # ---- finishing ----
    def finish(self) -> None:
        """Writes the last chunk, Data End, the summary and the footer. Idempotent."""
        if self._finished:
            return
        self.flush_chunk()
        self._write(_record(OP_DATA_END, struct.pack("<I", self._data_crc)))
        summary_start = self._offset
        groups: list[tuple[int, bytes]] = [
            (OP_SCHEMA, b"".join(self._schemas)),
            (OP_CHANNEL, b"".join(self._channels)),
            (OP_STATISTICS, self._statistics()),
            (OP_CHUNK_INDEX, b"".join(self._chunk_indexes)),
            (OP_METADATA_INDEX, b"".join(self._metadata_indexes)),
        ]
        summary = bytearray()
        offsets = bytearray()
        for opcode, data in groups:
            if data:
                offsets += _record(
                    OP_SUMMARY_OFFSET,
                    struct.pack("<BQQ", opcode, summary_start + len(summary), len(data)),
                )
                summary += data
        summary_offset_start = summary_start + len(summary)
        summary += offsets
        footer_head = struct.pack("<BQ", OP_FOOTER, 20) + struct.pack(
            "<QQ", summary_start, summary_offset_start
        )
        crc = zlib.crc32(bytes(summary) + footer_head)
        self._write(bytes(summary) + footer_head + struct.pack("<I", crc) + MAGIC)
        self._finished = True
        self._stream.flush()
        if self._durable:
            self._sync()

    def _statistics(self) -> bytes:
        counts = b"".join(struct.pack("<HQ", c, n) for c, n in sorted(self._channel_counts.items()))
        return _record(
            OP_STATISTICS,
            struct.pack(
                "<QHIIIIQQ",
                self._message_count,
                len(self._schemas),
                len(self._channels),
                0,  # attachments
                len(self._metadata_indexes),
                len(self._chunk_indexes),
                self._start_time or 0,
                self._end_time,
            )
            + struct.pack("<I", len(counts))
            + counts,
        )

    # ---- I/O ----
    def _write(self, data: bytes) -> None:
        self._stream.write(data)
        self._offset += len(data)
        if not self._finished:
            self._data_crc = zlib.crc32(data, self._data_crc)

    def _sync(self) -> None:
        self._stream.flush()
        try:
            os.fsync(self._stream.fileno())
        except (AttributeError, OSError, ValueError):
            pass  # not a real file (BytesIO, a pipe): nothing to sync

    def __enter__(self) -> McapWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.finish()
