"""What the stream decoder hands out: one frozen record per frame or line, the link counters,
and the batch that carries them with the samples (tiltlog.wire.decoder makes them)."""

from __future__ import annotations

from dataclasses import dataclass, fields
from types import MappingProxyType

import numpy as np

from tiltlog.wire.columns import Samples


@dataclass(frozen=True, slots=True)
class Hello:
    seq: int
    info: MappingProxyType  # bp.HELLO_FIELDS -> value (uid as bytes)


@dataclass(frozen=True, slots=True)
class Status:
    seq: int
    t_us: int
    device_time_ns: int  # unwrapped, on the samples' timeline
    boot: int
    uptime_ms: int
    samples: int
    overruns: int
    i2c_errors: int
    dropped: int
    loop_max_us: int


@dataclass(frozen=True, slots=True)
class Ack:
    seq: int
    cmd_type: int
    cmd_seq: int


@dataclass(frozen=True, slots=True)
class Error:
    seq: int
    cmd_type: int
    cmd_seq: int
    code: int
    message: str


@dataclass(frozen=True, slots=True)
class Log:
    seq: int
    level: int
    text: str


@dataclass(frozen=True, slots=True)
class Truth:
    seq: int  # the seq of the SAMPLE it describes
    t_us: int
    device_time_ns: int  # that SAMPLE's
    boot: int
    angle_deg: float
    rate_dps: float


@dataclass(frozen=True, slots=True)
class TextLine:
    text: str


@dataclass(frozen=True, slots=True)
class Reset:
    boot: int  # the new boot index
    reason: str  # "hello" or "clock" (seq restarted while the device clock went backwards)
    seq: int  # seq of the frame that revealed it


@dataclass(frozen=True, slots=True)
class Frame:
    """A CRC-valid frame this host cannot interpret (unknown type, or payload too short)."""

    type: int
    seq: int
    payload: bytes


Record = Hello | Status | Ack | Error | Log | Truth | TextLine | Reset | Frame


@dataclass(frozen=True, slots=True)
class LinkStats:
    """Running counters of one decoder, under the names the recording stores them by (the
    /link topic, the tiltlog.link_summary metadata). Bytes add up:
    bytes_received == bytes_frames + bytes_text + bytes_discarded + bytes_pending."""

    bytes_received: int
    bytes_frames: int  # inside valid frames
    bytes_text: int  # in kept text lines, separators included
    bytes_discarded: int  # neither: garbage and the bytes of corrupt frames
    bytes_pending: int  # held back: a frame not yet complete, a partial line
    frames_ok: int
    frames_by_type: MappingProxyType  # type -> count of valid frames
    crc_errors: int  # candidate frames (sync + whole length) rejected by the CRC
    frames_truncated: int  # candidates cut off by finish()
    frames_malformed: int  # CRC-valid, known type, payload too short (reported as Frame)
    text_lines: int
    lines_discarded: int
    sequence_gaps: int
    frames_lost: int  # sum of the sequence gaps
    resets: int
    boot: int  # current boot index
    ticks_period: int

    @property
    def loss_percent(self) -> float:
        """Frames missing from the sequence, as a share of the frames the board numbered."""
        expected = self.frames_ok + self.frames_lost
        return 100.0 * self.frames_lost / expected if expected else 0.0


@dataclass(frozen=True, slots=True)
class Truths:
    """A batch's TRUTH frames as columns, one row per frame, in stream order.

    A simulated board sends one after every SAMPLE: as one Truth object each they cost the
    recorder more than the sample itself, so the decoder hands them over in bulk. ``index`` and
    ``event_pos`` place each one in the stream: ``index`` samples of the batch and
    ``event_pos`` of its events came before it.
    """

    index: np.ndarray  # int64
    event_pos: np.ndarray  # int64
    seq: np.ndarray  # uint16: the seq of the SAMPLE it describes
    t_us: np.ndarray  # uint32
    device_time_ns: np.ndarray  # int64: that SAMPLE's
    boot: np.ndarray  # int32
    angle_deg: np.ndarray  # float64 (sent as float32)
    rate_dps: np.ndarray  # float64 (sent as float32)

    _DTYPES = (np.int64, np.int64, np.uint16, np.uint32, np.int64, np.int32, np.float64, np.float64)

    def __len__(self) -> int:
        return len(self.index)

    @classmethod
    def of(cls, *columns) -> Truths:
        """From the eight columns in field order (anything numpy takes)."""
        return cls(*(np.asarray(c, dtype=d) for c, d in zip(columns, cls._DTYPES, strict=True)))

    @classmethod
    def from_record(cls, record: Truth, index: int = 0, event_pos: int = 0) -> Truths:
        """One row: a Truth record, placed after ``index`` samples and ``event_pos`` events."""
        return cls.of(
            [index],
            [event_pos],
            [record.seq],
            [record.t_us],
            [record.device_time_ns],
            [record.boot],
            [record.angle_deg],
            [record.rate_dps],
        )

    @classmethod
    def empty(cls) -> Truths:
        return cls.of(*([()] * 8))

    @classmethod
    def concatenate(cls, parts: list[Truths], index_offsets=None, event_offsets=None) -> Truths:
        """Consecutive parts as one; the offsets (one per part) shift index and event_pos."""
        if not parts:
            return cls.empty()
        names = [f.name for f in fields(cls)]
        columns = [np.concatenate([getattr(p, name) for p in parts]) for name in names]
        for k, offsets in ((0, index_offsets), (1, event_offsets)):
            if offsets is not None:
                columns[k] = columns[k] + np.repeat(
                    np.asarray(offsets, dtype=np.int64), [len(p) for p in parts]
                )
        return cls.of(*columns)

    def records(self) -> list[Truth]:
        """One Truth record per row (for tests and tools; the recorder takes the columns)."""
        return [
            Truth(*row)
            for row in zip(
                self.seq.tolist(),
                self.t_us.tolist(),
                self.device_time_ns.tolist(),
                self.boot.tolist(),
                self.angle_deg.tolist(),
                self.rate_dps.tolist(),
            )
        ]


NO_TRUTHS = Truths.empty()  # (shared: numpy arrays of no rows)


@dataclass(frozen=True, slots=True)
class Batch:
    """What one feed() of the decoder found (see tiltlog.wire.decoder)."""

    samples: Samples  # every valid SAMPLE frame, as columns
    frames: bytes  # those frames themselves, len(samples) * bp.SAMPLE_FRAME_SIZE bytes
    events: tuple[tuple[int, Record], ...]  # (samples before it in this batch, record)
    stats: LinkStats
    truths: Truths = NO_TRUTHS  # the TRUTH frames, apart from events (Truths says why)

    def in_order(self) -> list[tuple[int, Record]]:
        """events with the TRUTH frames among them as Truth records, in stream order."""
        if not len(self.truths):
            return list(self.events)
        merged: list[tuple[int, Record]] = []
        done = 0  # events placed so far
        places = zip(self.truths.index.tolist(), self.truths.event_pos.tolist())
        for (index, pos), record in zip(places, self.truths.records(), strict=True):
            merged.extend(self.events[done:pos])
            done = max(done, pos)
            merged.append((index, record))
        merged.extend(self.events[done:])
        return merged
