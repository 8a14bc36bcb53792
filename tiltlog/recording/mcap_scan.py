"""An MCAP file read whatever state it is in: every record checked, the damage found and counted.

Why tiltlog does not read its files only through mcap's own reader: that reader either stops at
the first damaged chunk (and so loses the whole file) or, with CRCs unchecked, hands back
silently changed bytes; a file whose recorder was killed has no summary, and one cut inside a
record makes it fail outright. This module walks the file record by record instead:

* A file whose summary is intact (the footer's CRC matches) is read through its chunk and
  metadata indexes.
* Any other file (never closed, cut, or with a damaged summary) is read from the start, record
  by record, up to where it ends. A record whose length field is damaged is skipped by searching
  for the next chunk or metadata record after it (``_resync``).

Every chunk is checked when it is read: its record structure, its compression, its uncompressed
size and CRC, and the message records inside it. A chunk that fails any check is skipped and
recorded as a Damage, with how many messages of each channel it held (from its Message Index,
when that survived). Metadata records carry a CRC of their own (mcap_writer.METADATA_CRC_KEY);
one that does not match is dropped and recorded. Nothing here raises on damage: callers read
what survived and tell the user what did not (tiltlog.recording.reader, tiltlog.recording.recover).
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path

from tiltlog.recording import mcap_writer as mw

_KNOWN_OPCODES = frozenset(range(0x01, 0x10))
_RECORD_HEAD = struct.Struct("<BQ")  # opcode, length
_MESSAGE_FIXED = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time
_CHUNK_FIXED = struct.Struct("<QQQI")  # start, end, uncompressed size, uncompressed CRC
_FOOTER_SIZE = 1 + 8 + 20  # opcode, length, summary start, summary offset start, CRC
# A zstd chunk record has the compression name at a fixed offset: what _resync looks for.
_ZSTD_MARK = struct.pack("<I", 4) + b"zstd"
_ZSTD_MARK_AT = 1 + 8 + _CHUNK_FIXED.size  # opcode, length, the fixed fields
_METADATA_MARK = b"tiltlog."  # the name of every metadata record tiltlog writes
_RESYNC_BLOCK = 1 << 20
_MAX_COMPRESSION_NAME = 16


@dataclass(frozen=True)
class Message:
    channel_id: int
    sequence: int
    log_time: int
    publish_time: int
    data: bytes


@dataclass
class Chunk:
    """A chunk record found in the file (read and checked only when its messages are asked for)."""

    offset: int  # of the record's opcode
    length: int  # of the whole record, opcode and length field included
    start_ns: int
    end_ns: int
    # the channels it holds (from the chunk index or its Message Index); None: not known
    channels: frozenset[int] | None = None
    # channel id -> messages it holds (its Message Index records); None: not known
    message_counts: dict[int, int] | None = None
    # indexed files: channel id -> offset of that channel's Message Index record
    index_offsets: dict[int, int] = field(default_factory=dict)


@dataclass(frozen=True)
class Damage:
    """One stretch of the file that could not be read."""

    offset: int  # in the file, of the damaged record (or of the cut)
    kind: str  # "chunk", "metadata", "record", "cut", "summary", "magic"
    reason: str  # why, for the user
    chunk: Chunk | None = None
    # channel id -> messages lost with it (None: not known)
    lost_messages: dict[int, int] | None = None


@dataclass(frozen=True)
class Schema:
    id: int
    name: str
    encoding: str
    data: bytes


@dataclass(frozen=True)
class Channel:
    id: int
    schema_id: int
    topic: str
    message_encoding: str
    metadata: dict[str, str]


@dataclass(frozen=True)
class MetadataRecord:
    offset: int
    name: str
    metadata: dict[str, str]  # without the CRC key


class McapScan:
    """What a file holds and where it is damaged. Build with scan(path)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.size = 0
        self.profile = ""
        self.library = ""
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.metadata: list[MetadataRecord] = []
        self._unchecked_metadata: list[tuple[int, str, dict[str, str]]] = []
        self.chunks: list[Chunk] = []
        self.indexed = False  # read through an intact summary
        self.data_end = False  # the data section is whole (its Data End record was reached)
        self.channel_message_counts: dict[int, int] | None = None  # the summary's statistics
        self.damage: list[Damage] = []
        self._damaged_chunks: set[int] = set()  # offsets of chunks already recorded

    # ---- queries ----
    @property
    def cut(self) -> Damage | None:
        """Where the file ends inside a record, or before its data section ends."""
        return next((d for d in self.damage if d.kind == "cut"), None)

    @property
    def complete(self) -> bool:
        """Closed normally: an intact summary (nothing missing at the end)."""
        return self.indexed

    def channel_ids(self, topics: Iterable[str]) -> set[int]:
        wanted = set(topics)
        return {cid for cid, ch in self.channels.items() if ch.topic in wanted}

    def damaged_chunks(self) -> list[Damage]:
        return [d for d in self.damage if d.kind == "chunk"]

    def messages(self, channel_ids: set[int] | None = None) -> Iterator[Message]:
        """Every message of those channels (all: None) in file order, from the chunks that
        pass their checks; a chunk that fails is recorded in ``damage`` and skipped."""
        with self.path.open("rb") as f:
            for chunk in self.chunks:
                if (
                    channel_ids is not None
                    and chunk.channels is not None
                    and not channel_ids & chunk.channels
                ):
                    continue
                try:
                    records = self._read_chunk(f, chunk)
                except _ChunkDamaged as err:
                    self._chunk_damaged(f, chunk, str(err))
                    continue
                for message in records:
                    if channel_ids is None or message.channel_id in channel_ids:
                        yield message

    def chunk_messages(self, chunk: Chunk) -> list[Message] | None:
        """One chunk's messages, or None when it fails its checks (recorded in ``damage``)."""
        with self.path.open("rb") as f:
            try:
                return self._read_chunk(f, chunk)
            except _ChunkDamaged as err:
                self._chunk_damaged(f, chunk, str(err))
                return None

    def readable_message_counts(self) -> dict[int, int]:
        """channel id -> messages in the chunks that pass their checks (reads every chunk;
        what `tiltlog info` reports). Damaged chunks are recorded in ``damage``."""
        counts: dict[int, int] = {}
        with self.path.open("rb") as f:
            for chunk in self.chunks:
                if chunk.offset in self._damaged_chunks:
                    continue
                try:
                    data, has_crc = self._chunk_data(f, chunk)
                    per = chunk.message_counts
                    if per is None and chunk.index_offsets:
                        per = _index_counts(f, chunk.index_offsets)
                    if per is None or not has_crc:  # count (and check) the records themselves
                        per = {}
                        for message in self._chunk_records(data):
                            per[message.channel_id] = per.get(message.channel_id, 0) + 1
                except _ChunkDamaged as err:
                    self._chunk_damaged(f, chunk, str(err))
                    continue
                for cid, n in per.items():
                    counts[cid] = counts.get(cid, 0) + n
        return counts

    # ---- chunks ----
    def _read_chunk(self, f, chunk: Chunk) -> list[Message]:
        return self._chunk_records(self._chunk_data(f, chunk)[0])

    def _chunk_data(self, f, chunk: Chunk) -> tuple[bytes, bool]:
        """The chunk's records, decompressed and checked; and whether it had a CRC."""
        f.seek(chunk.offset)
        raw = f.read(chunk.length)
        if len(raw) != chunk.length:
            raise _ChunkDamaged("the file ends inside it")
        if raw[0] != mw.OP_CHUNK:
            raise _ChunkDamaged("its record header is damaged")
        body = memoryview(raw)[_RECORD_HEAD.size :]
        try:
            _start, _end, size, crc = _CHUNK_FIXED.unpack_from(body, 0)
            pos = _CHUNK_FIXED.size
            (name_len,) = struct.unpack_from("<I", body, pos)
            if name_len > _MAX_COMPRESSION_NAME:
                raise _ChunkDamaged("its compression field is damaged")
            compression = bytes(body[pos + 4 : pos + 4 + name_len]).decode("ascii")
            pos += 4 + name_len
            (data_len,) = struct.unpack_from("<Q", body, pos)
            pos += 8
        except (struct.error, UnicodeDecodeError) as err:
            raise _ChunkDamaged("its header is damaged") from err
        if pos + data_len != len(body):
            raise _ChunkDamaged("its length fields disagree")
        data = _decompress(compression, body[pos:], size)
        if crc and zlib.crc32(data) != crc:
            raise _ChunkDamaged("its CRC does not match its contents")
        return data, bool(crc)

    def _chunk_records(self, data: bytes) -> list[Message]:
        out: list[Message] = []
        pos, end = 0, len(data)
        head, fixed = _RECORD_HEAD, _MESSAGE_FIXED
        while pos < end:
            if end - pos < head.size:
                raise _ChunkDamaged("a record inside it is cut")
            opcode, length = head.unpack_from(data, pos)
            body_at = pos + head.size
            if body_at + length > end:
                raise _ChunkDamaged("a record inside it overruns it")
            if opcode == mw.OP_MESSAGE:
                if length < fixed.size:
                    raise _ChunkDamaged("a message inside it is too short")
                channel, seq, log_time, publish = fixed.unpack_from(data, body_at)
                out.append(
                    Message(
                        channel,
                        seq,
                        log_time,
                        publish,
                        data[body_at + fixed.size : body_at + length],
                    )
                )
            elif opcode in (mw.OP_SCHEMA, mw.OP_CHANNEL):  # allowed inside chunks (foreign files)
                try:
                    self._registration(opcode, data[body_at : body_at + length])
                except _RecordDamaged as err:
                    raise _ChunkDamaged(str(err)) from err
            pos = body_at + length
        return out

    def _chunk_damaged(self, f, chunk: Chunk, reason: str) -> None:
        if chunk.offset in self._damaged_chunks:
            return
        self._damaged_chunks.add(chunk.offset)
        counts = chunk.message_counts
        if counts is None and chunk.index_offsets:
            counts = _index_counts(f, chunk.index_offsets)
        self.damage.append(Damage(chunk.offset, "chunk", reason, chunk, counts))

    # ---- registration records ----
    def _registration(self, opcode: int, body: bytes) -> None:
        from mcap.data_stream import ReadDataStream
        from mcap.records import Channel as McapChannel
        from mcap.records import Schema as McapSchema

        stream = ReadDataStream(BytesIO(body))
        try:
            if opcode == mw.OP_SCHEMA:
                s = McapSchema.read(stream)
                self.schemas.setdefault(s.id, Schema(s.id, s.name, s.encoding, bytes(s.data)))
            else:
                c = McapChannel.read(stream)
                self.channels.setdefault(
                    c.id, Channel(c.id, c.schema_id, c.topic, c.message_encoding, dict(c.metadata))
                )
        except Exception as err:  # mcap's readers raise struct.error, EndOfFile, UnicodeError …
            raise _RecordDamaged("a schema or channel record is damaged") from err

    def _metadata(self, offset: int, body: bytes) -> None:
        from mcap.data_stream import ReadDataStream
        from mcap.records import Metadata

        stream = ReadDataStream(BytesIO(body))
        try:
            record = Metadata.read(stream)
            if stream.count != len(body):
                raise ValueError("trailing bytes")
        except Exception as err:  # as above
            self.damage.append(Damage(offset, "metadata", "a metadata record is unreadable"))
            raise _RecordDamaged("unreadable metadata") from err
        self._unchecked_metadata.append((offset, record.name, dict(record.metadata)))

    def _check_metadata(self) -> None:
        """Keeps the metadata records whose CRC entry matches. Files written since tiltlog
        added the entry have it on every record, so there a record without one lost it to
        damage; older files have none, and their records are kept as they are."""
        records, self._unchecked_metadata = self._unchecked_metadata, []
        required = any(mw.METADATA_CRC_KEY in values for _, _, values in records)
        for offset, name, values in records:
            if not mw.metadata_crc_matches(name, values, required=required):
                self.damage.append(Damage(offset, "metadata", "a metadata record fails its CRC"))
                continue
            values.pop(mw.METADATA_CRC_KEY, None)
            self.metadata.append(MetadataRecord(offset, name, values))


class _ChunkDamaged(Exception):
    pass


class _RecordDamaged(Exception):
    pass


# ---- building a scan ----
def scan(path: Path | str) -> McapScan:
    """Reads the file's structure (not its chunks' contents). The caller has checked that it
    exists and is a file."""
    path = Path(path)
    result = McapScan(path)
    with path.open("rb") as f:
        f.seek(0, 2)
        result.size = f.tell()
        f.seek(0)
        head = f.read(len(mw.MAGIC))
        if head != mw.MAGIC:
            result.damage.append(Damage(0, "magic", "its opening MCAP magic is damaged"))
        if not _read_indexed(f, result):
            _reset(result)
            _read_linear(f, result)
        elif not result.library:
            _read_header(f, result)
    result._check_metadata()
    return result


def looks_like_mcap(path: Path) -> bool:
    """The MCAP magic at the start, or (a damaged start) a Header record after it and the
    magic at the end: a file scan() can read."""
    with path.open("rb") as f:
        head = f.read(len(mw.MAGIC) + 1)
        if head[: len(mw.MAGIC)] == mw.MAGIC:
            return True
        if len(head) < len(mw.MAGIC) + 1 or head[-1] != mw.OP_HEADER:
            return False
        f.seek(-len(mw.MAGIC), 2)
        # a single damaged byte in the opening magic, and the MCAP magic closing the file
        differing = sum(a != b for a, b in zip(head, mw.MAGIC))
        return differing <= 1 and f.read() == mw.MAGIC


def _reset(result: McapScan) -> None:
    keep = [d for d in result.damage if d.kind in ("magic", "summary")]
    size, path = result.size, result.path
    result.__init__(path)
    result.size = size
    result.damage = keep


def _read_indexed(f, result: McapScan) -> bool:
    """Through the summary; False when there is none or it is damaged (then: linear)."""
    from mcap.data_stream import ReadDataStream
    from mcap.records import MetadataIndex, Statistics

    size = result.size
    if size < len(mw.MAGIC) * 2 + _FOOTER_SIZE:
        return False
    f.seek(size - len(mw.MAGIC) - _FOOTER_SIZE)
    tail = f.read()
    if tail[-len(mw.MAGIC) :] != mw.MAGIC:
        return False
    opcode, length, summary_start, _offsets_start, crc = struct.unpack_from("<BQQQI", tail, 0)
    footer_at = size - len(mw.MAGIC) - _FOOTER_SIZE
    if opcode != mw.OP_FOOTER or length != 20 or not 0 < summary_start <= footer_at:
        if opcode == mw.OP_FOOTER and summary_start == 0:
            return False  # a file written without a summary
        result.damage.append(Damage(footer_at, "summary", "its footer is damaged"))
        return False
    f.seek(summary_start)
    summary = f.read(footer_at - summary_start)
    if crc and zlib.crc32(summary + tail[: _FOOTER_SIZE - 4]) != crc:
        result.damage.append(Damage(summary_start, "summary", "its summary fails its CRC"))
        return False
    chunk_indexes, metadata_indexes = [], []
    try:
        pos = 0
        while pos < len(summary):
            op, length = _RECORD_HEAD.unpack_from(summary, pos)
            body = summary[pos + 9 : pos + 9 + length]
            stream = ReadDataStream(BytesIO(body))
            if op in (mw.OP_SCHEMA, mw.OP_CHANNEL):
                result._registration(op, body)
            elif op == mw.OP_CHUNK_INDEX:
                chunk_indexes.append(_chunk_index(body))
            elif op == mw.OP_METADATA_INDEX:
                metadata_indexes.append(MetadataIndex.read(stream))
            elif op == mw.OP_STATISTICS:
                result.channel_message_counts = dict(Statistics.read(stream).channel_message_counts)
            pos += 9 + length
    except Exception:  # a summary whose CRC matched but does not parse: written wrongly
        result.damage.append(Damage(summary_start, "summary", "its summary is unreadable"))
        return False
    result.indexed = result.data_end = True
    for start, end, offset, length, offsets in sorted(chunk_indexes, key=lambda c: c[2]):
        result.chunks.append(
            Chunk(
                offset,
                length,
                start,
                end,
                channels=frozenset(offsets) if offsets else None,
                index_offsets=offsets,
            )
        )
    for mi in sorted(metadata_indexes, key=lambda m: m.offset):
        f.seek(mi.offset)
        raw = f.read(mi.length)
        if len(raw) < 9 or raw[0] != mw.OP_METADATA:
            result.damage.append(Damage(mi.offset, "metadata", "a metadata record is unreadable"))
            continue
        try:
            result._metadata(mi.offset, raw[9:])
        except _RecordDamaged:
            pass
    return True


def _chunk_index(body: bytes) -> tuple[int, int, int, int, dict[int, int]]:
    """(start, end, chunk offset, chunk length, channel -> Message Index offset) of a Chunk
    Index record; parsed here because mcap's record classes cost ~90 µs each, 0.1 s to open
    a 10-minute file."""
    start, end, offset, length, size = struct.unpack_from("<QQQQI", body, 0)
    if size % 10:
        raise ValueError("a damaged chunk index")
    pairs = struct.iter_unpack("<HQ", body[36 : 36 + size])
    return start, end, offset, length, dict(pairs)


def _read_linear(f, result: McapScan) -> None:
    """Record by record from the start, to the Data End record or the cut."""
    size = result.size
    pos = len(mw.MAGIC)
    current: Chunk | None = None  # the chunk whose Message Index records follow
    while pos < size:
        f.seek(pos)
        head = f.read(_RECORD_HEAD.size)
        if len(head) < _RECORD_HEAD.size:
            result.damage.append(Damage(pos, "cut", "it ends inside a record"))
            return
        opcode, length = _RECORD_HEAD.unpack(head)
        end = pos + _RECORD_HEAD.size + length
        if opcode not in _KNOWN_OPCODES or end > size:
            found = _resync(f, pos + 1, size)
            if found is None:
                reason = (
                    "it ends inside a record"
                    if opcode in _KNOWN_OPCODES
                    else "it ends in damaged bytes"
                )
                result.damage.append(Damage(pos, "cut", reason))
                return
            result.damage.append(Damage(pos, "record", "a record there is damaged"))
            pos, current = found, None
            continue
        try:
            if opcode == mw.OP_CHUNK:
                current = _chunk_from_header(f, pos, length)
                result.chunks.append(current)
            elif opcode == mw.OP_MESSAGE_INDEX and current is not None:
                body = f.read(min(length, 6))
                channel, entries = struct.unpack("<HI", body)
                if current.message_counts is None:
                    current.message_counts = {}
                current.message_counts[channel] = entries // 16
                current.channels = frozenset(current.message_counts)
            elif opcode in (mw.OP_SCHEMA, mw.OP_CHANNEL, mw.OP_METADATA):
                _registration_or_metadata(result, opcode, pos, f.read(length))
            elif opcode == mw.OP_HEADER:
                _header(f.read(length), result)
            elif opcode == mw.OP_DATA_END:
                result.data_end = True
                return
            elif opcode == mw.OP_MESSAGE:
                # a message outside chunks (unchunked files): tiltlog never writes these
                pass
        except (_RecordDamaged, struct.error):
            found = _resync(f, pos + 1, size)
            if found is None:
                result.damage.append(Damage(pos, "cut", "it ends in damaged bytes"))
                return
            if not any(d.offset == pos for d in result.damage):
                result.damage.append(Damage(pos, "record", "a record there is damaged"))
            pos, current = found, None
            continue
        if opcode != mw.OP_MESSAGE_INDEX and opcode != mw.OP_CHUNK:
            current = None
        pos = end
    result.damage.append(Damage(size, "cut", "it ends before its data section does"))


def _registration_or_metadata(result: McapScan, opcode: int, pos: int, body: bytes) -> None:
    """A damaged one is skipped by its length: if that length was damaged too, the next
    record's header is garbage and _read_linear resynchronises there."""
    try:
        if opcode == mw.OP_METADATA:
            result._metadata(pos, body)
        else:
            result._registration(opcode, body)
    except _RecordDamaged:
        if opcode != mw.OP_METADATA:  # (metadata records its own damage)
            result.damage.append(Damage(pos, "record", "a schema or channel record is damaged"))


def _read_header(f, result: McapScan) -> None:
    """The Header record (profile, library) of an indexed file, when it is intact."""
    f.seek(len(mw.MAGIC))
    head = f.read(_RECORD_HEAD.size)
    if len(head) == _RECORD_HEAD.size:
        opcode, length = _RECORD_HEAD.unpack(head)
        if opcode == mw.OP_HEADER and length < 1 << 16:
            try:
                _header(f.read(length), result)
            except struct.error:
                pass  # damaged: the profile and library stay unknown


def _header(body: bytes, result: McapScan) -> None:
    profile_len = struct.unpack_from("<I", body, 0)[0]
    result.profile = body[4 : 4 + profile_len].decode("utf-8", "replace")
    library_len = struct.unpack_from("<I", body, 4 + profile_len)[0]
    at = 8 + profile_len
    result.library = body[at : at + library_len].decode("utf-8", "replace")


def _chunk_from_header(f, pos: int, length: int) -> Chunk:
    head = f.read(min(length, _CHUNK_FIXED.size))
    start, end, _size, _crc = _CHUNK_FIXED.unpack(head)
    return Chunk(pos, _RECORD_HEAD.size + length, start, end)


def _resync(f, start: int, size: int) -> int | None:
    """The offset of the next plausible chunk or tiltlog metadata record at or after start."""
    pos = start
    overlap = 64
    while pos < size:
        f.seek(pos)
        block = f.read(_RESYNC_BLOCK + overlap)
        candidates = []
        for mark, back, opcode in (
            (_ZSTD_MARK, _ZSTD_MARK_AT, mw.OP_CHUNK),
            (_METADATA_MARK, 1 + 8 + 4, mw.OP_METADATA),
        ):
            i = block.find(mark)
            while i != -1:
                at = pos + i - back
                if at >= start and _plausible(f, at, opcode, size):
                    candidates.append(at)
                    break
                i = block.find(mark, i + 1)
        if candidates:
            return min(candidates)
        pos += _RESYNC_BLOCK
    return None


def _plausible(f, at: int, opcode: int, size: int) -> bool:
    f.seek(at)
    head = f.read(_RECORD_HEAD.size + _CHUNK_FIXED.size + 4 + 4 + 8)
    if len(head) < _RECORD_HEAD.size + 4 or head[0] != opcode:
        return False
    (length,) = struct.unpack_from("<Q", head, 1)
    if at + _RECORD_HEAD.size + length > size:
        return False
    if opcode == mw.OP_CHUNK:
        if len(head) < _RECORD_HEAD.size + _CHUNK_FIXED.size + 16:
            return False
        (data_len,) = struct.unpack_from("<Q", head, _RECORD_HEAD.size + _CHUNK_FIXED.size + 8)
        return length == _CHUNK_FIXED.size + 8 + 8 + data_len
    return True


def _decompress(compression: str, data: memoryview, size: int) -> bytes:
    try:
        if compression == "zstd":
            import zstandard

            out = zstandard.ZstdDecompressor().decompress(bytes(data), max_output_size=size)
        elif compression == "lz4":
            try:
                import lz4.frame
            except ImportError as err:
                raise _ChunkDamaged("it is lz4-compressed and lz4 is not installed") from err
            out = lz4.frame.decompress(bytes(data))
        elif compression == "":
            out = bytes(data)
        else:
            raise _ChunkDamaged(f"its compression {compression!r} is unknown")
    except _ChunkDamaged:
        raise
    except Exception as err:  # zstandard.ZstdError, MemoryError on a damaged size, lz4 errors
        raise _ChunkDamaged("it does not decompress") from err
    if len(out) != size:
        raise _ChunkDamaged("it decompresses to the wrong size")
    return out


def _index_counts(f, offsets: dict[int, int]) -> dict[int, int] | None:
    """channel -> messages, from a chunk's Message Index records (indexed files)."""
    counts = {}
    for channel, offset in offsets.items():
        f.seek(offset)
        head = f.read(_RECORD_HEAD.size + 6)
        if len(head) < 15 or head[0] != mw.OP_MESSAGE_INDEX:
            return None
        found, entries = struct.unpack_from("<HI", head, 9)
        if found != channel:
            return None
        counts[channel] = entries // 16
    return counts
