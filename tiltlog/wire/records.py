"""What the stream decoder hands out: one frozen record per frame or line, the link counters,
and the batch that carries them with the samples (tiltlog.wire.decoder makes them)."""

from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType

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
class Batch:
    """What one feed() of the decoder found (see tiltlog.wire.decoder)."""

    samples: Samples  # every valid SAMPLE frame, as columns
    frames: bytes  # those frames themselves, len(samples) * bp.SAMPLE_FRAME_SIZE bytes
    events: tuple[tuple[int, Record], ...]  # (samples before it in this batch, record)
    stats: LinkStats
